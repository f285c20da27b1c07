"""The turning scenarios (walk, carry, turntable): chunk invariance and self-consistent
nav-frame truth, checked against the strapdown step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.estimation import strapdown as sd
from imu_tui.simulation import (
    NAV_SCENARIOS,
    NAV_TRUTH_COLUMNS,
    SCENARIOS,
    NavMotion,
    SensorModel,
    SimChunk,
    Simulator,
    sidecar_meta,
    simulate,
)

G = 9.80665
WIDE = "minimu9v5:accel=4g,gyro=1000dps"  # a foot needs more than the default ±245 °/s


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) of the runs of True in mask (ends exclusive)."""
    e = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(e == 1), np.flatnonzero(e == -1)


@pytest.fixture(scope="module")
def walk100():
    return simulate("walk", duration_s=70, rate_hz=100, seed=3, sensor=SensorModel.ideal())


@pytest.mark.parametrize("scenario", NAV_SCENARIOS)
def test_listed_with_a_description(scenario):
    assert scenario in SCENARIOS and len(SCENARIOS[scenario]) > 20


@settings(max_examples=15, deadline=None)
@given(sizes=st.lists(st.integers(0, 900), min_size=1, max_size=6), seed=st.integers(0, 2**32))
def test_any_chunking_gives_the_same_stream(sizes, seed):
    for scenario in NAV_SCENARIOS:
        sim = Simulator(scenario, rate_hz=100.0, seed=seed, sensor=SensorModel(profile=WIDE))
        joined = SimChunk.concat([sim.next(n) for n in sizes])
        whole = Simulator(scenario, 100.0, seed, sensor=SensorModel(profile=WIDE)).next(sum(sizes))
        for name in whole.__dataclass_fields__:
            np.testing.assert_array_equal(
                getattr(joined, name), getattr(whole, name), err_msg=f"{scenario}: {name}"
            )


def test_other_scenarios_have_no_nav_truth():
    rec = simulate("bench", duration_s=2, rate_hz=50)
    for name in ("pos_true_m", "quat_true", "rpy_true_rad"):
        assert np.isnan(getattr(rec, name)).all()
    assert "nav_motion" not in sidecar_meta(Simulator("bench"))["simulated"]
    meta = sidecar_meta(Simulator("walk", nav_motion=NavMotion(walk_pitch_deg=30.0)))
    assert meta["simulated"]["nav_motion"]["walk_pitch_deg"] == 30.0


def test_nav_truth_columns_line_up_with_the_fields(walk100):
    cols = walk100.nav_truth()
    assert cols.shape == (len(walk100), len(NAV_TRUTH_COLUMNS))
    expect = {
        **{f"g{a}_true_radps": walk100.gyro_true_radps[:, i] for i, a in enumerate("xyz")},
        **{f"p{a}_true_m": walk100.pos_true_m[:, i] for i, a in enumerate("xyz")},
        **{
            f"{a}_true_rad": walk100.rpy_true_rad[:, i]
            for i, a in enumerate(("roll", "pitch", "yaw"))
        },
    }
    assert set(expect) == set(NAV_TRUTH_COLUMNS)
    for i, name in enumerate(NAV_TRUTH_COLUMNS):
        np.testing.assert_array_equal(cols[:, i], expect[name], err_msg=name)


def test_bad_nav_motion_is_refused():
    with pytest.raises(ValueError, match="walk_stance_s"):
        NavMotion(walk_stance_s=(0.3, 0.1))
    with pytest.raises(ValueError, match="walk_long_side"):
        NavMotion(walk_long_side=(0, 3))


