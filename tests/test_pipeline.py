"""The pipeline's own steps: measured velocity, the vertical axis, metrics, decimation;
and the whole pipeline against FilterPy and against itself chunked."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from imu_tui.io.profiles import STANDARD_GRAVITY as G0
from imu_tui.pipeline import EstimateChunk, VelocityIntegrator, find_vertical_axis, parse_axes
from imu_tui.report import Decimator, Metrics

# -- measured velocity ---------------------------------------------------------


def reference_integral(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Obvious per-sample trapezoid loop, v[0] = 0."""
    v = np.zeros_like(a)
    for k in range(1, len(t)):
        v[k] = v[k - 1] + 0.5 * (a[k - 1] + a[k]) * (t[k] - t[k - 1])
    return v


def jittered_times(rng: np.random.Generator, n: int, rate: float = 100.0) -> np.ndarray:
    dt = (1.0 / rate) * (1.0 + 0.3 * rng.uniform(-1, 1, n))
    return 5.0 + np.cumsum(dt)


def test_constant_acceleration_gives_a_straight_line():
    rng = np.random.default_rng(1)
    t = jittered_times(rng, 500)
    a = np.tile([0.5, -1.25], (500, 1))
    dt, v = VelocityIntegrator(2).step(t, a)
    assert dt[0] == 0.0 and np.all(v[0] == 0.0)
    np.testing.assert_allclose(dt[1:], np.diff(t), rtol=0, atol=0)
    np.testing.assert_allclose(v, np.outer(t - t[0], [0.5, -1.25]), rtol=1e-12, atol=1e-12)


def test_linear_acceleration_gives_the_parabola_exactly():
    # the trapezoid rule is exact for piecewise-linear acceleration: a = j t -> v = j t²/2
    rng = np.random.default_rng(2)
    t = np.concatenate([[0.0], jittered_times(rng, 999) - 5.0])
    j = np.array([0.3, 0.7, -0.2])
    a = np.outer(t, j)
    _, v = VelocityIntegrator(3).step(t, a)
    np.testing.assert_allclose(v, np.outer(t**2 / 2, j), rtol=1e-10, atol=1e-12)


