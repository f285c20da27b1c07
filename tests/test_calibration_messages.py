"""``--calibrate``'s messages about the accelerometer fit (subprocess, real files): the
``--fit auto`` fallback, the sign convention, a single pose, and held-out residuals."""

import json

import numpy as np
from test_calibration_cli import BIAS, MG, SCALE, axes_dirs, capture, run, write_csv

from imu_tui.calibration import Calibration

G = 9.80665


def stderr_lines(proc):
    return proc.stderr.splitlines()


def tilt(deg, azimuth_deg):
    th, az = np.radians(deg), np.radians(azimuth_deg)
    return np.array([np.sin(th) * np.cos(az), np.sin(th) * np.sin(az), np.cos(th)])


def test_auto_falls_back_to_six_position_when_the_full_fit_is_ill_conditioned(tmp_path):
    """Nine orientations (the six axes and three tilts of 17° about +z) pass the count
    for a full fit but do not fix it: auto warns and fits six-position."""
    dirs = np.vstack([axes_dirs(), [tilt(17, 0), tilt(17, 120), tilt(17, 240)]])
    t, a = capture(np.random.default_rng(21), dirs)
    f = write_csv(tmp_path / "nine.csv", t, a)
    out = tmp_path / "cal.json"
    proc = run("--calibrate", f, "--out", out)
    assert proc.returncode == 0, proc.stderr
    warn = [x for x in stderr_lines(proc) if x.startswith("warning: --fit auto:")]
    assert len(warn) == 1, proc.stderr
    assert "the full fit is ill-conditioned" in warn[0] and "fell back to six-position" in warn[0]
    cal = Calibration.load(out)
    assert cal.kind == "six-position" and cal.orientations == 9
    assert np.max(np.abs(cal.bias_array - BIAS)) < 1 * MG
    # asked for outright, the full fit still refuses (exit 1, one line naming what to add)
    proc = run("--calibrate", f, "--out", tmp_path / "full.json", "--fit", "full")
    assert proc.returncode == 1 and not (tmp_path / "full.json").exists()
    assert len([x for x in stderr_lines(proc) if "too similar to fix a full fit" in x]) == 1


def pose_files(tmp_path, sign=1.0):
    names = {(0, 1): "xplus", (0, -1): "xminus", (1, 1): "y_plus", (1, -1): "y_minus",
             (2, 1): "zp", (2, -1): "zm"}  # fmt: skip
    rng = np.random.default_rng(22)
    files = []
    for (i, s), name in names.items():
        up = np.zeros(3)
        up[i] = s
        t, a = capture(rng, (sign * up)[None], still_s=3.0)
        files.append(write_csv(tmp_path / f"{name}.csv", t, a))
    return files


def test_file_names_show_a_specific_force_sensor(tmp_path):
    files = pose_files(tmp_path)
    proc = run("--calibrate", *files, "--out", tmp_path / "cal.json")
    assert proc.returncode == 0, proc.stderr
    assert "note: sign convention: specific force (reads +g on the axis named up)" in (
        stderr_lines(proc)
    )


def test_file_names_show_a_gravity_vector_sensor_and_the_matrix_is_negated(tmp_path):
    """A board that reads −g on the axis pointing up: the note says so and the
    calibration turns its readings into specific force (+g up)."""
    files = pose_files(tmp_path, sign=-1.0)
    out = tmp_path / "cal.json"
    proc = run("--calibrate", *files, "--out", out)
    assert proc.returncode == 0, proc.stderr
    notes = [x for x in stderr_lines(proc) if x.startswith("note: sign convention:")]
    assert notes == [
        "note: sign convention: gravity vector (reads -g on the axis named up); the "
        "calibration's matrix is negated so that it outputs specific force (+g up)"
    ]
    cal = Calibration.load(out)
    reading = -G * np.array([1.0, 0, 0]) * SCALE + BIAS  # xplus.csv: x up, read as -g
    np.testing.assert_allclose(cal.apply(reading), [G, 0, 0], atol=2 * MG)


def test_unnamed_files_say_the_convention_is_assumed(tmp_path):
    t, a = capture(np.random.default_rng(23), axes_dirs())
    proc = run(
        "--calibrate", write_csv(tmp_path / "tumble.csv", t, a), "--out", tmp_path / "c.json"
    )
    assert proc.returncode == 0, proc.stderr
    assert any(
        x.startswith("note: sign convention: not known") and "assumed specific force" in x
        for x in stderr_lines(proc)
    )


def test_a_file_named_for_another_axis_is_warned_about(tmp_path):
    t, a = capture(np.random.default_rng(24), np.array([[0, 0, 1.0]]))
    f = write_csv(tmp_path / "xplus.csv", t, a)  # named x up, reads z up
    proc = run("--calibrate", f, "--out", tmp_path / "c.json")
    assert proc.returncode == 0, proc.stderr
    assert f"warning: {f} reads gravity on z, not the axis its name says was up" in (
        stderr_lines(proc)
    )


def test_a_single_flat_pose_names_the_next_orientations(tmp_path):
    t, a = capture(np.random.default_rng(25), np.array([[0, 0, 1.0]]))
    out = tmp_path / "cal.json"
    proc = run("--calibrate", write_csv(tmp_path / "flat.csv", t, a), "--out", out)
    assert proc.returncode == 0, proc.stderr
    note = [x for x in stderr_lines(proc) if x.startswith("note: bias-only from one pose")]
    assert len(note) == 1, proc.stderr
    assert "folded into its bias" in note[0]
    assert note[0].endswith("capture next: +x up, -x up, +y up, -y up, -z up")
    assert Calibration.load(out).kind == "bias-only"


def test_held_out_residuals_are_not_zero_by_construction_and_find_a_moving_pose(tmp_path):
    """Six poses, six-position: the in-sample residual is 0 to rounding; the held-out one
    shows the noise of a half-pose mean, and a pose that tilted slowly stands out."""
    rng = np.random.default_rng(26)
    t, a = capture(rng, axes_dirs(), still_s=6.0)
    pose3 = (t >= 16.0) & (t < 22.0)  # the third pose (+y up) drifts by 5 mg while held
    a[pose3, 1] += np.linspace(0, 0.05, pose3.sum())
    proc = run("--calibrate", write_csv(tmp_path / "c.csv", t, a), "--out", tmp_path / "c.json",
               "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    poses = json.loads(proc.stdout)["poses"]
    assert len(poses) == 6
    inside = np.array([abs(p["residual_mps2"]) for p in poses])
    held = np.array([p["held_out_residual_mps2"] for p in poses])
    spread = np.array([p["norm_spread_mps2"] for p in poses])
    assert np.max(inside) < 1e-9
    # noise 0.01 m/s^2 per sample, ~300 samples per half: a half mean is good to ~1 mm/s^2
    steady = np.delete(held, 2)
    assert np.all(steady > 1e-6) and np.all(steady < 0.3 * MG)
    assert held[2] > 3 * np.max(steady)
    assert np.all((spread > 0.005) & (spread < 0.02))  # the per-sample noise, 0.01 per axis
    doc = json.loads(proc.stdout)["calibration"]
    np.testing.assert_allclose(doc["residual_rms_mps2"], np.sqrt(np.mean(held**2)))
