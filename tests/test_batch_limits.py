"""``--batch`` on values no sensor reads, and on a huge gap: one line, or an honest warning."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

REC = Path(__file__).resolve().parents[1] / "recordings" / "bench.csv"


def edited(tmp_path, row, column, value, shift_after=None):
    lines = REC.read_text().splitlines()
    head = lines[0].split(",")
    for k in range(row, len(lines)) if shift_after else [row]:
        cells = lines[k].split(",")
        i = head.index(column)
        cells[i] = str(float(cells[i]) + value) if shift_after else value
        lines[k] = ",".join(cells)
    path = tmp_path / "edited.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def cli(*args):
    return subprocess.run([sys.executable, "-m", "imu_tui", *map(str, args)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize("column, value", [("ax_mps2", "1e308"), ("gz_radps", "-5e4")])
def test_a_value_no_sensor_reads_is_one_line_naming_it(tmp_path, column, value):
    path = edited(tmp_path, 2000, column, value)
    out = tmp_path / "est.csv"
    proc = cli("--batch", path, "--out", out)
    assert proc.returncode == 1 and proc.stderr.count("\n") == 1
    assert f"{path}:2001: {column} is" in proc.stderr and "not a measurement" in proc.stderr
    assert "Warning" not in proc.stderr and not out.exists()


def test_a_huge_gap_is_reported_and_turns_nothing(tmp_path):
    path = edited(tmp_path, 3000, "t_s", 1e12, shift_after=True)
    proc = cli("--batch", path, "--json")
    assert proc.returncode == 0, proc.stderr
    warnings = json.loads(proc.stdout)["warnings"]
    assert any("gap" in w and "1e+12 s" in w for w in warnings), warnings
    assert not any("turned" in w for w in warnings)


def test_epoch_times_keep_their_microseconds_in_the_estimates(tmp_path):
    """t_s of 1.7e9 s (a host clock) at 1 kHz: the reader starts such a clock at 0, and
    every estimate row keeps its own time to the microsecond (none repeats)."""
    import numpy as np

    n = 3000
    t = 1.7e9 + np.arange(n) / 1000.0
    a = np.tile([0.0, 0.0, 9.80665], (n, 1))
    path = tmp_path / "epoch.csv"
    np.savetxt(path, np.c_[t, a], delimiter=",", header="t_s,ax_mps2,ay_mps2,az_mps2",
               comments="", fmt=["%.6f", "%.9g", "%.9g", "%.9g"])  # fmt: skip
    out = tmp_path / "est.csv"
    proc = cli("--batch", path, "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    back = np.genfromtxt(out, delimiter=",", names=True)["t_s"]
    assert len(np.unique(back)) == n
    np.testing.assert_allclose(back, t - t[0], rtol=0, atol=2e-6)
