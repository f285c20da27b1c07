"""--calibrate and --allan on a pipe, a FIFO and stdin (spooled as --batch does, with
the bounded wait), and with the reader options --columns, --units, --time-unit:
subprocesses asserting the exit code, the one stderr line and the numbers against
the same capture read as a file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

CMD = [sys.executable, "-m", "imu_tui"]
REC = Path(__file__).resolve().parents[1] / "recordings"
STATIC = REC / "static.csv"
SIX = REC / "six-position.csv"


def run(*args: str, input_bytes: bytes | None = None, env=None, timeout=120):
    return subprocess.run(
        [*CMD, *args], input=input_bytes, capture_output=True, env=env, timeout=timeout
    )


def ok_json(proc) -> dict:
    assert proc.returncode == 0, proc.stderr.decode()
    return json.loads(proc.stdout)


def one_line(proc, code: int = 1) -> str:
    err = proc.stderr.decode()
    assert proc.returncode == code, (proc.returncode, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


def _noise(doc: dict) -> list[float]:
    return [doc[k][a]["white_noise_density"] for k in ("axes", "gyro_axes") for a in "xyz"]


def test_allan_reads_stdin_like_the_file():
    want = ok_json(run("--allan", str(STATIC), "--json"))
    got = ok_json(run("--allan", "-", "--json", input_bytes=STATIC.read_bytes()))
    assert got["file"] == "<stdin>"
    assert got["samples"] == want["samples"]
    assert _noise(got) == _noise(want)


def test_allan_dev_stdin_is_not_a_sensor_error():
    proc = run("--allan", "/dev/stdin", "--json", input_bytes=STATIC.read_bytes())
    assert "--sensor" not in proc.stderr.decode()
    assert _noise(ok_json(proc)) == _noise(ok_json(run("--allan", str(STATIC), "--json")))


def test_calibrate_reads_stdin_like_the_file(tmp_path):
    a, b = tmp_path / "file.json", tmp_path / "pipe.json"
    want = ok_json(run("--calibrate", str(SIX), "--out", str(a), "--json"))
    got = ok_json(run("--calibrate", "-", "--out", str(b), "--json", input_bytes=SIX.read_bytes()))
    w, g = want["calibration"], got["calibration"]
    assert g["bias"] == w["bias"] and g["matrix"] == w["matrix"] and g["gyro"] == w["gyro"]
    assert got["poses"][0]["sources"][0].startswith("<stdin> ")


def test_fifo_without_writer_gives_up_after_the_wait(tmp_path):
    fifo = tmp_path / "ff"
    os.mkfifo(fifo)
    env = {**os.environ, "IMU_TUI_PIPE_WAIT_S": "1"}
    out = tmp_path / "c.json"
    for args in (["--allan", str(fifo)], ["--calibrate", str(fifo), "--out", str(out)]):
        line = one_line(run(*args, env=env, timeout=30))
        assert f"{fifo}: nothing arrived for 1 s" in line, line
    assert not out.exists()


def test_a_bad_sensor_is_still_a_usage_error():
    line = one_line(run("--allan", str(STATIC), "--sensor", "nosuchpart"), code=2)
    assert "--sensor" in line


def test_allan_and_calibrate_take_columns_units_and_time_unit(tmp_path):
    """A headerless copy of static.csv (time in ms, accel in g, gyro in rad/s) read
    with --columns/--units/--time-unit gives the file's noise figures."""
    data = np.genfromtxt(STATIC, delimiter=",", names=True)
    g = 9.80665
    cols = [data["t_s"] * 1e3]
    cols += [data[f"a{a}_mps2"] / g for a in "xyz"]
    cols += [data[f"g{a}_radps"] for a in "xyz"]
    raw = tmp_path / "log.txt"
    np.savetxt(raw, np.column_stack(cols), delimiter=",", fmt="%.12g")
    spec = "t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7"
    opts = ["--columns", spec, "--units", "accel=g,gyro=rad/s", "--time-unit", "ms"]
    got = ok_json(run("--allan", str(raw), "--json", *opts))
    want = ok_json(run("--allan", str(STATIC), "--json"))
    np.testing.assert_allclose(_noise(got), _noise(want), rtol=1e-6)
    out = tmp_path / "c.json"
    proc = run("--calibrate", str(raw), "--out", str(out), *opts)
    assert proc.returncode == 0, proc.stderr.decode()
    assert out.exists()


