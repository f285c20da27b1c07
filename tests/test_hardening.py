"""One line, the right exit code, nothing written, for the inputs that used to end in a
traceback, an unbounded read or a silent null: non-finite or out-of-range option
values, an unknown port URL, a constant axis for --allan, cells of 1e308, a capture
too long to hold, a time jump, and --plot of deviations that are partly zero."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_safety import one_error_line, snapshot  # (tests/ is on sys.path)

from imu_tui.calibration.allan import allan_deviation
from imu_tui.commands.calibration import MAX_ACCEL_MPS2, MAX_SAMPLES
from imu_tui.errors import DataError

CMD = [sys.executable, "-m", "imu_tui"]
RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"


def run(*args: object, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*CMD, *map(str, args)], capture_output=True, text=True, timeout=300, cwd=cwd
    )


def copy(tmp_path: Path, name: str) -> Path:
    shutil.copyfile(RECORDINGS / name, tmp_path / name)
    return tmp_path / name


def write_static(path: Path, n: int = 3000, edit=None) -> Path:
    """A 100 Hz static capture (seeded noise) as a recording CSV; ``edit(t, a)`` may
    change it first."""
    rng = np.random.default_rng(7)
    t = np.arange(n) / 100.0
    a = np.c_[rng.normal(0, 0.01, n), rng.normal(0, 0.01, n), 9.8 + rng.normal(0, 0.01, n)]
    if edit is not None:
        edit(t, a)
    rows = "".join(f"{t[i]:.6f},{a[i, 0]:.17g},{a[i, 1]:.17g},{a[i, 2]:.17g}\n" for i in range(n))
    path.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n" + rows)
    return path


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--batch", "bench.csv", "--rate", "inf"], "--rate must be a finite number in"),
        (["--batch", "bench.csv", "--rate", "1e-320"], "--rate must be a finite number in"),
        (["--allan", "static.csv", "--rate", "nan"], "--rate must be a finite number in"),
        (["--calibrate", "six-position.csv", "--still-window", "inf"], "--still-window must be"),
        (["--calibrate", "six-position.csv", "--gravity", "inf"], "--gravity must be"),
        (["--batch", "bench.csv", "--gravity", "inf"], "--gravity must be"),
        (["--batch", "bench.csv", "--q", "1,inf", "--axes", "x,y"], "--q must be a finite"),
        (["--batch", "bench.csv", "--lambda-max", "inf"], "--lambda-max must be a finite"),
        (["--batch", "bench.csv", "--model-error", "bias=1e308"], "--model-error bias must be"),
        (["--batch", "bench.csv", "--model", "ins", "--zaru-after", "nan"], "--zaru-after must"),
        (["--simulate", "static", "--duration", "inf"], "--duration must be a finite number"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_option_values_are_checked_naming_the_option(tmp_path, argv, expected):
    for name in ("bench.csv", "static.csv", "six-position.csv"):
        copy(tmp_path, name)
    out = tmp_path / "out.file"
    before = snapshot(tmp_path)
    line = one_error_line(run(*argv, "--out", out, "-q", cwd=tmp_path), code=2)
    assert line.startswith(f"imu-tui: error: {expected}"), line
    assert "--sensor" not in line  # blamed on the option given, not another
    assert snapshot(tmp_path) == before  # no output, no temporary left


def test_a_value_at_an_allowed_edge_still_runs(tmp_path):
    """The checks refuse only what overflows: inf for --zaru-after means off."""
    proc = run(
        "--batch", copy(tmp_path, "walk.csv"), "--model", "ins", "--zaru-after", "inf", "-q",
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr


def test_record_with_an_unknown_url_scheme_leaves_the_old_file(tmp_path):
    old = tmp_path / "r.csv"
    old.write_text("t_s,ax_mps2\n0,1\n")
    before = snapshot(tmp_path)
    argv = ("--record", old, "--port", "bogus://x", "--duration", "1", "--force", "-q")
    line = one_error_line(run(*argv, cwd=tmp_path))
    assert line == "imu-tui: bogus://x: cannot open: invalid URL, protocol 'bogus' not known"
    assert snapshot(tmp_path) == before


def test_allan_on_a_constant_axis_names_the_axis(tmp_path):
    def stuck(t, a):
        a[:, 1] = 0.0

    rec = write_static(tmp_path / "stuck.csv", edit=stuck)
    before = snapshot(tmp_path)
    line = one_error_line(run("--allan", rec, "--out", tmp_path / "a.json", cwd=tmp_path))
    assert line.startswith(f"imu-tui: {rec}: ay does not change (Allan deviation 0 at every tau)")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("mode", ["allan", "calibrate"])
@pytest.mark.parametrize("value", [5000.0, 1e308])
def test_a_cell_no_accelerometer_reads_is_refused_naming_file_and_line(tmp_path, mode, value):
    """1e308 is refused by the reader (no sensor reads it); 5000 m/s² (500 g) by the
    static capture's own limit (±100 g)."""

    def huge(t, a):
        a[100, 0] = value

    rec = write_static(tmp_path / "huge.csv", edit=huge)
    before = snapshot(tmp_path)
    line = one_error_line(run(f"--{mode}", rec, "--out", tmp_path / "o.json", cwd=tmp_path))
    if value > 1e4:
        assert line == (
            f"imu-tui: {rec}:102: ax_mps2 is 1e+308: beyond ±10000 m/s^2, not a measurement "
            "(check the column's unit, --units)"
        )
    else:
        assert line == (
            f"imu-tui: {rec}:102: ax = 5000 m/s^2 is beyond ±{MAX_ACCEL_MPS2:g} m/s^2 (±100 g): "
            "not an accelerometer reading"
        )
    assert snapshot(tmp_path) == before