def _consistency(rec: SimChunk, dt: float, gravity: float = G) -> tuple[float, float, float]:
    """Worst per-step residuals of the truth against its own definition (module doc):
    ω_k Δt = log(q_{k−1}* ⊗ q_k), v_k − v_{k−1} = a_n Δt with a_n = C_m f_k − g ẑ,
    p_k − p_{k−1} = ½ (v_{k−1} + v_k) Δt."""
    q, w, f, v, p = (
        rec.quat_true,
        rec.gyro_true_radps,
        rec.accel_true_mps2,
        rec.vel_true_mps,
        rec.pos_true_m,
    )
    e_att = e_vel = e_pos = 0.0
    h, qm, qc = np.empty(4), np.empty(4), np.empty(4)
    c = np.empty((3, 3))
    for k in range(1, len(rec)):
        rel = sd.quat_mul(sd.quat_conj(q[k - 1], qc), q[k], np.empty(4))
        e_att = max(e_att, float(np.abs(sd.quat_log(rel, np.empty(3)) - w[k] * dt).max()))
        sd.quat_exp(0.5 * w[k] * dt, h)
        sd.quat_to_dcm(sd.quat_mul(q[k - 1], h, qm), c)
        a_n = c @ f[k] - [0.0, 0.0, gravity]
        e_vel = max(e_vel, float(np.abs(v[k] - v[k - 1] - a_n * dt).max()))
        e_pos = max(e_pos, float(np.abs(p[k] - p[k - 1] - 0.5 * (v[k - 1] + v[k]) * dt).max()))
    return e_att, e_vel, e_pos


@pytest.mark.parametrize("scenario", NAV_SCENARIOS)
def test_truth_is_self_consistent(scenario):
    rate, gravity = 200.0, 9.81
    sim = Simulator(scenario, rate, seed=4, sensor=SensorModel.ideal(), gravity=gravity)
    rec = sim.next(int(40 * rate))
    e_att, e_vel, e_pos = _consistency(rec, 1 / rate, gravity)
    assert e_att < 1e-14 and e_vel < 1e-12 and e_pos < 1e-12, (e_att, e_vel, e_pos)
    # unit quaternions with w >= 0, Euler angles of the same attitude
    np.testing.assert_allclose(np.linalg.norm(rec.quat_true, axis=1), 1.0, atol=1e-15)
    assert (rec.quat_true[:, 0] >= 0).all()
    for k in range(0, len(rec), 97):
        qe = sd.euler_to_quat(*rec.rpy_true_rad[k], np.empty(4))
        assert abs(abs(qe @ rec.quat_true[k]) - 1) < 1e-14
    # at rest: v = 0, ω = 0 and the accelerometer reads Cᵀ g ẑ exactly
    still = rec.still
    assert 0.1 < still.mean() < 0.9
    assert (rec.vel_true_mps[still] == 0).all() and (rec.gyro_true_radps[still] == 0).all()
    for k in np.flatnonzero(still)[::50]:
        c = sd.quat_to_dcm(rec.quat_true[k], np.empty((3, 3)))
        np.testing.assert_allclose(rec.accel_true_mps2[k], c.T @ [0, 0, gravity], atol=1e-12)
    # initial heading is the nav x axis: yaw 0 at t = 0, and p starts at 0
    assert abs(rec.rpy_true_rad[0, 2]) < 1e-15 and (rec.pos_true_m[0] == 0).all()


def test_a_broken_truth_fails_the_consistency_check(walk100):
    """The check above can fail: a truth whose specific force is in the wrong frame
    (the nav one instead of the body one) breaks the velocity equation."""
    bad = SimChunk.concat([walk100])
    n = 1500
    for name in bad.__dataclass_fields__:
        setattr(bad, name, getattr(bad, name)[:n])
    c = np.array([sd.quat_to_dcm(q, np.empty((3, 3))) for q in bad.quat_true])
    bad.accel_true_mps2 = np.einsum("kij,kj->ki", c, bad.accel_true_mps2)
    _, e_vel, _ = _consistency(bad, 0.01)
    assert e_vel > 1e-3


@pytest.mark.parametrize("scenario", NAV_SCENARIOS)
def test_integrating_the_true_rate_gives_the_true_attitude(scenario):
    rate = 1000.0
    rec = simulate(scenario, duration_s=20, rate_hz=rate, seed=5, sensor=SensorModel.ideal())
    q = rec.quat_true[0].copy()
    zero = np.zeros(3)
    worst = 0.0
    for k in range(1, len(rec)):
        sd.attitude_step(q, rec.gyro_true_radps[k], zero, 1 / rate, q)
        if k % 100 == 0:
            rel = sd.quat_mul(q, sd.quat_conj(rec.quat_true[k], np.empty(4)), np.empty(4))
            worst = max(worst, float(np.linalg.norm(sd.quat_log(rel, np.empty(3)))))
    assert worst < 1e-10
    assert np.abs(rec.gyro_true_radps).max() > 1.0  # it did turn


