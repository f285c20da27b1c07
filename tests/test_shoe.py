"""SHOE stance detector: the statistic, streaming, simulated gait and real foot data."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.estimation.shoe import (
    ShoeConfig,
    ShoeDetector,
    first_rest,
    shoe,
    still_periods,
    still_summary,
    still_warnings,
)
from imu_tui.simulation import SensorModel, simulate

G = 9.80665
WIDE = "minimu9v5:accel=4g,gyro=1000dps"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "gaitmap-foot-imu-mocap"


def _runs(mask):
    e = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    return np.flatnonzero(e == 1), np.flatnonzero(e == -1)


def _brute_force(f, w, W, cfg):
    """T_k straight from the formula, window by window."""
    T = np.full(len(f), np.nan)
    for k in range(W - 1, len(f)):
        fw, ww = f[k - W + 1 : k + 1], w[k - W + 1 : k + 1]
        mean = fw.mean(axis=0)
        u = cfg.gravity_mps2 * mean / np.linalg.norm(mean)
        T[k] = (
            np.sum((fw - u) ** 2) / cfg.sigma_a_mps2**2 + np.sum(ww**2) / cfg.sigma_w_radps**2
        ) / W
    return T


@pytest.fixture(scope="module")
def walk_noisy():
    return {
        rate: simulate(
            "walk", duration_s=40, rate_hz=rate, seed=2, sensor=SensorModel(profile=WIDE)
        )
        for rate in (100.0, 200.0, 1000.0)
    }


def test_statistic_is_the_formula():
    rng = np.random.default_rng(1)
    cfg = ShoeConfig()
    f = rng.normal(0, 0.05, (300, 3)) + [0.5, -1.0, 9.7]
    w = rng.normal(0, 0.01, (300, 3))
    f[100:150] += rng.normal(0, 3, (50, 3))  # some motion
    still, T = shoe(f, w, 100.0, cfg)
    expect = _brute_force(f, w, 5, cfg)
    assert np.isnan(T[:4]).all() and not still[:4].any()
    np.testing.assert_allclose(T[4:], expect[4:], rtol=1e-12)
    np.testing.assert_array_equal(still[4:], expect[4:] < cfg.gamma)
    assert still.any() and not still.all()


def test_window_in_seconds_with_a_floor():
    cfg = ShoeConfig()
    assert [cfg.window(r) for r in (100.0, 200.0, 204.8, 1000.0, 20.0)] == [5, 10, 10, 50, 3]
    assert ShoeDetector(1000.0).window == 50


def test_any_orientation_at_rest_is_still_and_a_slow_turn_is_not():
    rng = np.random.default_rng(2)
    for _ in range(20):
        u = rng.standard_normal(3)
        f = np.tile(G * u / np.linalg.norm(u), (100, 1)) + rng.normal(0, 0.01, (100, 3))
        w = rng.normal(0, 0.002, (100, 3))
        still, _ = shoe(f, w, 100.0)
        assert still[4:].all()
        w_turn = w + [0.0, 0.0, 0.5]  # 0.5 rad/s: T ≈ 0.25 / 3e-6 ≫ γ
        assert not shoe(f, w_turn, 100.0)[0].any()
        # the accelerometer-only test ignores the rate
        assert shoe(f, None, 100.0)[0][4:].all()


@settings(max_examples=30, deadline=None)
@given(sizes=st.lists(st.integers(0, 400), min_size=1, max_size=8), seed=st.integers(0, 1000))
def test_any_chunking_gives_the_same_output(sizes, seed):
    rng = np.random.default_rng(seed)
    n = sum(sizes)
    f = rng.normal(0, 2, (n, 3)) + [0, 0, G]
    f[rng.random(n) < 0.5] = [0.1, 0.2, G]
    w = rng.normal(0, 0.5, (n, 3)) * (rng.random((n, 1)) < 0.5)
    det = ShoeDetector(200.0)
    parts, k = [], 0
    for m in sizes:
        parts.append(det.process(f[k : k + m], w[k : k + m]))
        k += m
    whole = ShoeDetector(200.0).process(f, w)
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), whole[0])
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), whole[1])


@pytest.mark.parametrize("rate", [100.0, 200.0, 1000.0])
def test_simulated_stances_are_caught_with_the_defaults(walk_noisy, rate):
    """The default sensor model's noise and uncalibrated biases (~0.4 m/s² off g, ~1 °/s):
    every stance (0.15–0.35 s) is found over most of its length (measured ≥ 74 %), and the
    few samples marked still outside a stance are at the very ends of a swing, where the
    foot barely moves (measured |v| ≤ 3.7 cm/s)."""
    rec = walk_noisy[rate]
    still, T = shoe(rec.accel_mps2, rec.gyro_radps, rate)
    starts, ends = _runs(rec.still)
    short = (ends - starts) / rate < 1.0
    assert short.sum() >= 25
    frac = np.array([still[a:b].mean() for a, b in zip(starts, ends, strict=True)])
    assert frac.min() > 0.6, frac.min()
    false = still & ~rec.still
    speed = np.linalg.norm(rec.vel_true_mps, axis=1)
    assert false.mean() < 0.02
    assert speed[false].max(initial=0.0) < 0.05
    # mid-swing is never still
    assert not still[speed > 0.5].any()


def test_summary_and_warnings():
    rate = 100.0
    mask = np.zeros(1000, dtype=bool)
    mask[100:130] = True  # 0.3 s
    mask[200:205] = True  # 0.05 s
    mask[900:960] = True  # 0.6 s
    s = still_summary(mask, rate)
    assert s.periods == 3
    assert s.shortest_still_s == pytest.approx(0.05) and s.longest_still_s == pytest.approx(0.6)
    assert s.longest_moving_s == pytest.approx(6.95)  # samples 205..899
    assert s.still_fraction == pytest.approx(0.095) and s.duration_s == pytest.approx(10.0)
    msgs = still_warnings(s)
    assert len(msgs) == 1 and "6.95 s without a still period" in msgs[0]
    assert still_warnings(s, max_moving_s=10.0) == []
    none = still_summary(np.zeros(50, dtype=bool), rate)
    assert none.periods == 0 and math.isnan(none.shortest_still_s) and none.longest_moving_s == 0.5
    assert "no still period" in still_warnings(none)[0]
    assert "too loose" in still_warnings(still_summary(np.ones(100, dtype=bool), rate))[0]


def test_still_periods_and_the_first_rest():
    mask = np.zeros(200, dtype=bool)
    mask[0:10] = mask[50:60] = mask[100:180] = True
    starts, ends = still_periods(mask)
    np.testing.assert_array_equal(starts, [0, 50, 100])
    np.testing.assert_array_equal(ends, [10, 60, 180])
    assert first_rest(mask, 100.0, min_s=0.1) == (0, 10)
    assert first_rest(mask, 100.0, min_s=0.5) == (100, 180)
    assert first_rest(mask, 100.0, min_s=1.0) is None


def test_bad_arguments():
    with pytest.raises(ValueError, match="gamma"):
        ShoeConfig(gamma=0.0)
    with pytest.raises(ValueError, match="min_window"):
        ShoeConfig(min_window=0)
    with pytest.raises(ValueError, match="rate_hz"):
        ShoeDetector(0.0)
    with pytest.raises(ValueError, match="samples"):
        shoe(np.zeros((5, 3)), np.zeros((4, 3)), 100.0)


def _gaitmap():
    if not DATA.is_dir():
        pytest.skip(f"{DATA} not present (third-party data lives outside the project)")
    imu = np.loadtxt(DATA / "imu_sample.csv", delimiter=",", skiprows=2)
    events = np.genfromtxt(
        DATA / "stride_events_sample.csv",
        delimiter=",",
        skip_header=1,
        dtype=None,
        encoding=None,
    )
    return imu, events


@pytest.mark.parametrize("side, col", [("left", 1), ("right", 2)])
def test_real_foot_stances_are_caught(side, col):
    """gaitmap's example walk (both feet, 204.8 Hz, stride events from mocap; see its
    SOURCE.md). With the defaults: every labelled stance (pre_ic … tc) holds still
    samples, nearly every mid-stance (min_vel) instant has one within ±50 ms (measured
    25/28 left, 26/29 right) and about a quarter of the recording is still (measured
    0.283 left, 0.297 right, including the standing at both ends)."""
    imu, events = _gaitmap()
    rate = 204.8
    f = imu[:, [col, col + 2, col + 4]]  # acc_x, acc_y, acc_z (m/s²)
    w = np.radians(imu[:, [col + 6, col + 8, col + 10]])  # gyr (°/s)
    still, _ = shoe(f, w, rate)
    rows = [e for e in events if e[1] == side]
    assert len(rows) >= 25
    caught = sum(bool(still[int(e[7]) : int(e[5]) + 1].any()) for e in rows)
    near = sum(bool(still[max(0, int(e[6]) - 10) : int(e[6]) + 11].any()) for e in rows)
    assert caught == len(rows)
    assert near >= 0.85 * len(rows)
    s = still_summary(still, rate)
    assert 0.2 < s.still_fraction < 0.4
    assert s.longest_moving_s < 2.0 and still_warnings(s) == []
    # the walker stands for only ~0.85 s at the start: the first rest found is that, and
    # its mean rate is small (measured ≤ 1.2 °/s per axis), while a blind average of the
    # first second takes in the first step (measured up to 6.2 °/s)
    start, end = first_rest(still, rate, min_s=0.5)
    assert start == 9 and 0.8 < (end - start) / rate < 0.9  # from sample W − 1 = 9
    gyro_dps = imu[:, [col + 6, col + 8, col + 10]]
    assert np.abs(gyro_dps[start:end].mean(axis=0)).max() < 1.5
    assert np.abs(gyro_dps[: int(rate)].mean(axis=0)).max() > 2.5
