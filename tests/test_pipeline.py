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


# -- the whole pipeline (estimation core, simulator, calibration) ------------------


def make_config(argv: list[str]):
    from imu_tui.cli import build_parser
    from imu_tui.pipeline import PipelineConfig

    return PipelineConfig.from_args(build_parser().parse_args(["--batch", "x.csv", *argv]))


@dataclass
class Chunk:
    t_s: np.ndarray
    accel_mps2: np.ndarray
    vel_true_mps: np.ndarray | None = None


def run_pipeline(cfg, t, a, cuts=(), v_true=None):
    from imu_tui.pipeline import Pipeline

    pipe = Pipeline(cfg)
    outs = []
    bounds = [0, *cuts, len(t)]
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        vt = None if v_true is None else v_true[lo:hi]
        outs.append(pipe.process(Chunk(t[lo:hi], a[lo:hi], vt)))
    outs.append(pipe.flush())
    outs = [o for o in outs if len(o)]
    return pipe, outs


def stack(outs, field_name, label=None):
    if label is None:
        return np.concatenate([getattr(o, field_name) for o in outs])
    return np.concatenate([getattr(o.filters[label], field_name) for o in outs])


def bench_data(seed: int, n: int = 4000):
    rng = np.random.default_rng(seed)
    t = jittered_times(rng, n)
    a = flat(rng, n, 2, 1.0, noise=0.3)
    a[:, 0] += np.sin(t)
    return t, a


@pytest.mark.parametrize("seed", [20, 21])
def test_pipeline_chunked_equals_whole_bit_for_bit(seed):
    cfg = make_config(["--filter", "kf,ffkf,afkf1,afkf2", "--model-error", "phi=0.9,bias=0.1"])
    t, a = bench_data(seed)
    _, whole = run_pipeline(cfg, t, a)
    rng = np.random.default_rng(seed)
    cuts = [3, 50, *np.sort(rng.choice(np.arange(51, len(t)), 15, replace=False))]
    _, parts = run_pipeline(cfg, t, a, cuts=cuts)
    assert np.array_equal(stack(parts, "t_s"), t)
    assert np.array_equal(stack(parts, "v_meas"), stack(whole, "v_meas"))
    for label in cfg.labels:
        for name in ("x", "lam", "gain", "nis"):
            assert np.array_equal(stack(parts, name, label), stack(whole, name, label)), name


def test_pipeline_holds_back_the_first_second_then_releases_it():
    from imu_tui.pipeline import Pipeline

    cfg = make_config(["--filter", "kf"])
    t = np.arange(300) * 0.01
    a = np.tile([0.0, 0.0, G0], (300, 1))
    pipe = Pipeline(cfg)
    assert len(pipe.process(Chunk(t[:50], a[:50]))) == 0  # 0.49 s seen: held back
    assert len(pipe.process(Chunk(t[50:100], a[50:100]))) == 0  # 0.99 s
    assert len(pipe.process(Chunk(t[100:120], a[100:120]))) == 120  # ≥ 1 s: released
    assert len(pipe.process(Chunk(t[120:], a[120:]))) == 180
    assert len(pipe.flush()) == 0
    assert pipe.vertical_axis == "+z"


def test_short_stream_is_released_by_flush_and_one_sample_is_refused():
    from imu_tui.errors import DataError
    from imu_tui.pipeline import Pipeline

    cfg = make_config(["--filter", "kf"])
    pipe = Pipeline(cfg)
    t = np.arange(20) * 0.01
    assert len(pipe.process(Chunk(t, np.zeros((20, 3))))) == 0
    assert len(pipe.flush()) == 20
    assert pipe.vertical is None and "gravity not removed" in pipe.warnings[0]
    pipe = Pipeline(cfg)
    pipe.process(Chunk(t[:1], np.zeros((1, 3))))
    with pytest.raises(DataError, match="single sample"):
        pipe.flush()