def test_walk_gait_geometry(walk100):
    rec, rate = walk100, 100.0
    starts, ends = _runs(rec.still)
    dur = (ends - starts) / rate
    stance = dur < 1.0  # the rest at the start and after each loop are longer
    assert stance.sum() >= 40
    assert (dur[stance] >= 0.15 - 0.006).all() and (dur[stance] <= 0.35 + 0.006).all()
    # strides: the foot's displacement from one stance to the next
    pos = rec.pos_true_m[starts]
    step = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    step = step[step > 1e-9]  # a rest followed by a stance at the same spot
    assert (step >= 1.2 - 1e-9).all() and (step <= 1.5 + 1e-9).all()
    assert np.abs(pos[:, 2]).max() < 1e-12  # every stance on the floor
    # the swing: pitch to about ±40° (plus the board's mount tilt of −0.08 rad), foot lifted
    foot_pitch = np.degrees(rec.rpy_true_rad[:, 1] + 0.08)
    assert 39 < foot_pitch.max() < 41.5 and -41.5 < foot_pitch.min() < -39
    assert 0.1 < rec.pos_true_m[:, 2].max() < 0.13
    # turns by 90°: heading in stances takes 4 distinct values over a loop
    yaw = np.round(np.degrees(rec.rpy_true_rad[starts, 2]) / 90.0, 9)
    assert set(np.unique(yaw % 4)) == {0.0, 1.0, 2.0, 3.0}
    speed = np.linalg.norm(rec.vel_true_mps, axis=1)
    assert 2.0 < speed.max() < 6.0


def test_walk_loop_returns_to_its_start(walk100):
    rec, rate = walk100, 100.0
    starts, ends = _runs(rec.still)
    rests = starts[1:][(ends - starts)[1:] / rate > 1.0]  # the rests after each loop
    assert len(rests) >= 2
    for k in rests:
        assert np.linalg.norm(rec.pos_true_m[k] - rec.pos_true_m[0]) < 0.01
        assert np.linalg.norm(rec.pos_true_m[k]) < 1e-9  # in fact exactly, to rounding
    # and the loop is a real loop: metres away from the start in between
    assert np.linalg.norm(rec.pos_true_m[:, :2], axis=1).max() > 5.0


def test_turntable_never_moves_and_turns_about_x_y_z_first():
    rate = 100.0
    rec = simulate("turntable", duration_s=60, rate_hz=rate, seed=6, sensor=SensorModel.ideal())
    assert (rec.vel_true_mps == 0).all() and (rec.pos_true_m == 0).all()
    np.testing.assert_allclose(np.linalg.norm(rec.accel_true_mps2, axis=1), G, rtol=1e-14)
    starts, ends = _runs(~rec.still)
    assert len(starts) >= 8
    for i, (a, b) in enumerate(zip(starts[:3], ends[:3], strict=True)):
        w = rec.gyro_true_radps[a:b]
        axis = np.abs(w).sum(axis=0)
        assert axis[i] > 0 and np.delete(axis, i).max() < 1e-9 * axis[i]
    # later rotations are about other axes as well
    w = rec.gyro_true_radps[starts[4] : ends[4]]
    assert np.count_nonzero(np.abs(w).sum(axis=0) > 1e-6) >= 2