def _gyro_in_dps(dst: Path) -> Path:
    """six-position.csv with its g?_radps columns holding deg/s (the wrong unit)."""
    lines = SIX.read_text().splitlines()
    head = lines[0].split(",")
    idx = [head.index(f"g{a}_radps") for a in "xyz"]
    out = [lines[0]]
    for row in lines[1:]:
        f = row.split(",")
        for i in idx:
            f[i] = repr(float(f[i]) * 180.0 / np.pi)
        out.append(",".join(f))
    dst.write_text("\n".join(out) + "\n")
    return dst


def test_gyro_in_deg_s_under_rad_s_headers_says_why_no_gyro_block(tmp_path):
    bad = _gyro_in_dps(tmp_path / "dps.csv")
    proc = run("--calibrate", str(bad), "--out", str(tmp_path / "bad.json"))
    assert proc.returncode == 0, proc.stderr.decode()
    text = proc.stdout.decode()
    line = next(x for x in text.splitlines() if x.startswith("gyro: "))
    assert line.startswith("gyro: no gyro block (") and "--units gyro=deg/s" in line, line
    assert "none" not in line
    doc = ok_json(run("--calibrate", str(bad), "--out", str(tmp_path / "b2.json"), "--json"))
    assert "--units gyro=deg/s" in doc["no_gyro_block"]
    # and the hint works: the same gyro bias as the file in rad/s
    fixed = ok_json(
        run("--calibrate", str(bad), "--out", str(tmp_path / "f.json"), "--json",
            "--units", "gyro=deg/s")
    )  # fmt: skip
    want = ok_json(run("--calibrate", str(SIX), "--out", str(tmp_path / "w.json"), "--json"))
    np.testing.assert_allclose(
        fixed["calibration"]["gyro"]["bias"], want["calibration"]["gyro"]["bias"], atol=1e-9
    )


def test_a_rejected_gyro_fit_prints_no_fitted_misfits(tmp_path):
    """six-position.csv's quarter turns do not fix the gyro's scale: the fit is
    rejected, so only the bias-only misfits are printed (none "-> fit"), and the
    JSON's misfit_deg is null."""
    proc = run("--calibrate", str(SIX), "--out", str(tmp_path / "c.json"))
    text = proc.stdout.decode()
    assert "gyro: bias-only (" in text
    rows = [x for x in text.splitlines() if x.startswith("  ") and " deg: " in x]
    assert rows and all("->" not in x for x in rows), rows
    assert "bias only -> fit" not in text
    doc = ok_json(run("--calibrate", str(SIX), "--out", str(tmp_path / "d.json"), "--json"))
    rot = doc["gyro_fit"]["rotations"]
    assert all(r["misfit_deg"] is None and r["misfit_rejected_fit_deg"] >= 0 for r in rot)


def test_an_empty_kalibr_name_is_a_usage_error(tmp_path):
    line = one_line(run("--allan", str(STATIC), "--kalibr", ""), code=2)
    assert "--kalibr needs a file name" in line


def test_allan_gap_gives_one_warning_and_the_header_says_so(tmp_path):
    """static.csv without t 50-52 s: one gap warning (naming no filters, its line),
    and the header's duration says how much of it is gap."""
    lines = STATIC.read_text().splitlines()
    keep = [lines[0]] + [r for r in lines[1:] if not 50.0 <= float(r.split(",")[0]) <= 52.0]
    cut = tmp_path / "gap.csv"
    cut.write_text("\n".join(keep) + "\n")
    proc = run("--allan", str(cut))
    err = proc.stderr.decode()
    assert proc.returncode == 0, err
    gap = [w for w in err.splitlines() if "gap(s) in time" in w or "time jumps" in w]
    assert len(gap) == 1 and "filters" not in err, err
    assert gap[0].startswith(f"warning: {cut}:2502: 1 gap(s) in time"), gap
    head = proc.stdout.decode().splitlines()[0]
    assert f"{len(keep) - 1} samples, 120.0 s (2.0 s of it in gaps) at 50 Hz" in head, head
