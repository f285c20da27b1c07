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