def test_carry_stops_every_few_seconds_and_turns_while_moving():
    rate = 100.0
    rec = simulate("carry", duration_s=120, rate_hz=rate, seed=7, sensor=SensorModel.ideal())
    starts, ends = _runs(rec.still)
    dur = (ends - starts)[1:-1] / rate  # not the first rest nor a stop cut by the end
    assert len(dur) >= 20 and (dur >= 1.0 - 0.01).all() and (dur <= 3.0 + 0.01).all()
    ms, me = _runs(~rec.still)
    assert ((me - ms) / rate <= 2.5 + 0.01).all()
    yaw_change = [
        abs(math.remainder(rec.rpy_true_rad[e - 1, 2] - rec.rpy_true_rad[s - 1, 2], 2 * math.pi))
        for s, e in zip(ms, me, strict=True)
    ]
    assert max(yaw_change) > math.radians(45)
    assert np.abs(np.degrees(rec.rpy_true_rad[:, :2])).max() < 25.0 + 1e-9
    assert np.linalg.norm(rec.pos_true_m[:, :2], axis=1).max() < 5.0  # stays near the start
    moved = np.linalg.norm(np.diff(rec.pos_true_m[starts], axis=0), axis=1)
    assert np.median(moved) > 0.3


def _reference_strapdown(rec: SimChunk, rate: float, q0: np.ndarray, b_g: np.ndarray):
    """Plain strapdown (no filter) of the accelerometer and gyro samples from p = v = 0."""
    p, v, q = np.zeros(3), np.zeros(3), q0.copy()
    c = np.empty((3, 3))
    zero = np.zeros(3)
    out = np.empty((len(rec), 3))
    out[0] = p
    for k in range(1, len(rec)):
        sd.nominal_step(
            p, v, q, rec.accel_mps2[k], rec.gyro_radps[k], zero, b_g, 1 / rate, G, p, v, q, c
        )
        out[k] = p
    return out


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_reference_strapdown_of_the_walk_reproduces_the_loop(rate):
    """End to end: align on the first rest (roll and pitch from the mean specific force,
    yaw 0, gyro bias from the mean rate), then integrate the error-free samples through
    ``strapdown.nominal_step`` with no filter at all: the position follows p_true to
    well under a millimetre over the whole loop (drift from rounding only)."""
    rec = simulate("walk", duration_s=40, rate_hz=rate, seed=8, sensor=SensorModel.ideal())
    n_rest = int(NavMotion().rest_s * rate)
    q0, b_g = sd.alignment(rec.accel_mps2[:n_rest].mean(axis=0), rec.gyro_radps[:n_rest].mean(0))
    mount = NavMotion().walk_mount_rad
    np.testing.assert_allclose(sd.quat_to_euler(q0, np.empty(3)), [*mount, 0.0], atol=1e-12)
    p = _reference_strapdown(rec, rate, q0, b_g)
    err = np.linalg.norm(p - rec.pos_true_m, axis=1)
    assert err.max() < 1e-3, err.max()
    assert np.linalg.norm(rec.pos_true_m, axis=1).max() > 5.0
    starts, ends = _runs(rec.still)
    loop_end = starts[1:][(ends - starts)[1:] / rate > 1.0][0]
    assert np.linalg.norm(p[loop_end]) < 1e-3  # the loop closes in the integration too


def test_the_reference_integration_would_see_a_frame_error():
    """The end-to-end check can fail: a 0.1° error in the initial roll (gravity leaks
    into the horizontal) puts the integrated loop metres off over 30 s."""
    rate = 100.0
    rec = simulate("walk", duration_s=30, rate_hz=rate, seed=8, sensor=SensorModel.ideal())
    roll, pitch = NavMotion().walk_mount_rad
    q0 = sd.euler_to_quat(roll + math.radians(0.1), pitch, 0.0, np.empty(4))
    p = _reference_strapdown(rec, rate, q0, np.zeros(3))
    assert np.linalg.norm(p[-1] - rec.pos_true_m[-1]) > 0.5


def test_walk_rates_and_forces_are_those_of_a_foot():
    """Beyond a ±245 °/s gyro (the docstring's advice to use a wide profile), within ±2 g."""
    rec = simulate("walk", duration_s=30, rate_hz=100, seed=1, sensor=SensorModel(profile=WIDE))
    assert math.radians(300) < np.abs(rec.gyro_true_radps).max() < math.radians(1000)
    assert np.abs(rec.accel_true_mps2).max() < 1.8 * G
    assert np.abs(rec.gyro_radps - rec.gyro_true_radps).max() < 0.1  # not clipped