def test_integrator_matches_the_obvious_loop_on_noise():
    rng = np.random.default_rng(3)
    t = jittered_times(rng, 2000)
    a = rng.normal(0, 1, (2000, 2))
    _, v = VelocityIntegrator(2).step(t, a)
    np.testing.assert_allclose(v, reference_integral(t, a), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_integrator_chunked_equals_whole_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    n = 3000
    t = jittered_times(rng, n)
    a = rng.normal(0, 2, (n, 2))
    dt_whole, v_whole = VelocityIntegrator(2).step(t, a)
    cuts = np.sort(rng.choice(np.arange(1, n), size=20, replace=False))
    integ = VelocityIntegrator(2)
    parts = [
        integ.step(tc, ac) for tc, ac in zip(np.split(t, cuts), np.split(a, cuts), strict=True)
    ]
    assert np.array_equal(np.concatenate([p[0] for p in parts]), dt_whole)
    assert np.array_equal(np.concatenate([p[1] for p in parts]), v_whole)


def test_integrator_reset_starts_again_at_zero():
    integ = VelocityIntegrator(1)
    t = np.arange(10) * 0.01
    a = np.ones((10, 1))
    integ.step(t, a)
    integ.reset()
    dt, v = integ.step(t + 100.0, a)
    assert dt[0] == 0.0 and v[0, 0] == 0.0
    np.testing.assert_allclose(v[-1, 0], 0.09)


# -- vertical axis -------------------------------------------------------------


def flat(rng: np.random.Generator, n: int, up: int, sign: float, noise: float = 0.05):
    a = rng.normal(0, noise, (n, 3))
    a[:, up] += sign * G0
    return a


@pytest.mark.parametrize("up,sign", [(2, 1.0), (2, -1.0), (0, 1.0), (1, -1.0)])
def test_vertical_axis_is_the_one_reading_g(up, sign):
    rng = np.random.default_rng(7)
    assert find_vertical_axis(flat(rng, 100, up, sign), G0) == (up, sign)


def test_vertical_axis_survives_a_tilt_and_a_bias():
    rng = np.random.default_rng(8)
    a = flat(rng, 100, 2, 1.0)
    tilt = np.radians(25)
    a[:, 0] += G0 * np.sin(tilt) + 0.3
    a[:, 2] -= G0 * (1 - np.cos(tilt))
    assert find_vertical_axis(a, G0) == (2, 1.0)


def test_no_axis_near_g_means_no_gravity():
    rng = np.random.default_rng(9)
    assert find_vertical_axis(rng.normal(0, 1, (100, 3)), G0) is None
    assert find_vertical_axis(flat(rng, 100, 2, 1.0) * 1.5, G0) is None  # 1.5 g: not at rest


def test_vertical_axis_ignores_a_missing_axis():
    rng = np.random.default_rng(10)
    a = flat(rng, 100, 1, 1.0)
    a[:, 2] = np.nan
    assert find_vertical_axis(a, G0) == (1, 1.0)
    assert find_vertical_axis(np.full((5, 3), np.nan), G0) is None


def test_local_gravity_is_used():
    rng = np.random.default_rng(11)
    a = flat(rng, 100, 2, 1.0) * (9.5 / G0)
    assert find_vertical_axis(a, 9.5, tolerance=0.01) == (2, 1.0)
    assert find_vertical_axis(a, G0, tolerance=0.01) is None


def test_parse_axes():
    assert parse_axes("x,y") == ("x", "y")
    assert parse_axes(" Z , x") == ("z", "x")
    from imu_tui.errors import UsageError

    for bad in ("", "x,w", "x,x"):
        with pytest.raises(UsageError, match="--axes"):
            parse_axes(bad)


# -- metrics -------------------------------------------------------------------


@dataclass
class Out:
    x: np.ndarray
    lam: np.ndarray
    gain: np.ndarray
    nis: np.ndarray
    bias: np.ndarray | None = None


def fake_chunk(rng, n, t0, truth=True):
    t = t0 + np.arange(n) * 0.01
    v_meas = rng.normal(0, 1, (n, 2))
    v_true = rng.normal(0, 1, (n, 2)) if truth else None
    out = Out(
        x=rng.normal(0, 1, (n, 2)),
        lam=1 + rng.exponential(1, (n, 2)),
        gain=rng.uniform(0, 1, (n, 2)),
        nis=rng.chisquare(1, (n, 2)),
    )
    est = EstimateChunk(
        t_s=t, dt_s=np.full(n, 0.01), a_mps2=v_meas, v_meas=v_meas, filters={"kf": out}
    )
    est.v_true = v_true
    return est


def test_metrics_running_sums_equal_the_whole_file_formulas():
    rng = np.random.default_rng(12)
    chunks = [fake_chunk(rng, n, 0.01 * s) for n, s in ((100, 0), (1, 100), (250, 101))]
    m = Metrics(("x", "y"), ("kf",))
    for c in chunks:
        m.update(c)
    x = np.concatenate([c.filters["kf"].x for c in chunks])
    vm = np.concatenate([c.v_meas for c in chunks])
    vt = np.concatenate([c.v_true for c in chunks])
    lam = np.concatenate([c.filters["kf"].lam for c in chunks])
    nis = np.concatenate([c.filters["kf"].nis for c in chunks])
    res = m.results()
    for i, axis in enumerate(("x", "y")):
        r = res[axis]["kf"]
        assert r["mse_meas"] == pytest.approx(np.mean((x[:, i] - vm[:, i]) ** 2), rel=1e-12)
        assert r["rmse_true"] == pytest.approx(np.sqrt(np.mean((x[:, i] - vt[:, i]) ** 2)))
        assert r["nis_mean"] == pytest.approx(np.mean(nis[:, i]), rel=1e-12)
        assert r["lambda_mean"] == pytest.approx(np.mean(lam[:, i]), rel=1e-12)
        assert r["lambda_max"] == np.max(lam[:, i])
    assert m.samples == 351
    assert m.rate_hz == pytest.approx(100.0)
    assert m.duration_s == pytest.approx(3.51)


def test_metrics_without_truth_give_none():
    rng = np.random.default_rng(13)
    m = Metrics(("x", "y"), ("kf",))
    m.update(fake_chunk(rng, 50, 0.0, truth=False))
    assert m.results()["y"]["kf"]["rmse_true"] is None
    assert m.results()["y"]["kf"]["mse_meas"] > 0


# -- decimation for plots -------------------------------------------------------


@pytest.mark.parametrize("sizes", [[10] * 100, [1] * 700, [5000], [3, 997, 2000, 1]])
def test_decimator_keeps_an_even_grid_within_bounds(sizes):
    d = Decimator(points=100)
    start = 0
    for n in sizes:
        d.add(np.arange(start, start + n, dtype=float)[:, None])
        start += n
    kept = d.array()[:, 0]
    assert len(kept) <= 200
    assert len(kept) > 100 or start <= 200
    assert kept[0] == 0
    np.testing.assert_array_equal(kept, np.arange(0, start, d.stride, dtype=float))