def test_kf_in_the_pipeline_equals_filterpy_on_its_measured_velocity():
    from filterpy.kalman import KalmanFilter

    cfg = make_config(["--filter", "kf,ffkf", "--fading", "1.44", "--q", "2", "--r", "1e-3"])
    t, a = bench_data(22, n=1500)
    _, outs = run_pipeline(cfg, t, a, cuts=[700])
    v_meas, dt = stack(outs, "v_meas"), stack(outs, "dt_s")
    assert dt[0] == pytest.approx(t[1] - t[0]) and np.allclose(dt[1:], np.diff(t))
    for label, alpha in (("kf", 1.0), ("ffkf", 1.2)):
        x = stack(outs, "x", label)
        for i in range(2):
            kf = KalmanFilter(dim_x=1, dim_z=1)
            kf.x = np.zeros((1, 1))
            kf.F[:] = kf.H[:] = 1.0
            kf.R *= 1e-3
            kf.alpha = alpha
            ref = []
            for k in range(len(t)):
                kf.Q = np.array([[2.0 * dt[k] ** 2]])  # G Q Gᵀ with G = Δt
                kf.predict()
                kf.update(v_meas[k, i])
                ref.append(kf.x[0, 0])
            np.testing.assert_allclose(x[:, i], ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_gravity_comes_off_a_filtered_vertical_axis(sign):
    cfg = make_config(["--filter", "kf", "--axes", "x,z"])
    rng = np.random.default_rng(23)
    t = np.arange(500) * 0.01
    a = flat(rng, 500, 2, sign)
    pipe, outs = run_pipeline(cfg, t, a)
    assert pipe.vertical == (2, sign)
    expected = reference_integral(t, a[:, [0, 2]] - [0.0, sign * G0])
    np.testing.assert_allclose(stack(outs, "v_meas"), expected, rtol=1e-12, atol=1e-12)


def test_model_error_bias_is_added_to_the_data():
    t = np.arange(400) * 0.01
    a = np.tile([0.2, -0.1, G0], (400, 1))
    _, plain = run_pipeline(make_config(["--filter", "kf"]), t, a)
    _, biased = run_pipeline(make_config(["--filter", "kf", "--model-error", "bias=0.05"]), t, a)
    diff = stack(biased, "v_meas") - stack(plain, "v_meas")
    np.testing.assert_allclose(diff, np.outer(t, [0.05, 0.05]), rtol=1e-9, atol=1e-12)


def test_calibration_is_applied_before_integration(tmp_path):
    from imu_tui.calibration import Calibration

    bias = np.array([0.3, -0.2, 0.4])
    matrix = np.array([[1.02, 0.01, 0.0], [0.0, 0.98, -0.02], [0.0, 0.0, 1.01]])
    cal = Calibration(kind="full", bias=tuple(bias), matrix=tuple(map(tuple, matrix)))
    path = tmp_path / "cal.json"
    cal.save(path)
    rng = np.random.default_rng(24)
    t = np.arange(600) * 0.01
    a = flat(rng, 600, 2, 1.0, noise=0.5)
    cfg = make_config(["--filter", "kf", "--axes", "x,y,z", "--calibration", str(path)])
    pipe, outs = run_pipeline(cfg, t, a, cuts=[10, 333])
    corrected = (a - bias) @ matrix.T
    assert pipe.vertical == (2, 1.0)
    expected = reference_integral(t, corrected - [0.0, 0.0, G0])
    np.testing.assert_allclose(stack(outs, "v_meas"), expected, rtol=1e-10, atol=1e-10)


def test_ideal_simulated_sensor_measures_the_true_velocity():
    # the simulator's truth is the trapezoid of its piecewise-linear acceleration
    from imu_tui.simulation import SensorModel, simulate

    rec = simulate("bench", duration_s=40, rate_hz=100, seed=3, sensor=SensorModel.ideal())
    cfg = make_config(["--filter", "kf", "--axes", "x,y,z"])
    _, outs = run_pipeline(cfg, rec.t_s, rec.accel_mps2, cuts=[77, 2000], v_true=rec.vel_true_mps)
    v = stack(outs, "v_meas")
    assert np.abs(rec.vel_true_mps).max() > 0.2  # the board did move
    np.testing.assert_allclose(v, rec.vel_true_mps, atol=1e-9)
    np.testing.assert_array_equal(stack(outs, "v_true"), rec.vel_true_mps)


def test_metrics_note_the_first_time_a_filter_diverges():
    """An estimate that overflows (±inf, NaN where the measurement is finite) is noted
    with its time, once per filter; rows without a measurement are not divergence."""
    rng = np.random.default_rng(14)
    a, b = fake_chunk(rng, 50, 0.0), fake_chunk(rng, 50, 0.5)
    a.v_meas[10] = np.nan  # no measurement: no estimate expected there
    a.filters["kf"].x[10] = np.nan
    b.filters["kf"].x[20:, 1] = np.inf
    b.filters["kf"].x[30:, 0] = np.nan
    m = Metrics(("x", "y"), ("kf",))
    m.update(a)
    assert m.diverged == {}
    m.update(b)
    assert m.diverged == {"kf": pytest.approx(float(b.t_s[20]))}
