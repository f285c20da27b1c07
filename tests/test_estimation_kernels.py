"""The fast (numba) path, the plain path and the generic matrix step() agree."""

import numpy as np
import pytest

from imu_tui.estimation import (
    FilterBank,
    FilterConfig,
    ModelError,
    ModelSpec,
    init_state,
    initial_covariance,
    kernels,
    matrices,
    run_steps,
)

POLICIES = ["kf", "ffkf", "afkf1", "afkf2"]
C0S = ["thesis", "forget:0.95", "hybrid:0.9", "window:1", "window:7"]


def sequence(seed: int, n: int, m: int):
    """Random Δt, measured velocities with a jump (so λ > 1 happens), NaNs, predict-only rows."""
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.005, 0.02, n)
    y = np.cumsum(rng.normal(scale=0.05, size=(n, m)), axis=0)
    y[n // 3 :] += 2.0  # a step the model does not expect
    y += 0.3 * np.sin(np.arange(n) / 15.0)[:, None]
    y[rng.random((n, m)) < 0.03 / m] = np.nan
    has_meas = rng.random(n) > 0.05
    return dt, y, has_meas


def run_kernel(fn, cfg: FilterConfig, spec: ModelSpec, dt, y, has_meas):
    """Run one kernel over y (N, m) as one filter of m axes."""
    m = y.shape[1]
    st, wbuf = kernels.new_velocity_state(spec.p0, cfg.c0_spec.window, m)
    outs = [np.empty_like(y) for _ in range(4)]
    e = spec.error
    skipped = fn(
        dt, y, has_meas, 0, m, e.phi, spec.q * e.q, spec.r * e.r, cfg.beta, cfg.policy_code,
        cfg.fading, cfg.lambda_max, cfg.c0_spec.code, cfg.c0_spec.b, cfg.warmup,
        st, wbuf, *outs,
    )  # fmt: skip
    return outs, st, skipped


def run_generic(cfg: FilterConfig, spec: ModelSpec, dt, y, has_meas):
    """The reference loop of step() with the model's matrices; outputs (N, m)."""
    m = y.shape[1]
    state = init_state(np.zeros(m), initial_covariance(spec), m, cfg)
    state, diags = run_steps(state, dt, y, lambda d: matrices(spec, d), cfg, has_meas=has_meas)
    outs = [
        np.array([d.x for d in diags]),
        np.array([np.full(m, d.lam) for d in diags]),
        np.array([np.diag(d.K) for d in diags]),
        np.array([np.full(m, d.nis) for d in diags]),
    ]
    return outs, state, sum(d.skipped for d in diags)


CASES = [
    ("velocity", 1, ModelError(phi=0.97)),
    ("joint", 2, ModelError(q=0.1)),
    ("joint", 3, ModelError(phi=0.95, r=2.0)),
]


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("c0", C0S)
@pytest.mark.parametrize("model, m, error", CASES, ids=["velocity", "joint2", "joint3"])
def test_fast_plain_and_generic_agree(policy, c0, model, m, error):
    fast = kernels.velocity_kernel()
    spec = ModelSpec(model, n_axes=m, q=0.5, r=1e-3, p0=2.0, error=error)
    for seed, (warmup, beta, lmax) in enumerate([(0, 1.0, 1e6), (5, 1.5, 30.0)]):
        cfg = FilterConfig(policy, fading=1.3, c0=c0, warmup=warmup, beta=beta, lambda_max=lmax)
        dt, y, has_meas = sequence(seed, 400, m)
        f_out, f_st, f_skip = run_kernel(fast, cfg, spec, dt, y, has_meas)
        p_out, p_st, p_skip = run_kernel(kernels.velocity_loop, cfg, spec, dt, y, has_meas)
        g_out, g_st, g_skip = run_generic(cfg, spec, dt, y, has_meas)
        assert f_skip == p_skip == g_skip > 0
        for f, p, g in zip(f_out, p_out, g_out, strict=True):
            np.testing.assert_array_equal(np.isnan(f), np.isnan(g))
            np.testing.assert_allclose(f, p, rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(f, g, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(f_st, p_st, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(f_st[kernels.S_X :], g_st.x, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(np.diag(g_st.P), f_st[kernels.S_P], rtol=1e-12)
        assert f_st[kernels.S_LAM] == pytest.approx(g_st.lam, rel=1e-12)
        if policy.startswith("afkf"):
            assert np.nanmax(f_out[1]) > 1.0, "the sequence must exercise the fading"


def test_the_fast_path_is_numba_compiled():
    """numba is in the test extra: the kernel the bank uses must be the compiled one."""
    assert kernels.numba_available()
    fast = kernels.velocity_kernel()
    assert fast is not kernels.velocity_loop
    assert fast.py_func is kernels.velocity_loop  # the very same Python source


@pytest.mark.parametrize("model", ["velocity", "joint"])
def test_bank_matches_the_generic_loop(model):
    """The bank's output equals the generic step() loop (axis by axis for velocity)."""
    spec = ModelSpec(model, n_axes=2, q=0.5, r=1e-3)
    cfg = FilterConfig("afkf1", c0="forget:0.9")
    dt, y, hm = sequence(11, 300, 2)
    out = FilterBank(spec, [cfg]).process(dt, y, has_meas=hm)["afkf1"]
    if model == "velocity":
        one = ModelSpec(model, n_axes=1, q=0.5, r=1e-3)
        refs = [run_generic(cfg, one, dt, y[:, a : a + 1], hm)[0] for a in range(2)]
        ref = [np.column_stack([r[i][:, 0] for r in refs]) for i in range(4)]
    else:
        ref = run_generic(cfg, spec, dt, y, hm)[0]
    for got, want in zip((out.x, out.lam, out.gain, out.nis), ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("model, axes", [("velocity", 2), ("joint", 2), ("joint", 3)])
def test_bank_fast_and_generic_paths_agree(model, axes):
    """FilterBank(fast=False) runs step() per sample (the path other models use)."""
    spec = ModelSpec(model, n_axes=axes, q=0.7, r=2e-3, error=ModelError(phi=0.98))
    cfgs = [FilterConfig(p, c0=c, fading=1.1, name=f"{p}-{c}") for p in POLICIES for c in C0S]
    dt, y, hm = sequence(13, 200, axes)
    fast, slow = FilterBank(spec, cfgs), FilterBank(spec, cfgs, fast=False)
    for a, b in ((0, 120), (120, 200)):  # streaming on both paths
        f_out = fast.process(dt[a:b], y[a:b], has_meas=hm[a:b])
        s_out = slow.process(dt[a:b], y[a:b], has_meas=hm[a:b])
        for label in f_out:
            for field in ("x", "lam", "gain", "nis"):
                np.testing.assert_allclose(
                    getattr(f_out[label], field), getattr(s_out[label], field),
                    rtol=1e-12, atol=1e-13, err_msg=f"{label}.{field}",
                )  # fmt: skip
            assert f_out[label].bias is None and s_out[label].bias is None
    assert fast.skipped == slow.skipped > 0
