"""A sample missing an axis (a gyro-only line, a cut Serial Plotter line) is one
predict-only step for every filter: the integrator holds, nothing after it is poisoned."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from imu_tui.cli import build_parser
from imu_tui.io.table import open_table
from imu_tui.pipeline import Pipeline, PipelineConfig

ROOT = Path(__file__).resolve().parents[1]


def config(*argv: str) -> PipelineConfig:
    return PipelineConfig.from_args(build_parser().parse_args(["--batch", "x.csv", *argv]))


@pytest.fixture(scope="module")
def bench():
    return open_table(str(ROOT / "recordings" / "bench.csv")).read_all()


def run(cfg, t, a, g, chunk=700):
    pipe = Pipeline(cfg)
    ests = []
    for s in range(0, len(t), chunk):
        c = SimpleNamespace(t_s=t[s : s + chunk], accel_mps2=a[s : s + chunk],
                            gyro_radps=g[s : s + chunk])  # fmt: skip
        ests.append(pipe.process(c))
    ests.append(pipe.flush())
    ests = [e for e in ests if len(e)]
    return pipe, ests


@pytest.mark.parametrize(
    "argv",
    [
        (),
        ("--model", "joint"),
        ("--model", "zupt"),
        ("--model", "zupt", "--calibration", "CAL"),
    ],
    ids=["velocity", "joint", "zupt", "zupt+calibration"],
)
def test_a_missing_axis_is_one_predict_only_step(bench, argv, tmp_path):
    if "--calibration" in argv:
        cal = tmp_path / "cal.json"
        from imu_tui.calibration import Calibration

        Calibration(kind="bias-only", bias=(0.0, 0.0, 0.0), matrix=np.eye(3).tolist()).save(cal)
        argv = (*argv[:-1], str(cal))
    t, a, g = bench.t_s, bench.accel_mps2.copy(), bench.gyro_radps
    gaps = [1500, 3200]
    a[1500, 0] = np.nan  # x missing
    a[3200, :] = np.nan  # a gyro-only line
    cfg = config(*argv)
    pipe, ests = run(cfg, t, a, g)
    _, clean = run(cfg, t, bench.accel_mps2, g)
    vm = np.vstack([e.v_meas for e in ests])
    for k in gaps:  # the integrator holds across the gap
        np.testing.assert_array_equal(vm[k, 0], vm[k - 1, 0])
    assert np.isfinite(vm).all()
    for f in cfg.labels:
        x = np.vstack([e.filters[f].x for e in ests])
        lam = np.vstack([e.filters[f].lam for e in ests])
        assert np.isfinite(x).all(), f
        assert np.isnan(lam[1500, 0]) and np.isnan(lam[3200]).all()
        x_clean = np.vstack([e.filters[f].x for e in clean])
        np.testing.assert_array_equal(x[:1500], x_clean[:1500])  # nothing before changes
        assert np.max(np.abs(x[-500:] - x_clean[-500:])) < 0.05  # one 10 ms sample lost
    assert pipe.bank.skipped == 2
