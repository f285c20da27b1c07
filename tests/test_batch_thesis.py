"""The README's "Reproducing the thesis" commands, run exactly as written, give the
thesis's pattern and the table printed beside them."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def section(title: str) -> str:
    text = README.read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start : end if end != -1 else None]


def commands() -> list[str]:
    return [
        line.strip()
        for line in section("Reproducing the thesis").splitlines()
        if line.startswith("    imu-tui --batch ")
    ]


def model_error(cmd: str) -> str:
    m = re.search(r"--model-error (\S+)", cmd)
    return m.group(1) if m else "none (right model)"


@pytest.fixture(scope="module")
def runs() -> dict[str, dict]:
    out = {}
    for cmd in commands():
        args = cmd.split()[1:]
        proc = subprocess.run(
            [sys.executable, "-m", "imu_tui", *args],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        assert proc.returncode == 0, (cmd, proc.stderr)
        out[model_error(cmd)] = json.loads(proc.stdout)
    return out


def test_the_section_has_the_right_and_the_wrong_models():
    errors = [model_error(c) for c in commands()]
    assert errors[0] == "none (right model)"
    assert {"q=1e-4", "phi=0.9"} <= set(errors)
    assert all("recordings/white-accel.csv" in c for c in commands())


def test_afkf_beats_kf_tenfold_against_the_measurement_under_a_wrong_model(runs):
    for error, s in runs.items():
        for axis in ("x", "y"):
            r = s["results"][axis]
            kf = r["kf"]["mse_meas"]
            for f in ("afkf1", "afkf2"):
                if error.startswith("none"):
                    # right model: λ stays (nearly) 1 and the AFKF costs next to nothing
                    assert r[f]["mse_meas"] <= 1.05 * kf, (error, axis, f)
                    assert r[f]["lambda_mean"] < 1.05
                else:
                    assert r[f]["mse_meas"] < 0.1 * kf, (error, axis, f, r[f]["mse_meas"], kf)
                    assert r[f]["lambda_mean"] > 1.0


def test_against_the_truth_the_afkf_is_as_far_off_as_the_measured_velocity(runs):
    # the measured velocity vs truth, computed here independently from the recording
    d = np.loadtxt(ROOT / "recordings" / "white-accel.csv", delimiter=",", skiprows=1)
    t, a, v_true = d[:, 0], d[:, 8:10], d[:, 17:19]
    incr = 0.5 * (a[1:] + a[:-1]) * np.diff(t)[:, None]
    v_meas = np.vstack([np.zeros((1, 2)), np.cumsum(incr, axis=0)])
    rmse_meas = np.sqrt(np.mean((v_meas - v_true) ** 2, axis=0))
    assert np.all(rmse_meas > 1.0)  # the bias drift: metres per second off after 30 s
    for s in runs.values():
        for i, axis in enumerate(("x", "y")):
            got = s["results"][axis]["afkf1"]["rmse_true"]
            assert got == pytest.approx(rmse_meas[i], rel=0.05)


def test_the_readme_table_is_what_the_commands_print(runs):
    rows = [
        [c.strip() for c in line.strip("|").split("|")]
        for line in section("Reproducing the thesis").splitlines()
        if line.startswith("| ") and not line.startswith("| model error") and "---" not in line
    ]
    assert len(rows) == 3 * len(runs)
    for error, f, mse_x, mse_y, rmse_x, rmse_y, lam_x in rows:
        r = runs[error]["results"]
        for text, value in (
            (mse_x, r["x"][f]["mse_meas"]),
            (mse_y, r["y"][f]["mse_meas"]),
            (rmse_x, r["x"][f]["rmse_true"]),
            (rmse_y, r["y"][f]["rmse_true"]),
            (lam_x, r["x"][f]["lambda_mean"]),
        ):
            assert float(text) == pytest.approx(value, rel=0.01), (error, f, text, value)
