"""The simulated IMU: truth kinematics, sensor error statistics, quantisation,
chunking invariance, the scenarios' shapes, and ``imu-tui --simulate``."""

from __future__ import annotations

import json
import math
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.cli import main
from imu_tui.io.profiles import STANDARD_GRAVITY, get_profile
from imu_tui.io.table import open_table
from imu_tui.simulation import SCENARIOS, Motion, SensorModel, SimChunk, Simulator, simulate

G = STANDARD_GRAVITY
FLAT = ("bench", "thesis-ramp", "white-accel", "static")


def trapezoid_velocity(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Slow obvious reference: v_k = v_{k-1} + ½ (a_{k-1} + a_k) Δt_k, v_0 = 0."""
    v = np.zeros_like(a)
    for k in range(1, len(t)):
        v[k] = v[k - 1] + 0.5 * (a[k - 1] + a[k]) * (t[k] - t[k - 1])
    return v


@pytest.mark.parametrize("scenario", FLAT)
def test_true_velocity_is_the_integral_of_true_acceleration(scenario):
    rec = simulate(scenario, duration_s=40, rate_hz=100, seed=3)
    kinematic = rec.accel_true_mps2 - np.array([0.0, 0.0, G])  # flat: z up
    v_ref = trapezoid_velocity(rec.t_s, kinematic)
    np.testing.assert_allclose(rec.vel_true_mps, v_ref, rtol=0, atol=1e-9)
    assert np.all(rec.gyro_true_radps == 0)


def test_thesis_ramp_is_a_parabola():
    m = Motion()
    rec = simulate("thesis-ramp", duration_s=30, rate_hz=50, seed=0, motion=m)
    t = rec.t_s[:, None]
    jerk = np.array(m.ramp_jerk_mps3)
    np.testing.assert_allclose(rec.accel_true_mps2[:, :2], (jerk * t)[:, :2], atol=1e-12)
    np.testing.assert_allclose(rec.vel_true_mps, 0.5 * jerk * t * t, atol=1e-12)
    assert jerk[0] > 0 and jerk[1] > 0


def test_white_accel_has_the_configured_std_and_no_correlation():
    rec = simulate("white-accel", duration_s=200, rate_hz=100, seed=5)
    a = rec.accel_true_mps2[:, :2]
    n = a.shape[0]
    std = a.std(axis=0)
    assert np.all(np.abs(std - 1.0) < 5 / math.sqrt(2 * n))  # 5 sigma of a sample std
    lag1 = np.mean(a[1:] * a[:-1], axis=0)
    assert np.all(np.abs(lag1) < 5 / math.sqrt(n))
    assert np.all(rec.accel_true_mps2[:, 2] == G)


def test_six_position_truth_is_at_rest_and_turns_the_gravity_vector():
    m = Motion(pose_s=3.0, turn_s=1.0)
    rate = 100.0
    rec = simulate("six-position", duration_s=6 * 4.0, rate_hz=rate, seed=0, motion=m)
    assert np.all(rec.vel_true_mps == 0)
    np.testing.assert_allclose(np.linalg.norm(rec.accel_true_mps2, axis=1), G, atol=1e-12)
    # rest segments: one per pose, in the order +z, +x, +y, -z, -x, -y
    still = rec.still.astype(int)
    starts = np.flatnonzero(np.diff(np.concatenate([[0], still])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([still, [0]])) == -1) + 1
    assert len(starts) == 6
    want = ["+z", "+x", "+y", "-z", "-x", "-y"]
    measured = []
    for lo, hi in zip(starts, ends, strict=True):
        assert (hi - lo) / rate >= m.pose_s - 0.02
        f_true = rec.accel_true_mps2[lo:hi].mean(axis=0)
        f_meas = rec.accel_mps2[lo:hi].mean(axis=0)
        axis = int(np.argmax(np.abs(f_meas)))
        measured.append(("+" if f_meas[axis] > 0 else "-") + "xyz"[axis])
        e = np.zeros(3)
        e["xyz".index(measured[-1][1])] = 1.0 if measured[-1][0] == "+" else -1.0
        np.testing.assert_allclose(f_true, G * e, atol=1e-12)
        assert abs(abs(f_meas[axis]) - G) < 0.1 * G  # within the sensor errors
    assert measured == want
    # each turn: the gyro truth integrates to a quarter turn about u_a x u_b (sign: -)
    for i in range(5):
        lo, hi = ends[i] - 1, starts[i + 1] + 1
        angle = np.trapezoid(rec.gyro_true_radps[lo:hi], rec.t_s[lo:hi], axis=0)
        ua, ub = (np.zeros(3), np.zeros(3))
        ua["xyz".index(want[i][1])] = 1 if want[i][0] == "+" else -1
        ub["xyz".index(want[i + 1][1])] = 1 if want[i + 1][0] == "+" else -1
        np.testing.assert_allclose(angle, -(math.pi / 2) * np.cross(ua, ub), atol=5e-4)


def test_six_position_up_vector_follows_the_gyro():
    # Integrate du/dt = u x ω (the world's up seen from the turning board) with RK4
    # on the gyro truth: it must carry +z to +x over the first turn.
    m = Motion(pose_s=1.0, turn_s=2.0)
    rate = 1000.0
    rec = simulate("six-position", duration_s=3.01, rate_hz=rate, seed=0, motion=m)
    u = np.array([0.0, 0.0, 1.0])
    w, dt = rec.gyro_true_radps, 1.0 / rate
    for k in range(len(rec) - 1):
        wm = 0.5 * (w[k] + w[k + 1])
        k1 = np.cross(u, w[k])
        k2 = np.cross(u + 0.5 * dt * k1, wm)
        k3 = np.cross(u + 0.5 * dt * k2, wm)
        k4 = np.cross(u + dt * k3, w[k + 1])
        u = u + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(u, [1.0, 0.0, 0.0], atol=1e-5)  # O(Δt²): ω at the midpoint
    assert abs(np.linalg.norm(u) - 1) < 1e-9
    np.testing.assert_allclose(rec.accel_true_mps2[-1], [G, 0.0, 0.0], atol=1e-12)


def test_bench_strokes_stops_and_exact_zero_velocity():
    m = Motion()
    rate = 100.0
    rec = simulate("bench", duration_s=120, rate_hz=rate, seed=7, motion=m)
    v, a = rec.vel_true_mps, rec.accel_true_mps2 - [0, 0, G]
    assert np.all(v[:, 2] == 0) and np.all(a[:, 2] == 0)
    # initial rest
    n_rest = int(m.rest_s * rate)
    assert np.all(v[:n_rest] == 0) and rec.still[:n_rest].all()
    moving = np.any(v != 0, axis=1)
    # segments of motion: one axis each, peak speed and acceleration in range
    edges = np.diff(np.concatenate([[0], moving.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    assert len(starts) >= 12
    axes = []
    for lo, hi in zip(starts, ends, strict=True):
        seg_v, seg_a = v[lo - 1 : hi + 1], a[lo - 1 : hi + 1]
        axis = int(np.argmax(np.abs(seg_v).max(axis=0)))
        axes.append(axis)
        assert np.all(seg_v[:, 1 - axis] == 0)
        peak_v, peak_a = np.abs(seg_v[:, axis]).max(), np.abs(seg_a[:, axis]).max()
        assert 0.3 * 0.99 <= peak_v <= 1.0 * 1.01
        assert 0.5 * 0.9 <= peak_a <= 2.0 * 1.1
        assert seg_v[0, axis] == 0 and seg_v[-1, axis] == 0  # exactly zero at the stops
    # strokes go +x, -x, +y, -y, ...; each back stroke mirrors its forward stroke
    assert axes[:8] == [0, 0, 1, 1, 0, 0, 1, 1]
    for i in range(0, len(starts) - 1, 2):
        fwd = v[starts[i] : ends[i]].sum(axis=0)
        back = v[starts[i + 1] : ends[i + 1]].sum(axis=0)
        np.testing.assert_allclose(fwd, -back, atol=1e-9)
    # stops between strokes last 2-4 s and are marked still
    gaps = (starts[1:] - ends[:-1]) / rate
    assert np.all(gaps >= m.stop_s[0] - 0.02) and np.all(gaps <= m.stop_s[1] + 0.02)
    np.testing.assert_array_equal(rec.still, ~np.any((v != 0) | (a != 0), axis=1))


def test_bench_stops_can_be_set_for_zero_velocity_tests():
    m = Motion(stop_s=(1.0, 1.5), rest_s=0.5)
    rec = simulate("bench", duration_s=60, rate_hz=50, seed=1, motion=m)
    moving = np.any(rec.vel_true_mps != 0, axis=1).astype(int)
    edges = np.diff(np.concatenate([[0], moving, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    gaps = (starts[1:] - ends[:-1]) / 50.0
    assert np.all((gaps >= 1.0 - 0.04) & (gaps <= 1.5 + 0.04))


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_chunks_concatenate_to_one_call(scenario):
    rng = np.random.default_rng(11)
    sizes = [0, 1, 2, 7, 100, 999, 1, 3000, 55, 1234]
    sim = Simulator(scenario, rate_hz=100.0, seed=42)
    parts = [sim.next(int(n)) for n in sizes + list(rng.integers(0, 500, 5))]
    whole = Simulator(scenario, rate_hz=100.0, seed=42).next(sum(len(p) for p in parts))
    joined = SimChunk.concat(parts)
    for name in whole.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(joined, name), getattr(whole, name), err_msg=name)


def test_seeds_change_the_noise_and_the_plan():
    a = simulate("bench", duration_s=30, seed=1)
    b = simulate("bench", duration_s=30, seed=1)
    c = simulate("bench", duration_s=30, seed=2)
    np.testing.assert_array_equal(a.accel_raw, b.accel_raw)
    assert not np.array_equal(a.accel_raw, c.accel_raw)
    assert not np.array_equal(a.vel_true_mps, c.vel_true_mps)


def test_static_accel_statistics_match_bias_and_noise_density():
    bias = np.array([0.05, -0.2, 0.1])
    density = 150e-6 * G  # m/s^2/sqrt(Hz)
    rate = 200.0
    sensor = SensorModel.ideal("minimu9v5").with_(bias_mps2=tuple(bias), noise_density=density)
    rec = simulate("static", duration_s=100, rate_hz=rate, seed=9, sensor=sensor)
    a = rec.accel_mps2
    n = a.shape[0]
    sigma = density * math.sqrt(rate)  # noise std per sample
    q = get_profile("minimu9v5").accel_scale
    var = sigma**2 + q**2 / 12  # plus the quantisation (uniform, one count wide)
    mean_err = a.mean(axis=0) - (bias + [0, 0, G])
    assert np.all(np.abs(mean_err) < 5 * math.sqrt(var / n))
    rel = a.var(axis=0, ddof=1) / var - 1
    assert np.all(np.abs(rel) < 5 * math.sqrt(2 / (n - 1)))


def test_scale_error_and_misalignment_enter_as_K():
    sensor = SensorModel.ideal("si").with_(
        scale_error=(0.01, -0.02, 0.03), misalignment_rad=(0.004, -0.006, 0.008)
    )
    K = sensor.accel_matrix()
    assert K[1, 0] == 0 and K[2, 0] == 0 and K[2, 1] == 0
    rec = simulate("six-position", duration_s=60, rate_hz=20, seed=0, sensor=sensor)
    np.testing.assert_allclose(rec.accel_mps2, rec.accel_true_mps2 @ K.T, atol=1e-12)
    np.testing.assert_allclose(K[0], [1.01, 1.01 * 0.004, 1.01 * -0.006])


def test_bias_random_walk_increments_have_the_configured_density():
    rw = 2e-3  # m/s^3/sqrt(Hz)
    rate = 100.0
    sensor = SensorModel.ideal("si").with_(bias_rw=rw)
    rec = simulate("static", duration_s=200, rate_hz=rate, seed=4, sensor=sensor)
    steps = np.diff(rec.accel_mps2, axis=0)
    n = steps.shape[0]
    var = rw**2 / rate  # per step: (σ_b √Δt)²
    rel = steps.var(axis=0) / var - 1
    assert np.all(np.abs(rel) < 5 * math.sqrt(2 / n))


def test_gyro_bias_noise_and_scale():
    sensor = SensorModel.ideal("si").with_(
        gyro_bias_radps=(0.01, -0.02, 0.03), gyro_noise_density=1e-3, gyro_scale_error=0.05
    )
    rate = 100.0
    rec = simulate("static", duration_s=100, rate_hz=rate, seed=2, sensor=sensor)
    w = rec.gyro_radps
    sigma = 1e-3 * math.sqrt(rate)
    n = len(w)
    assert np.all(np.abs(w.mean(axis=0) - [0.01, -0.02, 0.03]) < 5 * sigma / math.sqrt(n))
    assert np.all(np.abs(w.std(axis=0) / sigma - 1) < 5 / math.sqrt(2 * n))
    turns = simulate(
        "six-position",
        duration_s=30,
        rate_hz=rate,
        seed=2,
        sensor=sensor.with_(gyro_bias_radps=0.0, gyro_noise_density=0.0),
    )
    np.testing.assert_allclose(turns.gyro_radps, 1.05 * turns.gyro_true_radps, atol=1e-15)


@pytest.mark.parametrize("profile", ["minimu9v5", "minimu9v2", "minimu9v5:accel=8g,gyro=500dps"])
def test_quantisation_matches_the_profile(profile):
    prof = get_profile(profile)
    sensor = SensorModel.ideal(profile).with_(bias_mps2=(0.3, -0.1, 0.2))
    rec = simulate("six-position", duration_s=40, rate_hz=50, seed=0, sensor=sensor)
    assert rec.accel_raw.dtype.kind == "i" and rec.gyro_raw.dtype.kind == "i"
    np.testing.assert_array_equal(rec.accel_mps2, prof.accel_to_si(rec.accel_raw))
    np.testing.assert_array_equal(rec.gyro_radps, prof.gyro_to_si(rec.gyro_raw))
    if prof.accel_shift:
        assert np.all(rec.accel_raw % (1 << prof.accel_shift) == 0)  # left-aligned registers
    exact = rec.accel_true_mps2 + [0.3, -0.1, 0.2]
    err = np.abs(rec.accel_mps2 - exact)
    assert err.max() <= prof.accel_scale / 2 * (1 + 1e-9)
    assert err.max() > prof.accel_scale / 4  # it really is quantised
    assert np.abs(rec.gyro_radps - rec.gyro_true_radps).max() <= prof.gyro_scale / 2 * (1 + 1e-9)


def test_quantisation_clips_at_the_range():
    sensor = SensorModel.ideal("minimu9v5").with_(bias_mps2=(30.0, -30.0, 0.0))
    rec = simulate("static", duration_s=1, rate_hz=10, seed=0, sensor=sensor)
    prof = get_profile("minimu9v5")
    top = math.floor(prof.accel_range_mps2 / prof.accel_scale)  # the profile's full scale
    top = min(top, prof.count_max)  # ... as far as the 16-bit register holds
    assert top == 32767
    assert np.all(rec.accel_raw[:, 0] == top) and np.all(rec.accel_raw[:, 1] == -top - 1)


def test_ideal_si_sensor_reads_the_truth():
    rec = simulate("bench", duration_s=20, rate_hz=100, seed=0, sensor=SensorModel.ideal())
    np.testing.assert_array_equal(rec.accel_mps2, rec.accel_true_mps2)


def test_defaults_resemble_a_minimu9_v5():
    s = SensorModel()
    assert s.profile == "minimu9v5"
    assert math.isclose(float(s.vec("noise_density")[0]), 90e-6 * G)
    assert np.all((np.abs(s.vec("bias_mps2")) > 0.01 * G) & (np.abs(s.vec("bias_mps2")) < 0.1 * G))
    assert SensorModel(bias_mps2=0.05).vec("bias_mps2").tolist() == [0.05, 0.05, 0.05]


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: Simulator("nope"), "scenario"),
        (lambda: Simulator("bench", rate_hz=0), "rate_hz"),
        (lambda: SensorModel(noise_density=-1.0), "noise_density"),
        (lambda: SensorModel(bias_mps2=(1.0, 2.0)), "bias_mps2"),
        (lambda: SensorModel(profile="nosuch"), "nosuch"),
        (lambda: Motion(stop_s=(3.0, 2.0)), "stop_s"),
        (lambda: Motion(up="q"), "up"),
        (lambda: Simulator().next(-1), "n must"),
        (lambda: simulate("bench", duration_s=0), "duration_s"),
    ],
)
def test_bad_parameters_raise_value_error_naming_them(make, words):
    with pytest.raises(ValueError, match=words):
        make()


def test_static_up_axis_is_settable():
    rec = simulate("static", duration_s=1, rate_hz=10, motion=Motion(up="-x"))
    np.testing.assert_allclose(rec.accel_true_mps2, np.tile([-G, 0, 0], (10, 1)))
    assert rec.still.all()


def _cli(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def test_simulate_command_writes_a_recording_with_truth(tmp_path):
    out = tmp_path / "bench.csv"
    proc = _cli(
        "--simulate",
        "bench",
        "--out",
        str(out),
        "--duration",
        "20",
        "--seed",
        "3",
        "--rate",
        "50",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert str(out) in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.csv", "bench.csv.meta.json"]
    meta = json.loads((tmp_path / "bench.csv.meta.json").read_text())
    assert meta["simulated"]["scenario"] == "bench" and meta["simulated"]["seed"] == 3
    assert meta["sensor"].startswith("minimu9v5") and meta["calibration"] is None
    assert meta["samples"] == 1000
    data = open_table(out, extras=True).read_all()
    ref = simulate("bench", duration_s=20, rate_hz=50, seed=3)
    np.testing.assert_array_equal(data.accel_raw, ref.accel_raw)
    np.testing.assert_allclose(data.t_s, ref.t_s, atol=5e-7)
    np.testing.assert_allclose(data.accel_mps2, ref.accel_mps2, rtol=1e-8)
    np.testing.assert_allclose(data.vel_true_mps, ref.vel_true_mps, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(data.accel_true_mps2, ref.accel_true_mps2, rtol=1e-8, atol=1e-12)


def test_simulate_command_sensor_option_and_bad_scenario(tmp_path):
    out = tmp_path / "s.csv"
    proc = _cli(
        "--simulate",
        "static",
        "--out",
        str(out),
        "--duration",
        "2",
        "--sensor",
        "minimu9v2",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "s.csv.meta.json").read_text())["sensor"].startswith("minimu9v2")
    bad = _cli("--simulate", "nosuch", "--out", str(tmp_path / "x.csv"), cwd=tmp_path)
    assert bad.returncode == 2 and "nosuch" in bad.stderr and "Traceback" not in bad.stderr
    bad = _cli(
        "--simulate", "bench", "--out", str(tmp_path / "x.csv"), "--sensor", "zz", cwd=tmp_path
    )
    assert bad.returncode == 2 and "--sensor" in bad.stderr
    assert not (tmp_path / "x.csv").exists()


ROOT = Path(__file__).resolve().parents[1]
README_COMMANDS = re.findall(
    r"`imu-tui (--simulate [^`]+)`", (ROOT / "recordings" / "README.md").read_text()
)


def test_readme_lists_every_shipped_recording():
    shipped = sorted(p.name for p in (ROOT / "recordings").glob("*.csv"))
    named = sorted(Path(cmd.split("--out ")[1].split()[0]).name for cmd in README_COMMANDS)
    assert shipped == named and len(shipped) >= 5


@pytest.mark.parametrize("command", README_COMMANDS, ids=lambda c: c.split()[1])
def test_shipped_recordings_come_from_the_readme_commands(tmp_path, command, capsys):
    argv = shlex.split(command)
    shipped = ROOT / argv[argv.index("--out") + 1]
    argv[argv.index("--out") + 1] = str(tmp_path / shipped.name)
    assert main(argv) == 0
    assert shipped.stat().st_size < 1_100_000
    new = open_table(tmp_path / shipped.name, extras=True).read_all()
    old = open_table(shipped, extras=True).read_all()
    assert len(new) == len(old)
    assert np.abs(new.accel_raw - old.accel_raw).max() <= 1  # same numbers (1 count: libm)
    np.testing.assert_allclose(new.vel_true_mps, old.vel_true_mps, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(new.accel_true_mps2, old.accel_true_mps2, rtol=1e-9, atol=1e-12)
    meta = json.loads((tmp_path / f"{shipped.name}.meta.json").read_text())
    old_meta = json.loads(shipped.with_name(shipped.name + ".meta.json").read_text())
    assert meta["simulated"] == old_meta["simulated"]


def test_simulate_command_bad_output_and_no_samples(tmp_path):
    proc = _cli("--simulate", "bench", "--out", str(tmp_path / "no" / "x.csv"), cwd=tmp_path)
    assert proc.returncode == 1 and "no directory" in proc.stderr and "Traceback" not in proc.stderr
    proc = _cli(
        "--simulate", "bench", "--out", str(tmp_path / "x.csv"), "--duration", "0.001", cwd=tmp_path
    )
    assert proc.returncode == 2 and "no samples" in proc.stderr
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=25, deadline=None)
@given(sizes=st.lists(st.integers(0, 700), min_size=1, max_size=8), seed=st.integers(0, 2**32))
def test_any_chunking_gives_the_same_stream(sizes, seed):
    for scenario in ("bench", "white-accel"):
        sim = Simulator(scenario, rate_hz=50.0, seed=seed)
        joined = SimChunk.concat([sim.next(n) for n in sizes])
        whole = Simulator(scenario, rate_hz=50.0, seed=seed).next(sum(sizes))
        np.testing.assert_array_equal(joined.accel_raw, whole.accel_raw)
        np.testing.assert_array_equal(joined.vel_true_mps, whole.vel_true_mps)
        np.testing.assert_array_equal(joined.gyro_raw, whole.gyro_raw)


def test_pipeline_measured_velocity_of_an_ideal_sensor_is_the_truth(tmp_path):
    """The truth convention (trapezoid) is the pipeline's: with an error-free sensor
    ``--batch`` measures exactly ``vel_true_mps`` (up to the CSV's 9 digits)."""
    rec = simulate("bench", duration_s=40, rate_hz=100, seed=2, sensor=SensorModel.ideal())
    path = tmp_path / "ideal.csv"
    from imu_tui.io.recording import RecordingWriter

    with RecordingWriter(path, {"sensor": "si"}, truth=True, flush_interval_s=None) as w:
        truth = np.hstack([rec.accel_true_mps2, rec.vel_true_mps])
        w.write(
            rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps, truth
        )
    out = tmp_path / "est.csv"
    proc = _cli(
        "--batch", str(path), "--out", str(out), "--filter", "kf", "-q", "--json", cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    est = np.genfromtxt(out, delimiter=",", names=True)
    for i, axis in enumerate("xy"):
        v_meas = est[f"v_meas_{axis}_mps"]
        np.testing.assert_allclose(v_meas, rec.vel_true_mps[:, i], rtol=0, atol=1e-8)
    assert np.abs(rec.vel_true_mps[:, :2]).max() > 0.3  # there was motion to measure