def test_a_time_jump_of_1e12_s_is_named(tmp_path):
    def jump(t, a):
        t[1500:] += 1e12

    rec = write_static(tmp_path / "jump.csv", edit=jump)
    proc = run("--calibrate", rec, "--out", tmp_path / "cal.json", "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    # one warning for the one gap (the reader's, worded for --calibrate)
    (gap,) = [w for w in proc.stderr.splitlines() if "gap(s) in time" in w or "time jumps" in w]
    assert gap.startswith(f"warning: {rec}:1502: 1 gap(s) in time") and "longest 1e+12 s" in gap
    assert "filters" not in proc.stderr


@pytest.mark.parametrize("mode", ["allan", "calibrate"])
def test_a_capture_too_long_to_hold_is_refused_before_it_is_read(tmp_path, mode):
    """The limit (MAX_SAMPLES rows) lowered to 2000 in the subprocess, so a small file
    shows what a long one gets: one line naming the file, the line and the size."""
    assert MAX_SAMPLES >= 1_000_000
    rec = write_static(tmp_path / "long.csv")
    script = (
        "import sys; import imu_tui.commands.calibration as c; c.MAX_SAMPLES = 2000; "
        "from imu_tui.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    before = snapshot(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-c", script, f"--{mode}", str(rec), "--out", str(tmp_path / "o.json")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    line = one_error_line(proc)
    assert line.startswith(f"imu-tui: {rec}:")
    assert "capture too long: more than 2000 samples (held in memory, about 100 bytes each)" in line
    assert snapshot(tmp_path) == before


def test_allan_plot_leaves_out_zero_deviations_and_refuses_none():
    from imu_tui.commands.calibration import Capture, allan_summary
    from imu_tui.termplot import allan_plot

    rng = np.random.default_rng(3)
    y = np.round(rng.normal(0, 0.01, (4000, 3)), 2)  # quantised: some tau give exactly 0
    y[:, 2] = np.where(np.arange(4000) % 2 == 0, 0.01, -0.01)  # alternating: 0 at even m
    res = allan_deviation(y, 100.0)
    assert (res.adev == 0).any()
    t = np.arange(4000) / 100.0
    doc = allan_summary(Capture("q.csv", t, y, np.arange(4000) + 2, "mps2", 100.0), res)
    assert "adev z" in allan_plot(doc, res)
    res.adev[:] = 0.0
    with pytest.raises(DataError, match="no positive, finite Allan deviation"):
        allan_plot(doc, res)
