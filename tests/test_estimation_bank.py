"""FilterBank: streaming, NaN skipping, predict-only rows, reset, joint, bad input."""

import subprocess
import sys

import numpy as np
import pytest

from imu_tui.estimation import FilterBank, FilterConfig, ModelError, ModelSpec

ALL = [
    FilterConfig("kf"),
    FilterConfig("ffkf", fading=1.2),
    FilterConfig("afkf1", c0="thesis", name="a1_thesis"),
    FilterConfig("afkf2", c0="forget:0.9", name="a2_forget"),
    FilterConfig("afkf1", c0="hybrid:0.8", warmup=3, name="a1_hybrid"),
    FilterConfig("afkf2", c0="window:5", beta=1.5, name="a2_window"),
]


def data(seed: int, n: int, axes: int):
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.008, 0.012, n)
    y = np.cumsum(rng.normal(scale=0.02, size=(n, axes)), axis=0)
    y[n // 2 :] += 1.0
    y[rng.random((n, axes)) < 0.02] = np.nan
    hm = rng.random(n) > 0.1
    return dt, y, hm


@pytest.mark.parametrize("model", ["velocity", "joint"])
def test_streaming_chunks_equal_one_call(model):
    spec = ModelSpec(model, n_axes=3 if model == "joint" else 2, q=0.3, r=1e-3)
    dt, y, hm = data(1, 240, spec.n_axes)
    whole = FilterBank(spec, ALL).process(dt, y, has_meas=hm)
    bank = FilterBank(spec, ALL)
    cuts = [0, 1, 50, 51, 170, 240]
    parts = [
        bank.process(dt[a:b], y[a:b], has_meas=hm[a:b])
        for a, b in zip(cuts[:-1], cuts[1:], strict=True)
    ]
    for label, out in whole.items():
        for field in ("x", "lam", "gain", "nis"):
            joined = np.concatenate([getattr(p[label], field) for p in parts])
            np.testing.assert_array_equal(joined, getattr(out, field), err_msg=f"{label}.{field}")
        assert out.x.shape == (240, spec.n_axes)
    assert bank.skipped == np.isnan(y).any(axis=1).sum() > 0


def test_nan_sample_is_a_counted_predict_only_step():
    spec = ModelSpec("velocity", n_axes=2)
    dt = np.full(6, 0.01)
    y = np.array([[0.1, 0.1], [0.2, 0.2], [np.nan, 0.3], [np.nan, 0.4], [0.5, 0.5], [0.6, 0.6]])
    bank = FilterBank(spec, [FilterConfig("afkf1")])
    out = bank.process(dt, y)["afkf1"]
    assert bank.skipped == 2
    assert np.isnan(out.lam[2:4, 0]).all() and np.isnan(out.nis[2:4, 0]).all()
    assert np.isfinite(out.x).all() and np.isfinite(out.lam[:, 1]).all()
    # exactly a step without a measurement on that axis (Φ and Q applied, no update);
    # the other axis never sees it
    hm = np.array([True, True, False, False, True, True])
    for a, has in ((0, hm), (1, np.ones(6, dtype=bool))):
        one = FilterBank(ModelSpec("velocity", n_axes=1), [FilterConfig("afkf1")])
        r = one.process(dt, np.nan_to_num(y[:, a : a + 1]), has_meas=has)["afkf1"]
        np.testing.assert_array_equal(r.x[:, 0], out.x[:, a])
        np.testing.assert_array_equal(r.lam[:, 0], out.lam[:, a])


def test_predict_only_rows_hold_lambda_and_give_nan_diagnostics():
    spec = ModelSpec("velocity", n_axes=1, error=ModelError(phi=0.9))
    dt = np.full(5, 0.01)
    y = np.array([[1.0], [1.0], [1.0], [5.0], [1.0]])
    hm = np.array([True, True, False, False, True])
    out = FilterBank(spec, [FilterConfig("afkf1")]).process(dt, y, has_meas=hm)["afkf1"]
    assert np.isnan(out.lam[2:4]).all() and np.isnan(out.gain[2:4]).all()
    assert out.x[2, 0] == pytest.approx(0.9 * out.x[1, 0])  # x⁻ = Φ x
    assert out.x[3, 0] == pytest.approx(0.81 * out.x[1, 0])  # y = 5 ignored


def test_reset_restarts_from_the_initial_state():
    spec = ModelSpec("joint", n_axes=2)
    dt, y, _ = data(3, 50, 2)
    bank = FilterBank(spec, ALL[:3])
    first = bank.process(dt, y)
    bank.process(dt, y)
    bank.reset()
    assert bank.skipped == 0
    again = bank.process(dt, y)
    for label in first:
        np.testing.assert_array_equal(first[label].x, again[label].x)


def test_joint_repeats_one_lambda_over_the_axes():
    spec = ModelSpec("joint", n_axes=3, error=ModelError(q=1e-4))
    dt, y, _ = data(4, 100, 3)
    out = FilterBank(spec, [FilterConfig("afkf2")]).process(dt, np.nan_to_num(y))["afkf2"]
    assert (out.lam[:, 0] == out.lam[:, 1]).all() and (out.lam[:, 1] == out.lam[:, 2]).all()
    assert out.lam.max() > 1.0


def test_velocity_bank_per_axis_equals_separate_one_axis_banks():
    dt, y, hm = data(5, 200, 2)
    both = FilterBank(ModelSpec("velocity", n_axes=2), ALL).process(dt, y, has_meas=hm)
    for a in range(2):
        single = FilterBank(ModelSpec("velocity", n_axes=1), ALL).process(
            dt, y[:, a : a + 1], has_meas=hm
        )
        for label in both:
            np.testing.assert_array_equal(both[label].x[:, a], single[label].x[:, 0])


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"dt": np.array([0.01, 0.0, 0.01])}, "dt"),
        ({"dt": np.array([0.01, -1.0, 0.01])}, "dt"),
        ({"dt": np.array([0.01, np.nan, 0.01])}, "dt"),
        ({"dt": np.full((3, 1), 0.01)}, "dt"),
        ({"y": np.zeros((3, 3))}, "y"),
        ({"y": np.zeros(3)}, "y"),
        ({"y": np.array([[0.0, 0.0], [np.inf, 0.0], [0.0, 0.0]])}, "y"),
        ({"u": np.zeros((3, 2))}, "u"),
        ({"has_meas": np.ones(3)}, "has_meas"),
        ({"has_meas": np.ones(2, dtype=bool)}, "has_meas"),
    ],
)
def test_bad_input_names_the_parameter(kwargs, word):
    args = {"dt": np.full(3, 0.01), "y": np.zeros((3, 2))} | kwargs
    bank = FilterBank(ModelSpec("velocity", n_axes=2), [FilterConfig("kf")])
    with pytest.raises(ValueError, match=rf"^{word}:"):
        bank.process(**args)


