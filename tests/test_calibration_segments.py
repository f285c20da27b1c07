"""Still poses that meet with no moving sample between them are two poses: a time
gap (a reconnect during a turn) and a jump of the gravity direction (parts of a
capture joined end to end) cut a still run (imu_tui.calibration.static._pieces)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imu_tui.calibration.static import detect_static_segments, group_poses

CMD = [sys.executable, "-m", "imu_tui"]
REC = Path(__file__).resolve().parents[1] / "recordings"
SIX = REC / "six-position.csv"
FERRARIS = Path(__file__).resolve().parents[2] / "shared" / "data" / "imucal-ferraris"
needs_ferraris = pytest.mark.skipif(not FERRARIS.exists(), reason=f"{FERRARIS} absent")


def _cut(dst: Path, t0: float, t1: float) -> Path:
    """six-position.csv without the rows t0 <= t <= t1 (a reconnect during a turn)."""
    lines = SIX.read_text().splitlines()
    ti = lines[0].split(",").index("t_s")
    keep = [lines[0]] + [r for r in lines[1:] if not t0 <= float(r.split(",")[ti]) <= t1]
    dst.write_text("\n".join(keep) + "\n")
    return dst


def _calibrate(path: Path, out: Path, *extra: str) -> dict:
    proc = subprocess.run(
        [*CMD, "--calibrate", str(path), "--out", str(out), "--json", *extra],
        capture_output=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr.decode()
    return json.loads(proc.stdout)


def test_a_gap_during_a_turn_keeps_the_two_poses_apart(tmp_path):
    cut = _cut(tmp_path / "cut.csv", 7.9, 10.1)
    got = _calibrate(cut, tmp_path / "cut.json")
    want = _calibrate(SIX, tmp_path / "six.json")
    assert len(got["poses"]) == len(want["poses"]) == 6
    # the poses each side of the gap lose nothing: the same fit to 1e-4
    gc, wc = got["calibration"], want["calibration"]
    np.testing.assert_allclose(gc["bias"], wc["bias"], atol=1e-4)
    np.testing.assert_allclose(gc["matrix"], wc["matrix"], atol=1e-4)


def test_a_direction_jump_without_a_gap_splits_a_still_run():
    """Two seeded still poses (+z then +x) joined with no sample between them, on one
    evenly spaced clock: two segments, two poses, each mean within noise of its truth."""
    rng = np.random.default_rng(7)
    g, n, rate = 9.80665, 500, 100.0
    a = np.vstack([np.tile([0, 0, g], (n, 1)), np.tile([g, 0, 0], (n, 1))])
    a += rng.normal(0.0, 0.02, a.shape)
    t = np.arange(2 * n) / rate
    segs = detect_static_segments(t, a, min_duration_s=1.0)
    poses = group_poses(segs)
    assert len(segs) == 2 and len(poses) == 2
    np.testing.assert_allclose(poses[0].mean_mps2, [0, 0, g], atol=0.01)
    np.testing.assert_allclose(poses[1].mean_mps2, [g, 0, 0], atol=0.01)
    assert segs[0].stop <= n <= segs[1].start  # neither reaches across the join


def test_one_pose_across_a_small_bump_stays_one_segment():
    """A still run whose windows break on a small bump (below the pose merge angle)
    is not cut: the same single segment as before."""
    rng = np.random.default_rng(8)
    g, n = 9.80665, 1000
    a = np.tile([0.0, 0.0, g], (n, 1)) + rng.normal(0.0, 0.01, (n, 3))
    a[500:505, 0] += 0.05  # a knock: windows over it not still, the pose the same
    t = np.arange(n) / 100.0
    segs = detect_static_segments(t, a, threshold_mps2=0.015, min_duration_s=1.0)
    assert len(group_poses(segs)) == 1
    assert sum(s.n for s in segs) >= 0.9 * n


@needs_ferraris
def test_imucal_raw_count_session_through_the_cli(tmp_path):
    """imucal's annotated_session.csv (raw counts, its static parts joined end to end):
    six poses, and the accelerometer's scale and bias as imucal's example_cal.json
    (K_a counts/(m/s^2), b_a counts) to 0.2 % and 0.01 m/s^2 where its misalignment
    is small (x, y)."""
    got = _calibrate(
        FERRARIS / "annotated_session.csv",
        tmp_path / "f.json",
        "--rate",
        "204.8",
        "--sensor",
        "bmi160:accel=16g,gyro=2000dps",
        "--gravity",
        "9.81",
    )
    assert len(got["poses"]) == 6
    ref = json.loads((FERRARIS / "example_cal.json").read_text())
    k_ref = np.diag(ref["K_a"])  # counts per m/s^2
    counts_per_mps2 = 32768 / 16 / 9.80665  # the bmi160 profile's ±16 g
    k = counts_per_mps2 / np.diag(got["calibration"]["matrix"])
    np.testing.assert_allclose(k, k_ref, rtol=2e-3)
    b_ref = np.array(ref["b_a"]) / k_ref  # m/s^2
    np.testing.assert_allclose(got["calibration"]["bias"][:2], b_ref[:2], atol=0.01)


def _pose_file(path: Path, reading, n: int = 500, seed: int = 1) -> Path:
    """A still capture at 100 Hz of one pose (its mean ``reading``, m/s^2, plus seeded
    noise), with the header on line 1 and the first sample on line 2."""
    rng = np.random.default_rng(seed)
    a = np.tile(reading, (n, 1)) + rng.normal(0.0, 0.01, (n, 3))
    t = np.arange(n) / 100.0
    header = "t_s,ax_mps2,ay_mps2,az_mps2"
    np.savetxt(path, np.column_stack([t, a]), delimiter=",", header=header, comments="")
    return path


def _fails(*args: str) -> str:
    proc = subprocess.run([*CMD, *args], capture_output=True, timeout=120)
    err = proc.stderr.decode().strip()
    assert proc.returncode == 1, (proc.returncode, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_fit_errors_name_the_file_and_the_pose_line(tmp_path):
    g, th = 9.80665, np.radians(18.0)
    tilt = _pose_file(tmp_path / "tilt.csv", [g * np.sin(th), 0.0, g * np.cos(th)])
    half = _pose_file(tmp_path / "half.csv", [0.0, 0.0, g / 2])
    out = str(tmp_path / "c.json")
    assert _fails("--calibrate", str(tilt), "--out", out).startswith(
        f"imu-tui: {tilt}:2: the board is tilted 18.0 deg"
    )
    assert _fails("--calibrate", str(half), "--out", out).startswith(
        f"imu-tui: {half}:2: pose 1 reads |a| = 4.90"
    )
    line = _fails("--calibrate", str(half), "--out", out, "--fit", "six-position")
    assert line.startswith(f"imu-tui: {half}:2: pose 1 reads"), line
    flat = _pose_file(tmp_path / "flat.csv", [0.0, 0.0, g])
    line = _fails("--calibrate", str(flat), "--out", out, "--fit", "six-position")
    assert line.startswith(f"imu-tui: {flat}: a six-position fit") and "missing: +x" in line
    assert not Path(out).exists()


def test_one_gap_gives_one_gap_warning_that_names_no_filter(tmp_path):
    cut = _cut(tmp_path / "cut.csv", 7.9, 10.1)
    proc = subprocess.run(
        [*CMD, "--calibrate", str(cut), "--out", str(tmp_path / "c.json")],
        capture_output=True,
        timeout=120,
    )
    err = proc.stderr.decode()
    assert proc.returncode == 0, err
    gap = [w for w in err.splitlines() if "gap(s) in time" in w or "time jumps" in w]
    assert len(gap) == 1, err
    assert "filters" not in err and "one capture" not in err
    assert f"{cut}:792: 1 gap(s) in time" in gap[0]
