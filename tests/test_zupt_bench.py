"""Issue 7 acceptance on the bench simulation: zupt bounds the drift a bias causes."""

import numpy as np
import pytest

from imu_tui.cli import build_parser
from imu_tui.estimation.smoother import SmoothedRun
from imu_tui.pipeline import Pipeline, PipelineConfig
from imu_tui.simulation import SensorModel, Simulator

BIAS = 0.05  # m/s^2 on x and y
DURATION_S = 60.0


def config(*argv: str) -> PipelineConfig:
    return PipelineConfig.from_args(build_parser().parse_args(["--batch", "x.csv", *argv]))


def run(cfg: PipelineConfig, chunks, smooth: bool = False):
    pipe = Pipeline(cfg, record=smooth)
    ests = [pipe.process(c) for c in chunks] + [pipe.flush()]
    if smooth:
        sm = SmoothedRun(cfg.model, cfg.labels)
        for e in ests:
            sm.add(e)
        ests = list(sm.release())
    ests = [e for e in ests if len(e)]
    v_true = np.vstack([e.v_true for e in ests])
    out = {}
    for f in cfg.labels:
        x = np.vstack([e.filters[f].x for e in ests])
        bias = None
        if ests[0].filters[f].bias is not None:
            bias = np.vstack([e.filters[f].bias for e in ests])
        out[f] = (float(np.sqrt(np.mean((x - v_true) ** 2))), bias)
    still = None if ests[0].still is None else np.concatenate([e.still for e in ests])
    return out, still, pipe


@pytest.fixture(scope="module")
def bench():
    sensor = SensorModel(bias_mps2=(BIAS, BIAS, 0.0), misalignment_rad=0.0)
    sim = Simulator("bench", rate_hz=100.0, seed=11, sensor=sensor)
    chunks = [sim.next(1000) for _ in range(int(DURATION_S * 100) // 1000)]
    acc = np.vstack([c.accel_mps2 - c.accel_true_mps2 for c in chunks])
    rest = np.concatenate([c.still for c in chunks])
    true_bias = acc[rest][:, :2].mean(axis=0)  # what the sensor really adds at rest
    return chunks, true_bias


@pytest.fixture(scope="module")
def results(bench):
    chunks, _ = bench
    velocity, _, _ = run(config("--filter", "kf,afkf1"), chunks)
    zcfg = config("--model", "zupt", "--filter", "kf,afkf1")
    zupt, still, pipe = run(zcfg, chunks)
    smooth, _, _ = run(zcfg, chunks, smooth=True)
    return velocity, zupt, smooth, still, pipe


def test_zupt_rmse_is_at_least_ten_times_lower_than_kf_and_afkf(results):
    velocity, zupt, _, _, _ = results
    rmse_zupt = zupt["kf"][0]
    print(
        f"\nrmse_true m/s: velocity kf {velocity['kf'][0]:.4f}, afkf1 {velocity['afkf1'][0]:.4f}; "
        f"zupt kf {rmse_zupt:.5f}, afkf1 {zupt['afkf1'][0]:.5f}"
    )
    assert velocity["kf"][0] >= 10 * rmse_zupt
    assert velocity["afkf1"][0] >= 10 * rmse_zupt
    assert velocity["afkf1"][0] >= 10 * zupt["afkf1"][0]  # the adaptive zupt too


def test_bias_estimate_within_ten_percent(bench, results):
    _, true_bias = bench
    _, zupt, _, still, _ = results
    bias = zupt["kf"][1]
    last_still = np.flatnonzero(still)[-1]
    estimate = bias[last_still]
    print(f"\nbias: true {true_bias}, zupt kf {estimate}")
    np.testing.assert_allclose(estimate, true_bias, rtol=0.10)
    assert abs(true_bias - BIAS).max() < 0.005  # the override took effect


def test_smoothing_lowers_the_error_further(results):
    _, zupt, smooth, _, _ = results
    print(f"\nrmse_true m/s: zupt kf {zupt['kf'][0]:.5f}, smoothed {smooth['kf'][0]:.5f}")
    assert smooth["kf"][0] < zupt["kf"][0]
    assert smooth["afkf1"][0] < zupt["afkf1"][0]


def test_stillness_used_and_no_warnings(results):
    *_, still, pipe = results
    assert 0.3 < still.mean() < 0.7
    assert pipe.warnings == []