def test_bank_refuses_bad_construction():
    with pytest.raises(ValueError, match="filters"):
        FilterBank(ModelSpec(), [])
    with pytest.raises(ValueError, match="label 'kf'"):
        FilterBank(ModelSpec(), [FilterConfig("kf"), FilterConfig("kf")])
    with pytest.raises(ValueError, match="^model:"):
        FilterBank("velocity", [FilterConfig("kf")])
    with pytest.raises(ValueError, match="^filters:"):
        FilterBank(ModelSpec(), ["kf"])


def test_importing_the_estimation_package_loads_neither_textual_nor_serial():
    code = (
        "import sys, imu_tui.estimation as e\n"
        "from imu_tui.estimation import bank, kalman, kernels, models, policies\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('textual', 'textual_plotext', 'serial', 'plotext', 'numba'))\n"
        "print(bad)\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_without_numba_the_plain_path_gives_the_same_numbers():
    """IMU_TUI_NO_NUMBA=1: numba is never imported and the numbers do not change."""
    import os

    code = (
        "import sys, numpy as np\n"
        "from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec\n"
        "rng = np.random.default_rng(3)\n"
        "dt = rng.uniform(0.009, 0.011, 300); y = np.cumsum(rng.normal(size=(300, 2)), axis=0)\n"
        "out = FilterBank(ModelSpec(), FilterConfig.parse_list('kf,afkf1')).process(dt, y)\n"
        "assert 'numba' not in sys.modules\n"
        "print(repr(float(out['afkf1'].x.sum())), repr(float(out['afkf1'].lam.sum())))\n"
    )
    env = dict(os.environ, IMU_TUI_NO_NUMBA="1")
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env
    )
    assert proc.returncode == 0, proc.stderr
    rng = np.random.default_rng(3)
    dt = rng.uniform(0.009, 0.011, 300)
    y = np.cumsum(rng.normal(size=(300, 2)), axis=0)
    out = FilterBank(ModelSpec(), FilterConfig.parse_list("kf,afkf1")).process(dt, y)
    x_sum, lam_sum = (float(v) for v in proc.stdout.split())
    assert x_sum == pytest.approx(float(out["afkf1"].x.sum()), rel=1e-12)
    assert lam_sum == pytest.approx(float(out["afkf1"].lam.sum()), rel=1e-12)
    assert out["afkf1"].lam.max() > 1.0


def test_joint_with_equal_axes_gives_the_same_lambda_for_both_algorithms():
    """Equal q, r, p0 on every axis keep P = p I, so tr(N M⁻¹)/m = tr N / tr M;
    the generic step() (pseudo-inverse for algorithm 1) says the same."""
    spec = ModelSpec("joint", n_axes=3, error=ModelError(q=1e-3))
    dt, y, _ = data(8, 200, 3)
    y = np.nan_to_num(y)
    for fast in (True, False):
        out = FilterBank(spec, FilterConfig.parse_list("afkf1,afkf2"), fast=fast).process(dt, y)
        assert out["afkf1"].lam.max() > 1.0
        np.testing.assert_allclose(out["afkf1"].lam, out["afkf2"].lam, rtol=1e-10)
