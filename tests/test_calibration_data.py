"""Calibration on real recordings in ../shared/data (skipped when the folder is absent)."""

import csv
import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from imu_tui.calibration import detect_static_segments, fit_six_position, group_poses

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
FERRARIS = DATA / "imucal-ferraris"
AIRBRAKES = DATA / "airbrakes-cx5-six-orientation"
G = 9.80665
STATIC_PARTS = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")

needs_ferraris = pytest.mark.skipif(not FERRARIS.exists(), reason=f"{FERRARIS} absent")
needs_airbrakes = pytest.mark.skipif(not AIRBRAKES.exists(), reason=f"{AIRBRAKES} absent")


@needs_ferraris
def test_ferraris_raw_counts_six_position():
    """Raw counts with `part` labels: after calibration every static pose reads |g|
    within 0.5 %, and bias and scale agree with imucal's own Ferraris result."""
    with open(FERRARIS / "annotated_session.csv") as f:
        rows = list(csv.DictReader(f))
    counts_per_si = 2048 / G  # nominal 16-bit ±16 g; the fit finds the true scale
    means = []
    for part in STATIC_PARTS:
        acc = np.array([[float(r[f"acc_{a}"]) for a in "xyz"] for r in rows if r["part"] == part])
        assert len(acc) > 500
        means.append(acc.mean(axis=0) / counts_per_si)
    means = np.array(means)
    before = np.abs(np.linalg.norm(means, axis=1) / 9.81 - 1)
    assert before.max() > 0.02  # the raw sensor is off by a few %
    cal = fit_six_position(means, 9.81)
    after = np.abs(np.linalg.norm(cal.apply(means), axis=1) / 9.81 - 1)
    assert after.max() < 0.005, after
    ref = json.loads((FERRARIS / "example_cal.json").read_text())
    bias_counts = cal.bias_array * counts_per_si
    np.testing.assert_allclose(bias_counts, ref["b_a"], atol=1.0)  # counts
    k_a = counts_per_si / np.diag(cal.matrix_array)  # counts per m/s^2
    np.testing.assert_allclose(k_a, np.diag(ref["K_a"]), rtol=2e-3)


@needs_ferraris
def test_ferraris_session_detected_automatically():
    """The un-annotated m/s^2 session: the still poses are found without labels,
    never inside the 360° turns, and the six-position fit brings every listed
    static section to |g| within 0.5 %."""
    d = np.genfromtxt(FERRARIS / "example_ferraris_session.csv", delimiter=",", names=True)
    sections = json.loads((FERRARIS / "example_ferraris_session_list.json").read_text())
    t = d["n_samples"] / 102.4
    a = np.column_stack([d["acc_x"], d["acc_y"], d["acc_z"]])
    segs = detect_static_segments(t, a, window_s=0.5, min_duration_s=2.0)
    for name, sec in sections.items():
        if name.endswith("_rot"):
            for s in segs:  # no still segment reaches into a turn (beyond 0.1 s of
                # the hand-picked window's edge)
                overlap = min(s.stop, sec["end"]) - max(s.start, sec["start"])
                assert overlap < 0.1 * 102.4, (name, s)
    poses = group_poses(segs)
    assert len(poses) == 6
    means = np.array([p.mean_mps2 for p in poses])
    for part in STATIC_PARTS:  # each listed section is one of the detected poses
        ref = a[sections[part]["start"] : sections[part]["end"]].mean(axis=0)
        # (a pose also merges later rests at nearly the same angle: allow 0.3 deg)
        assert np.min(np.linalg.norm(means - ref, axis=1)) < 0.05
    cal = fit_six_position(means, 9.81)
    np.testing.assert_allclose(cal.bias_array, [0.54, -0.62, 0.40], atol=0.01)  # SOURCE.md
    for part in STATIC_PARTS:
        sec = sections[part]
        norm = np.linalg.norm(cal.apply(a[sec["start"] : sec["end"]].mean(axis=0)))
        assert abs(norm / 9.81 - 1) < 0.005, (part, norm)


def read_airbrakes(name: str) -> tuple[np.ndarray, np.ndarray]:
    with gzip.open(AIRBRAKES / f"{name}.csv.gz", "rt") as f:
        rows = [r for r in csv.DictReader(f) if r["scaledAccelX"]]  # raw IMU packets
    t_ns = np.array([int(r["timestamp"]) for r in rows])
    acc_g = np.array([[float(r[f"scaledAccel{a}"]) for a in "XYZ"] for r in rows])
    return (t_ns - t_ns[0]) * 1e-9, acc_g * G


@needs_airbrakes
def test_airbrakes_factory_calibrated_imu_stays_near_identity():
    segs = []
    for name in ("xplus", "xminus", "yplus", "yminus", "zplus", "zminus"):
        t, a = read_airbrakes(name)
        found = detect_static_segments(t, a, window_s=0.5, min_duration_s=0.5)
        assert found and found[0].t_start_s == 0.0  # each file starts at rest
        assert all(s.duration_s < 2.6 for s in found)  # and moves afterwards
        segs += found
    poses = group_poses(segs)
    assert len(poses) == 6
    means = np.array([p.mean_mps2 for p in poses])
    cal = fit_six_position(means, G)
    assert np.max(np.abs(cal.matrix_array - np.eye(3))) < 0.005
    assert np.max(np.abs(cal.bias_array)) < 0.002 * G
    after = np.linalg.norm(cal.apply(means), axis=1) / G
    assert np.max(np.abs(after - 1)) < 0.002, after
