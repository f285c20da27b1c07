"""``imu-tui --batch --model zupt`` end to end: columns, summary, --smooth, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def imu_tui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *args], capture_output=True, text=True, timeout=180
    )


def simulate(tmp: Path, scenario: str, duration: float, seed: int = 2) -> Path:
    out = tmp / f"{scenario}.csv"
    proc = imu_tui("--simulate", scenario, "--out", str(out), "--duration", str(duration),
                   "--seed", str(seed), "-q")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    return simulate(tmp_path_factory.mktemp("zupt"), "bench", 40.0)


def test_zupt_batch_writes_bias_and_still_and_beats_the_velocity_model(bench, tmp_path):
    out = tmp_path / "est.csv"
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf,afkf2", "--json",
                   "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["model"]["name"] == "zupt" and summary["warnings"] == []
    header = out.read_text().splitlines()[0].split(",")
    for col in ("bias_kf_x_mps2", "bias_afkf2_y_mps2", "v_kf_x_mps", "lambda_afkf2_y", "still"):
        assert col in header
    assert header[-1] == "still"
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    still = table[:, header.index("still")]
    assert set(np.unique(still)) == {0.0, 1.0}
    plain = json.loads(imu_tui("--batch", str(bench), "--filter", "kf", "--json").stdout)
    for axis in ("x", "y"):
        z = summary["results"][axis]["kf"]["rmse_true"]
        assert z * 10 <= plain["results"][axis]["kf"]["rmse_true"]
    # the recorded bias estimate approaches the simulated sensor's (default) x, y offsets
    meta = json.loads(Path(str(bench) + ".meta.json").read_text())
    true_bias = meta["simulated"]["sensor_model"]["bias_mps2"]
    final = table[-1, header.index("bias_kf_x_mps2")]
    assert abs(final) > 0.1  # the default sensor has tens of mg of offset
    assert np.sign(final) == np.sign(true_bias[0])


def test_json_model_has_the_still_fraction_of_the_still_column_for_zupt_only(bench, tmp_path):
    out = tmp_path / "est.csv"
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf", "--json",
                   "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    model = summary["model"]
    # the contract's keys are all still there, at the top and in "model"
    assert {"file", "samples", "duration_s", "rate_hz", "model", "results", "warnings"} == set(
        summary
    )
    assert {"name", "q", "r", "model_error"} <= set(model)
    header = out.read_text().splitlines()[0].split(",")
    still = np.loadtxt(out, delimiter=",", skiprows=1)[:, header.index("still")]
    assert model["still_fraction"] == pytest.approx(still.mean(), abs=1e-12)
    assert 0.2 < model["still_fraction"] < 0.9  # the bench run stops every few seconds
    edges = int(still[0] == 1) + int(np.count_nonzero(np.diff(still) == 1))
    assert model["still_periods"] == edges and edges >= 3
    plain = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf", "-q")
    assert f"{100 * model['still_fraction']:.1f} % of the samples still" in plain.stdout
    for other in ("velocity", "joint"):
        doc = json.loads(imu_tui("--batch", str(bench), "--model", other, "--json").stdout)
        assert "still_fraction" not in doc["model"] and "still_periods" not in doc["model"]


def test_smooth_lowers_rmse_and_needs_zupt(bench):
    args = ("--batch", str(bench), "--model", "zupt", "--filter", "kf", "--json")
    fwd = json.loads(imu_tui(*args).stdout)
    smooth = json.loads(imu_tui(*args, "--smooth").stdout)
    for axis in ("x", "y"):
        assert smooth["results"][axis]["kf"]["rmse_true"] < fwd["results"][axis]["kf"]["rmse_true"]
    proc = imu_tui("--batch", str(bench), "--smooth")
    assert proc.returncode == 2 and "--smooth needs --model zupt" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_no_still_period_warns_and_falls_back(tmp_path):
    rec = simulate(tmp_path, "white-accel", 10.0)
    proc = imu_tui("--batch", str(rec), "--model", "zupt", "--filter", "kf", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert any("cannot bound the drift" in w for w in summary["warnings"])


def test_stops_shorter_than_the_window_and_everything_still_warn(bench, tmp_path):
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf", "--json",
                   "--zupt-window", "6")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    warnings = json.loads(proc.stdout)["warnings"]
    assert any("shorter than the 6 s window" in w for w in warnings), warnings
    loose = ("--zupt-std", "5", "--zupt-atol", "5", "--zupt-gtol", "5")
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf", "--json", *loose)
    assert proc.returncode == 0, proc.stderr
    assert any("too loose" in w for w in json.loads(proc.stdout)["warnings"])


@pytest.mark.parametrize(
    "args, code, word",
    [
        (("--zupt-std", "-1"), 2, "--zupt-std"),
        (("--zupt-window", "0"), 2, "--zupt-window"),
        (("--qa", "-1e-6"), 2, "--qa"),
        (("--zupt-hold", "-0.1"), 2, "--zupt-hold"),
        (("--noise-from", "missing.json"), 1, "missing.json"),
    ],
)
def test_bad_options_give_one_line(bench, args, code, word):
    proc = imu_tui("--batch", str(bench), "--model", "zupt", *args)
    assert proc.returncode == code
    assert word in proc.stderr and "Traceback" not in proc.stderr


def test_noise_from_allan_json(bench, tmp_path):
    static = simulate(tmp_path, "static", 120.0)
    allan = imu_tui("--allan", str(static), "--json")
    assert allan.returncode == 0, allan.stderr
    path = tmp_path / "allan.json"
    path.write_text(allan.stdout)
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf",
                   "--noise-from", str(path))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "zupt noise (from allan.json)" in proc.stdout
    doc = json.loads(allan.stdout)
    n = max(doc["axes"][a]["white_noise_density"] for a in ("x", "y"))
    assert f"qa = {n * n:.3g}" in proc.stdout
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf", "--json",
                   "--noise-from", str(path), "--qb", "2e-9")  # fmt: skip
    model = json.loads(proc.stdout)["model"]
    assert model["qa"] == pytest.approx(n * n) and model["qb"] == 2e-9  # --qb wins


ROOT = Path(__file__).resolve().parents[1]


def readme_table() -> dict[str, list[float]]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Drift-bounded velocity (zupt)")[1].split("\n## ")[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0].startswith("`"):
            rows[cells[0].split("`")[1]] = [float(c) for c in cells[1:]]
    return rows


def test_readme_figures_are_what_the_commands_print(tmp_path):
    rows = readme_table()
    assert set(rows) == {"velocity", "zupt", "zupt --smooth --noise-from allan.json"}
    allan = imu_tui("--allan", str(ROOT / "recordings" / "static.csv"), "--json")
    (tmp_path / "allan.json").write_text(allan.stdout)
    bench = str(ROOT / "recordings" / "bench.csv")
    runs = {
        "velocity": (),
        "zupt": ("--model", "zupt"),
        "zupt --smooth --noise-from allan.json": (
            "--model", "zupt", "--smooth", "--noise-from", str(tmp_path / "allan.json"),
        ),
    }  # fmt: skip
    for name, extra in runs.items():
        proc = imu_tui("--batch", bench, "--filter", "kf,afkf1", "--json", *extra)
        assert proc.returncode == 0, proc.stderr
        res = json.loads(proc.stdout)["results"]
        got = [res[a][f]["rmse_true"] for f in ("kf", "afkf1") for a in ("x", "y")]
        np.testing.assert_allclose(got, rows[name], rtol=5e-3, err_msg=name)


def test_smooth_outside_batch_is_a_usage_error():
    proc = imu_tui("--replay", "whatever.csv", "--smooth")
    assert proc.returncode == 2 and "--smooth works with --batch only" in proc.stderr


def test_zupt_table_shows_its_own_noise_not_the_velocity_models_q(bench):
    proc = imu_tui("--batch", str(bench), "--model", "zupt", "--filter", "kf", "-q")
    assert proc.returncode == 0, proc.stderr
    model_line = next(line for line in proc.stdout.splitlines() if line.startswith("model:"))
    assert "q=" not in model_line and "r=" in model_line
    assert "qa = " in proc.stdout and "qb = " in proc.stdout
