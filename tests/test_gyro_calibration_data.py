"""Gyro calibration on real recordings in ../shared/data (skipped when a folder is absent):
imucal's Ferraris sessions against its own example_cal.json, and a factory-calibrated
MicroStrain CX5."""

import csv
import gzip
import json
import subprocess
import sys

import numpy as np
import pytest
from test_calibration_data import AIRBRAKES, FERRARIS, STATIC_PARTS, G, read_airbrakes

from imu_tui.calibration import (
    Calibration,
    detect_static_segments,
    fit_six_position,
    group_poses,
)
from imu_tui.calibration.gyro import GyroCapture, Rotation, fit_gyro, fit_rotations, split_turning

needs_ferraris = pytest.mark.skipif(not FERRARIS.exists(), reason=f"{FERRARIS} absent")
needs_airbrakes = pytest.mark.skipif(not AIRBRAKES.exists(), reason=f"{AIRBRAKES} absent")
COUNTS_PER_G = 2048  # nominal ±16 g, 16 bit
COUNTS_PER_DPS = 16.384  # nominal ±2000 °/s, 16 bit
TURNS = ("x_rot", "y_rot", "z_rot")


def imucal_gyro_matrix():
    """imucal's ω = R_g⁻¹ K_g⁻¹ (raw − K_ga a − b_g), as °/s per nominal °/s."""
    ref = json.loads((FERRARIS / "example_cal.json").read_text())
    M = np.linalg.inv(np.array(ref["R_g"])) @ np.linalg.inv(np.array(ref["K_g"]))
    return M * COUNTS_PER_DPS, np.array(ref["b_g"])


@needs_ferraris
def test_ferraris_turns_in_raw_counts_against_imucal():
    """annotated_session.csv: the static parts give the bias, the three 360° turns about
    the vertical the matrix. imucal's result from the same file: the bias is the same
    (both are the static mean); the scale agrees within 0.2 %; imucal's R_g ≈ −I
    (it assumes the opposite sense of turn) where the turns' sense is kept here."""
    with open(FERRARIS / "annotated_session.csv") as f:
        rows = list(csv.DictReader(f))

    def part(name):
        sel = [r for r in rows if r["part"] == name]
        a = np.array([[float(r[f"acc_{c}"]) for c in "xyz"] for r in sel]) * G / COUNTS_PER_G
        w = np.array([[float(r[f"gyr_{c}"]) for c in "xyz"] for r in sel]) / COUNTS_PER_DPS
        return a, np.radians(w)

    static = [part(p) for p in STATIC_PARTS]
    accel = fit_six_position(np.array([a.mean(axis=0) for a, _ in static]), 9.81)
    n = np.array([len(w) for _, w in static])
    bias = sum(w.sum(axis=0) for _, w in static) / n.sum()
    rotations = []
    for name in TURNS:
        a, w = part(name)
        t = np.arange(len(w)) / 204.8
        u0, u1 = accel.apply(a[:20].mean(axis=0)), accel.apply(a[-20:].mean(axis=0))
        rotations.append(Rotation.from_samples(name, t, w, u0, u1, bias))
    fit = fit_rotations(bias, rotations, poses=6)
    assert fit.gyro.kind == "full" and fit.turns == 3
    ref_M, ref_b = imucal_gyro_matrix()
    np.testing.assert_allclose(np.degrees(fit.gyro.bias_array) * COUNTS_PER_DPS, ref_b, atol=0.01)
    M = fit.gyro.matrix_array
    np.testing.assert_allclose(np.abs(np.diag(M)), np.abs(np.diag(ref_M)), rtol=2e-3)
    assert np.all(np.diag(M) > 0) and np.all(np.diag(ref_M) < 0)
    # the axes: imucal takes the box's edges, this fit the measured vertical of each turn;
    # they differ by up to 2.5° (imucal's K_ga and R_a account for part of it)
    assert np.max(np.abs(M + ref_M)) < 0.045


@needs_ferraris
def test_ferraris_session_through_calibrate(tmp_path):
    """example_ferraris_session.csv (another session, datasheet units) end to end: the
    still poses, the rotations between them (which fix the gyro's sign: it turns as
    the accelerometer sees gravity move) and the three turns give a full gyro block."""
    d = np.genfromtxt(FERRARIS / "example_ferraris_session.csv", delimiter=",", names=True)
    f = tmp_path / "ferraris.csv"
    cols = (
        [d["n_samples"] / 102.4] + [d[f"acc_{c}"] for c in "xyz"] + [d[f"gyr_{c}"] for c in "xyz"]
    )
    header = "t_s,ax_mps2,ay_mps2,az_mps2,gx_dps,gy_dps,gz_dps"
    np.savetxt(f, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.10g")
    out = tmp_path / "cal.json"
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--calibrate", f, "--out", out, "--gravity", "9.81",
         "--json"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)["gyro_fit"]
    cal = Calibration.load(out)
    assert cal.gyro.kind == "full" and doc["kind"] == "full"
    turns = [r for r in doc["rotations"] if r["turn"] == "vertical turn"]
    assert len(turns) == 3 and all(abs(r["angle_deg"] - 360) < 0.5 for r in turns)
    before = sum(r["misfit_bias_only_deg"] for r in doc["rotations"])
    after = sum(r["misfit_deg"] for r in doc["rotations"])
    assert after < 0.5 * before
    # SOURCE.md: static gyro mean ≈ (−0.60, −0.37, 0.06) °/s
    np.testing.assert_allclose(np.degrees(cal.gyro.bias), [-0.60, -0.37, 0.06], atol=0.01)
    ref_M, _ = imucal_gyro_matrix()  # the other session's scale: within 1.5 %
    np.testing.assert_allclose(np.diag(cal.gyro.matrix_array), -np.diag(ref_M), rtol=0.015)


@needs_airbrakes
def test_airbrakes_factory_calibrated_gyro_and_accel_stay_near_identity():
    """Six files, each at rest and then lifted straight up and back: the accelerometer
    matrix is within 0.5 % of I, the gyro has no rotation between poses to fit a matrix
    from (bias only, I) and its bias is a hand's wobble, under 0.3 °/s."""
    caps, segs = [], []
    for name in ("xplus", "xminus", "yplus", "yminus", "zplus", "zminus"):
        t, a = read_airbrakes(name)
        with gzip.open(AIRBRAKES / f"{name}.csv.gz", "rt") as fh:
            rows = [r for r in csv.DictReader(fh) if r["scaledAccelX"]]
        w = np.array([[float(r[f"scaledGyro{c}"]) for c in "XYZ"] for r in rows])  # rad/s
        found = detect_static_segments(t, a, window_s=0.5, min_duration_s=0.5)
        segs += found
        caps.append(GyroCapture(name, t, a, w, split_turning(t, a, w, found, 0.5, 0.5)))
    accel = fit_six_position(np.array([p.mean_mps2 for p in group_poses(segs)]), G)
    assert np.max(np.abs(accel.matrix_array - np.eye(3))) < 0.005
    fit = fit_gyro(caps, accel)
    assert fit.gyro.kind == "bias-only" and "no rotation" in fit.reason
    assert np.array_equal(fit.gyro.matrix_array, np.eye(3))
    assert np.max(np.abs(np.degrees(fit.gyro.bias_array))) < 0.3
