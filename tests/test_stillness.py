"""Stillness detector: truth on the bench simulation, the vector test, streaming, warnings."""

import numpy as np
import pytest

from imu_tui.estimation.stillness import StillnessConfig, StillnessDetector
from imu_tui.simulation import SensorModel, simulate

G = 9.80665


NOHOLD = StillnessConfig(hold_s=0.0)


def rest(n: int, rate: float = 100.0, seed: int = 0, noise: float = 0.01):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    a = np.array([0.05, -0.03, G]) + rng.normal(scale=noise, size=(n, 3))
    return t, a


def test_bench_simulation_still_mask_matches_the_truth():
    sensor = SensorModel(bias_mps2=(0.05, 0.05, 0.0), misalignment_rad=0.0)
    rec = simulate("bench", duration_s=60, rate_hz=100, seed=3, sensor=sensor)
    det = StillnessDetector()
    still = det.process(rec.t_s, rec.accel_mps2, rec.gyro_radps)
    false_still = still & ~rec.still
    # wrongly marked still only at the very start of a stroke (true speed < 5 cm/s)
    assert np.abs(rec.vel_true_mps[false_still]).max(initial=0.0) < 0.05
    assert false_still.mean() < 0.03
    # most of the true rest is found (minus window + hold after each stop begins)
    assert still[rec.still].mean() > 0.65
    assert det.periods >= 8 and det.warnings() == []


def test_a_steady_sideways_push_is_not_still_though_the_magnitude_barely_changes():
    t, a = rest(700)
    a[300:460, 0] += 0.5  # 1.6 s of a push: |a| changes by 0.013 m/s^2 only
    still = StillnessDetector(NOHOLD).process(t, a)
    assert still[100:300].all()
    # the push (after its first sample: a 0.5 step in 1 of 25 samples is a std of 0.098),
    # and the windows that overlap it
    assert not still[301 : 460 + 23].any()
    assert still[460 + 23 :].all()
    # held for longer than rearm_s (1.5 s after a whole window), a new pose is accepted
    t2, a2 = rest(1000)
    a2[300:, 0] += 0.5
    still2 = StillnessDetector(NOHOLD).process(t2, a2)
    assert not still2[301:470].any() and still2[500:].all()


def test_motion_variance_and_gyro_rate_break_stillness():
    t, a = rest(600)
    a[200:300, 1] += 0.3 * np.sin(np.arange(100) / 3.0)
    gyro = np.zeros((600, 3))
    gyro[400:450, 2] = 0.5  # turning at 0.5 rad/s
    still = StillnessDetector(NOHOLD).process(t, a, gyro)
    assert not still[210:300].any() and not still[400:450].any()
    assert still[150:200].all() and still[560:].all()
    # NaN gyro (a board without one) is ignored
    still_nan = StillnessDetector(NOHOLD).process(t, a, np.full((600, 3), np.nan))
    assert still_nan[400:450].all()


def test_magnitude_far_from_g_is_not_still():
    t, a = rest(300)
    a[:, 2] = 8.0  # a quiet board that does not read 1 g: not at rest (or wrong --gravity)
    det = StillnessDetector()
    assert not det.process(t, a).any()
    assert "no still period" in det.warnings()[0]


@pytest.mark.parametrize("cuts", [[1], [7, 8, 200], list(range(1, 600, 37))])
def test_chunked_stream_gives_the_same_mask(cuts):
    t, a = rest(600, seed=5)
    a[250:350, 0] += np.linspace(0, 1, 100)
    whole = StillnessDetector().process(t, a)
    det = StillnessDetector()
    parts = [det.process(t[s], a[s]) for s in np.split(np.arange(600), cuts)]
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_no_still_sample_before_a_whole_window_and_irregular_time():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.005, 0.015, 400))
    _, a = rest(400)
    still = StillnessDetector(StillnessConfig(window_s=0.5, hold_s=0.0)).process(t, a)
    assert not still[t - t[0] < 0.5 - 1e-9].any()
    assert still[t - t[0] >= 0.5].all()


def test_warnings_short_stops_and_everything_still():
    t, a = rest(2000)
    rng = np.random.default_rng(2)
    # moving all the time except stops of 0.1 s, shorter than the 0.25 s window
    moving = (np.arange(2000) % 40) >= 10
    a[moving, 0] += rng.normal(scale=0.5, size=moving.sum())
    det = StillnessDetector(NOHOLD)
    assert not det.process(t, a).any()
    assert "shorter than the 0.25 s window" in det.warnings()[0]
    det = StillnessDetector(StillnessConfig(accel_std_mps2=10.0, accel_tol_mps2=10.0, hold_s=0))
    t, a = rest(2000)
    det.process(t, a)
    assert det.fraction > 0.98 and "too loose" in det.warnings()[0]
    det = StillnessDetector()
    det.process(t, np.column_stack([a[:, :2], np.full(2000, np.nan)]))
    assert "x, y and z" in det.warnings()[0]


@pytest.mark.parametrize("key", ["window_s", "accel_std_mps2", "gyro_radps", "rearm_s"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "x"])
def test_config_refuses_bad_thresholds(key, value):
    with pytest.raises(ValueError, match=key):
        StillnessConfig(**{key: value})


def test_compiled_and_plain_anchor_loops_agree():
    from imu_tui.estimation.stillness import _anchor_fn, anchor_loop

    rng = np.random.default_rng(4)
    n = 3000
    t = np.cumsum(rng.uniform(0.005, 0.015, n))
    base = (np.arange(n) // 97) % 3 != 0
    mean = np.repeat(rng.normal(scale=0.2, size=(n // 50 + 1, 3)), 50, axis=0)[:n]
    outs = []
    for fn in (anchor_loop, _anchor_fn()):
        st = np.array([0.0] * 7 + [np.nan, np.nan, 0.0, np.nan])
        out = np.zeros(n, dtype=bool)
        fn(t, base, mean, 0.1**2, 0.5, 0.2, t[0] + 0.3, st, out)
        outs.append((out, st))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
    assert 0 < outs[0][0].sum() < base.sum()  # some runs are refused, some accepted


def test_hold_delays_stillness_and_rejects_a_slow_crossing():
    t, a = rest(1200)
    # a slow stroke: acceleration passes through its rest value with a gentle slope
    k = np.arange(1200)
    stroke = (k >= 400) & (k < 1000)
    a[stroke, 0] += 1.0 * np.sin(2 * np.pi * (k[stroke] - 400) / 600.0)
    v = np.cumsum(np.where(stroke, a[:, 0] - 0.05, 0.0)) * 0.01
    loose = StillnessConfig(accel_std_mps2=0.2)  # the crossing's window std is below this
    held = StillnessDetector(loose).process(t, a)
    unheld = StillnessDetector(StillnessConfig(accel_std_mps2=0.2, hold_s=0.0)).process(t, a)
    crossing = (k > 650) & (k < 750)  # around the mid-stroke zero of the acceleration
    assert unheld[crossing].any() and np.abs(v[crossing]).min() > 0.5  # fooled, at speed
    # (the first 0.3 s still read about rest: a slow start is seen late, at < 3 cm/s)
    assert not held[(k >= 430) & (k < 1000)].any() and np.abs(v[held]).max() < 0.03
    # rest from the start is found after one window (no hold: quiet since the start)
    assert not held[:24].any() and held[25:400].all()
    # after the stroke: not before a window has passed, and found again
    after = np.flatnonzero(held & (k >= 1000))
    assert 1000 + 25 <= after[0] < 1100 and held[1100:].all()
