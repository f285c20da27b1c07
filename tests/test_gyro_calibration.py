"""Gyro calibration: the CAL.json format 2 block, the IMU-TK and Ferraris fits on seeded
simulations with known errors, and the block applied by ``--batch`` (every model)."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from imu_tui.calibration import Calibration, detect_static_segments, fit_full, group_poses
from imu_tui.calibration.gyro import (
    GyroCapture,
    Rotation,
    fit_gyro,
    fit_rotations,
    split_turning,
)
from imu_tui.calibration.model import GyroCalibration
from imu_tui.errors import DataError
from imu_tui.simulation import SensorModel, Simulator

G = 9.80665
DEG = np.pi / 180
#: the issue's gyro errors: 2 % scale, 1° misalignment, 0.5 °/s bias
ERRORS = dict(
    misalignment_rad=0.0,
    gyro_scale_error=(0.02, -0.02, 0.02),
    gyro_misalignment_rad=(1 * DEG, -1 * DEG, 1 * DEG),
    gyro_bias_radps=(0.5 * DEG, -0.5 * DEG, 0.5 * DEG),
)
# tolerances the tests hold the fits to
MATRIX_TOL = 1e-3  # per entry: 0.1 % of scale, 0.06° of misalignment
BIAS_TOL = 0.01 * DEG  # rad/s


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


# ---- the format -------------------------------------------------------------------------
def test_format_2_round_trip_and_format_1_still_read(tmp_path):
    gyro = GyroCalibration("full", (0.01, -0.02, 0.003), np.eye(3) * 1.01 + 0.002)
    cal = Calibration.identity().with_gyro(gyro)
    path = tmp_path / "cal.json"
    cal.save(path)
    d = json.loads(path.read_text())
    assert d["format_version"] == 2
    assert set(d["gyro"]) == {"kind", "units", "bias", "matrix"} and d["gyro"]["units"] == "rad/s"
    back = Calibration.load(path)
    assert back == cal and back.gyro == gyro
    w = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]])
    # ω = M_g (ω_raw − b_g)
    expect = (w - np.array(gyro.bias)) @ np.array(gyro.matrix).T
    np.testing.assert_allclose(back.apply_gyro(w), expect, rtol=1e-15)
    # a format 1 file (no gyro block) reads as before and leaves the gyro alone
    d1 = Calibration.identity().to_dict()
    assert d1["format_version"] == 1 and "gyro" not in d1
    one = Calibration.from_dict(d1)
    assert one.gyro is None and np.array_equal(one.apply_gyro(w), w)


@pytest.mark.parametrize(
    "gyro, message",
    [
        ({"kind": "full", "units": "deg/s", "bias": [0, 0, 0], "matrix": np.eye(3).tolist()},
         "gyro units 'deg/s'"),
        ({"kind": "wild", "units": "rad/s", "bias": [0, 0, 0], "matrix": np.eye(3).tolist()},
         "gyro kind must be one of"),
        ({"kind": "full", "units": "rad/s", "bias": [0, 0, 0], "matrix": np.zeros((3, 3)).tolist()},
         "invertible"),
        ({"kind": "full", "units": "rad/s", "bias": [99, 0, 0], "matrix": np.eye(3).tolist()},
         "within"),
        ({"kind": "full", "units": "rad/s"}, "gyro block lacks bias, matrix"),
    ],
)  # fmt: skip
def test_bad_gyro_blocks_are_refused_with_the_file_named(tmp_path, gyro, message):
    p = tmp_path / "cal.json"
    p.write_text(
        json.dumps({**Calibration.identity().to_dict(), "format_version": 2, "gyro": gyro})
    )
    with pytest.raises(DataError, match=message) as exc:
        Calibration.load(p)
    assert str(exc.value).startswith(str(p))


# ---- the fits on seeded simulations -----------------------------------------------------
def simulate(scenario, seconds, seed, **errors):
    sensor = SensorModel(profile="minimu9v5:accel=4g,gyro=1000dps", **errors)
    c = Simulator(scenario, rate_hz=100.0, seed=seed, sensor=sensor).next(int(seconds * 100))
    return sensor, c


def fit_chunk(c, accel):
    segs = detect_static_segments(c.t_s, c.accel_mps2)
    segs = split_turning(c.t_s, c.accel_mps2, c.gyro_radps, segs)
    return fit_gyro([GyroCapture("sim", c.t_s, c.accel_mps2, c.gyro_radps, segs)], accel)


@pytest.mark.parametrize("seed", [1, 2])
def test_imu_tk_fit_recovers_scale_misalignment_and_bias(seed):
    """turntable: rests joined by rotations about many axes. With the accelerometer
    calibrated (full fit, no misalignment in this sensor), M_g comes back as K_g⁻¹."""
    sensor, c = simulate("turntable", 120, seed, **ERRORS)
    segs = detect_static_segments(c.t_s, c.accel_mps2)
    accel = fit_full(np.array([p.mean_mps2 for p in group_poses(segs)]))
    fit = fit_chunk(c, accel)
    assert fit.gyro.kind == "full", fit.reason
    truth = np.linalg.inv(sensor.gyro_matrix())
    assert np.max(np.abs(fit.gyro.matrix_array - truth)) < MATRIX_TOL
    np.testing.assert_allclose(fit.gyro.bias_array, sensor.vec("gyro_bias_radps"), atol=BIAS_TOL)
    # the calibrated gyro carries gravity from pose to pose far better than the raw one
    before = np.array([m.before_deg for m in fit.motions])
    after = np.array([m.after_deg for m in fit.motions])
    assert np.median(before) > 1.0 and np.max(after) < 0.1


def test_quarter_turns_about_body_axes_only_give_bias_only_and_say_why():
    """six-position: every turn is about a body axis with gravity across it, so a tilt of
    each gyro axis towards (x + z) is invisible: bias only, with what to add."""
    sensor, c = simulate("six-position", 130, 3, **ERRORS)
    fit = fit_chunk(c, Calibration.identity())
    assert fit.gyro.kind == "bias-only"
    assert "do not fix scale and misalignment" in fit.reason and "full turn" in fit.reason
    np.testing.assert_allclose(fit.gyro.bias_array, sensor.vec("gyro_bias_radps"), atol=BIAS_TOL)
    assert np.array_equal(fit.gyro.matrix_array, np.eye(3))
    # the angles reported are those of the block applied (bias only), not of the
    # rejected matrix: the simulated quarter turns read 90° within the gyro's 2 % scale
    assert fit.motions and "opposite" not in fit.reason
    for m in fit.motions:
        assert abs(m.angle_deg - 90.0) < 5.0 or m.angle_deg > 170.0, m


def test_a_board_that_never_turns_reports_no_rotation(tmp_path):
    """bench.csv: still poses joined by strokes, no turn: bias only, every motion
    between poses reads under 1° (the rejected fit's matrix gave 38-65°), and no note
    on the gyro's sense."""
    from pathlib import Path

    rec = Path(__file__).resolve().parents[1] / "recordings" / "bench.csv"
    proc = run("--calibrate", rec, "--json", "--out", tmp_path / "cal.json")
    assert proc.returncode == 0, proc.stderr
    gyro = json.loads(proc.stdout)["gyro_fit"]
    assert gyro["kind"] == "bias-only" and len(gyro["rotations"]) > 5
    assert max(r["angle_deg"] for r in gyro["rotations"]) < 1.0
    assert "opposite" not in gyro["reason_bias_only"]


def tumble(rng, steps, K, bias, rate=100.0, hold_s=3.0, turn_s=2.0):
    """From +z up, for each (axis n (3,), angle) hold still, then turn about the body
    axis n: u(t) = exp(−θ(t)[n]×) u0, ω = θ' n, θ(τ) = (angle/2)(1 − cos πτ); a hold
    at the end. The accelerometer reads G u + noise, the gyro K ω + bias + noise."""
    from imu_tui.calibration.gyro import _rotations

    u = np.array([0.0, 0.0, 1.0])
    ups, rates = [], []
    n_hold, n_turn = int(hold_s * rate), int(turn_s * rate)
    for axis, angle in steps:
        ups.append(np.tile(u, (n_hold, 1)))
        rates.append(np.zeros((n_hold, 3)))
        n = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        tau = np.arange(1, n_turn + 1) / n_turn
        th = angle / 2 * (1 - np.cos(np.pi * tau))
        th_dot = angle / 2 * np.pi / turn_s * np.sin(np.pi * tau)
        ups.append(np.einsum("kij,j->ki", _rotations(-th[:, None] * n), u))
        rates.append(th_dot[:, None] * n)
        u = ups[-1][-1]
    ups.append(np.tile(u, (n_hold, 1)))
    rates.append(np.zeros((n_hold, 3)))
    up, w_true = np.vstack(ups), np.vstack(rates)
    a = G * up + rng.normal(0, 0.01, up.shape)
    w = w_true @ K.T + bias + rng.normal(0, 2e-3, up.shape)
    return np.arange(len(up)) / rate, a, w


@pytest.mark.parametrize("diagonals, kind", [(0, "bias-only"), (3, "full")])
def test_the_readme_procedure_six_faces_then_three_diagonal_quarter_turns(diagonals, kind):
    """The six faces by quarter turns about body axes alone: bias only; three more
    quarter turns about diagonals (README, "Gyro calibration", step 3): the matrix."""
    sensor = SensorModel(**ERRORS)
    K, bias = sensor.gyro_matrix(), sensor.vec("gyro_bias_radps")
    x, y, z = np.eye(3)
    q = np.pi / 2
    faces = [(y, q), (z, q), (-x, q), (y, q), (z, q), (-x, q)]  # +z +x +y -z -x -y +z
    steps = faces + [(x + y, q), (y + z, q), (x - z, q)][:diagonals]
    t, a, w = tumble(np.random.default_rng(8), steps, K, bias)
    segs = split_turning(t, a, w, detect_static_segments(t, a))
    assert len(segs) == len(steps) + 1
    fit = fit_gyro([GyroCapture("tumble", t, a, w, segs)], Calibration.identity())
    assert fit.gyro.kind == kind, fit.reason
    np.testing.assert_allclose(fit.gyro.bias_array, bias, atol=BIAS_TOL)
    if kind == "full":
        assert np.max(np.abs(fit.gyro.matrix_array - np.linalg.inv(K))) < MATRIX_TOL


def vertical_turn(rng, axis, sense, K, bias, rate=100.0, hold_s=2.0, turn_s=4.0, noise=2e-3):
    """Rest with body ``axis`` up, one full turn about it, rest: t, accel, gyro (raw)."""
    n_hold, n_turn = int(hold_s * rate), int(turn_s * rate)
    tau = np.arange(n_turn) / n_turn
    rate_true = np.zeros((2 * n_hold + n_turn, 3))
    # θ(τ) = π (1 − cos πτ): 0 → 2π, θ' = π² sin(πτ) / T
    rate_true[n_hold : n_hold + n_turn, axis] = sense * np.pi**2 * np.sin(np.pi * tau) / turn_s
    up = np.zeros(3)
    up[axis] = G
    n = len(rate_true)
    accel = up + rng.normal(0, 0.01, (n, 3))
    gyro = rate_true @ K.T + bias + rng.normal(0, noise, (n, 3))
    return np.arange(n) / rate, accel, gyro


def test_ferraris_turns_about_the_vertical_fix_the_matrix():
    """Three full turns, each about the axis held vertical (gravity cannot see them):
    the known angle 2π about the measured vertical gives the whole M_g."""
    rng = np.random.default_rng(7)
    sensor = SensorModel(**ERRORS)
    K, bias = sensor.gyro_matrix(), sensor.vec("gyro_bias_radps")
    caps = []
    for axis, sense in ((0, 1), (1, -1), (2, 1)):
        t, a, w = vertical_turn(rng, axis, sense, K, bias)
        segs = detect_static_segments(t, a)
        assert len(segs) == 1  # the accelerometer sees no turn at all
        segs = split_turning(t, a, w, segs)
        assert len(segs) == 2  # the gyro does
        caps.append(GyroCapture(f"turn{axis}", t, a, w, segs))
    fit = fit_gyro(caps, Calibration.identity())
    assert fit.gyro.kind == "full" and fit.turns == 3
    assert np.max(np.abs(fit.gyro.matrix_array - np.linalg.inv(K))) < MATRIX_TOL
    np.testing.assert_allclose(fit.gyro.bias_array, bias, atol=BIAS_TOL)
    assert all(abs(m.angle_deg - 360) < 0.1 for m in fit.motions)


def test_a_gyro_wired_opposite_to_the_accelerometer_is_found():
    """x reads −ω_x: the start among diag(±1) finds it; the fit carries the sign."""
    sensor, c = simulate("turntable", 120, 4, **ERRORS)
    flip = np.diag([-1.0, 1.0, 1.0])
    c.gyro_radps = c.gyro_radps @ flip
    segs = detect_static_segments(c.t_s, c.accel_mps2)
    accel = fit_full(np.array([p.mean_mps2 for p in group_poses(segs)]))
    fit = fit_chunk(c, accel)
    truth = np.linalg.inv(sensor.gyro_matrix()) @ flip
    assert fit.gyro.kind == "full"
    assert np.max(np.abs(fit.gyro.matrix_array - truth)) < MATRIX_TOL


def test_fit_rotations_without_rotations_is_bias_only():
    fit = fit_rotations(np.array([0.01, 0.0, 0.0]), [], poses=2)
    assert fit.gyro.kind == "bias-only" and "no rotation" in fit.reason
    r = Rotation.from_samples("w", np.arange(3) * 0.01, np.zeros((3, 3)), [0, 0, 1], [0, 0, 1], 0)
    assert np.array_equal(r.raw_rotation, np.zeros(3))


# ---- end to end: --calibrate writes the block, --batch applies it -----------------------
def test_calibrate_a_simulated_turntable_writes_a_full_gyro_block(tmp_path):
    rec = tmp_path / "tt.csv"
    proc = run("--simulate", "turntable", "--out", rec, "--duration", 120, "--seed", 5, "-q")
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "cal.json"
    proc = run("--calibrate", rec, "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    cal = Calibration.load(out)
    assert cal.format_version == 2 and cal.gyro.kind == "full"
    assert doc["gyro_fit"]["kind"] == "full" and len(doc["gyro_fit"]["rotations"]) > 10
    model = json.loads((tmp_path / "tt.csv.meta.json").read_text())["simulated"]["sensor_model"]
    sensor = SensorModel(**{k: tuple(v) if isinstance(v, list) else v for k, v in model.items()})
    # the gyro comes out in the calibrated accelerometer's frame: Q = T K_a (a rotation,
    # T the triangular full fit); the truth there is Q K_g⁻¹
    Q = cal.matrix_array @ sensor.accel_matrix()
    truth = Q @ np.linalg.inv(sensor.gyro_matrix())
    assert np.max(np.abs(cal.gyro.matrix_array - truth)) < MATRIX_TOL
    np.testing.assert_allclose(cal.gyro.bias, model["gyro_bias_radps"], atol=BIAS_TOL)


def read_columns(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def write_si(path, cols, gyro):
    names = ["t_s", "ax_mps2", "ay_mps2", "az_mps2", "gx_radps", "gy_radps", "gz_radps"]
    data = np.column_stack([cols["t_s"], cols["ax_mps2"], cols["ay_mps2"], cols["az_mps2"], gyro])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


@pytest.mark.parametrize("model", ["ins", "velocity"])
def test_batch_applies_the_gyro_block(tmp_path, model):
    """The block applied by the pipeline equals the same correction made to the file
    beforehand, for ins (which turns with the gyro) and a sensor-frame model."""
    rec = tmp_path / "walk.csv"
    proc = run("--simulate", "walk", "--out", rec, "--duration", 30, "--seed", 2,
               "--sensor", "minimu9v5:accel=4g,gyro=1000dps", "-q")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    cols = read_columns(rec)
    w = np.column_stack([cols["gx_radps"], cols["gy_radps"], cols["gz_radps"]])
    gyro = GyroCalibration("full", (0.0157, -0.0105, 0.0209), np.eye(3) * 0.997 + 0.001)
    with_block = tmp_path / "cal2.json"
    Calibration.identity().with_gyro(gyro).save(with_block)
    without = tmp_path / "cal1.json"
    Calibration.identity().save(without)
    raw_file, pre_file = tmp_path / "raw.csv", tmp_path / "pre.csv"
    write_si(raw_file, cols, w)
    write_si(pre_file, cols, gyro.apply(w))
    outs = {}
    for name, f, cal in (("block", raw_file, with_block), ("pre", pre_file, without),
                         ("none", raw_file, without)):  # fmt: skip
        est = tmp_path / f"{name}.est.csv"
        proc = run("--batch", f, "--model", model, "--calibration", cal, "--out", est, "-q")
        assert proc.returncode == 0, proc.stderr
        outs[name] = read_columns(est)
    keys = [k for k in outs["block"] if k.startswith(("v", "p")) and "true" not in k]
    assert keys
    for k in keys:
        np.testing.assert_allclose(outs["block"][k], outs["pre"][k], rtol=1e-9, atol=1e-9)
    if model == "ins":  # the gyro matters to ins: without the block the estimates differ
        assert max(np.nanmax(np.abs(outs["block"][k] - outs["none"][k])) for k in keys) > 1e-3


def test_calibrate_without_gyro_columns_writes_format_1_and_a_bad_gyro_fails_cleanly(tmp_path):
    sensor, c = simulate("six-position", 70, 9)
    keep = np.column_stack([c.t_s, c.accel_mps2])
    f = tmp_path / "accel.csv"
    np.savetxt(f, keep, delimiter=",", header="t_s,ax_mps2,ay_mps2,az_mps2", comments="",
               fmt="%.9g")  # fmt: skip
    out = tmp_path / "cal.json"
    proc = run("--calibrate", f, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "gyro: no gyro block (the captures have no gyro columns)" in proc.stdout
    assert json.loads(out.read_text())["format_version"] == 1
    # a gyro column in °/s labelled rad/s... beyond any bias: one line, exit 1, no file
    bad = tmp_path / "bad.csv"
    gyro = c.gyro_radps + [60.0, 0.0, 0.0]
    np.savetxt(bad, np.column_stack([keep, gyro]), delimiter=",", comments="", fmt="%.9g",
               header="t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps")  # fmt: skip
    out2 = tmp_path / "cal2.json"
    proc = run("--calibrate", bad, "--out", out2, "-q")
    assert proc.returncode == 1 and not out2.exists()
    assert proc.stderr.count("\n") == 1 and f"{bad}: the gyro gives no usable" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_blocks_of_steps_carry_gravity_as_the_steps_do(monkeypatch):
    """At 1 kHz the steps go in 10 ms blocks (second-order BCH with cof(M)); the
    carried gravity direction matches the step-by-step product to 1e-7 rad."""
    import imu_tui.calibration.gyro as gyro

    rng = np.random.default_rng(11)
    t = np.arange(2001) / 1000.0
    w = np.column_stack([np.sin(3 * t + k) * 2.0 for k in range(3)])  # rad/s, ~100 °/s
    M = np.eye(3) + rng.normal(0, 0.02, (3, 3))
    u0, bias = np.array([0.0, 0.0, 1.0]), np.array([0.01, -0.01, 0.02])
    blocked = Rotation.from_samples("b", t, w, u0, u0, bias)
    monkeypatch.setattr(gyro, "BLOCK_S", 1e-9)  # one step per block
    steps = Rotation.from_samples("s", t, w, u0, u0, bias)
    assert len(blocked.p1) == 200 and len(steps.p1) == 2000 and not steps.p2.any()
    np.testing.assert_allclose(blocked.raw_rotation, steps.raw_rotation, atol=1e-12)
    a, b = gyro._carried(M, blocked), gyro._carried(M, steps)
    assert np.linalg.norm(a - b) < 1e-7
    assert np.linalg.norm(b - u0) > 0.1  # it did turn
    blocked.p2[:] = 0.0  # without the second-order term: 2e-4 rad off
    assert np.linalg.norm(gyro._carried(M, blocked) - b) > 1e-5
