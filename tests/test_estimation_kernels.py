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
    step,
)
from imu_tui.estimation.recursion import new_c0_state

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


def random_tables(rng: np.random.Generator, n: int, m: int, U: int):
    """U random well-conditioned models of n states, m measurements, one input:
    Φ = 0.97 × a random rotation, Q diagonal, so rounding is not amplified."""
    Phi = np.empty((U, n, n))
    for j in range(U):
        q_, r_ = np.linalg.qr(rng.normal(size=(n, n)))
        Phi[j] = 0.97 * q_ * np.sign(np.diag(r_))
    Q = np.stack([np.diag(rng.uniform(0.01, 0.1, n)) for _ in range(U)])
    B = rng.normal(size=(U, n, 1))
    R = np.stack([np.diag(rng.uniform(0.05, 0.2, m)) for _ in range(U)])
    H = rng.normal(size=(m, n))
    H /= np.linalg.norm(H, axis=1, keepdims=True)
    return Phi, Q, B, R, H


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("c0", C0S)
@pytest.mark.parametrize(("n", "m"), [(1, 1), (2, 1), (3, 1), (2, 2), (3, 2), (3, 3)])
def test_model_kernel_agrees_with_step(policy, c0, n, m):
    """kernels.model_loop (fast and plain) against step() with the same matrices,
    including m > 1 (where algorithms 1 and 2 differ) and the recorded x⁻, P⁻, P."""
    rng = np.random.default_rng(100 + 10 * n + m)
    N, U = 300, 7
    Phi, Q, B, R, H = random_tables(rng, n, m, U)
    idx = rng.integers(0, U, N).astype(np.int64)
    u = rng.normal(size=(N, 1))
    y = np.cumsum(rng.normal(scale=0.3, size=(N, m)), axis=0)
    y[N // 2 :] += 2.0
    y[rng.random(N) < 0.03, 0] = np.nan
    hm = rng.random(N) > 0.2
    cfg = FilterConfig(policy, fading=1.2, c0=c0, warmup=3, beta=1.2)
    P0 = np.eye(n) * 0.7
    results = []
    for fn in (kernels.model_kernel(), kernels.model_loop):
        c0s, D1, wsum, wbuf = new_c0_state(m, cfg.c0_spec.window)
        x, P = np.zeros(n), P0.copy()
        outs = [np.empty((N, n)), np.empty(N), np.empty((N, n, m)), np.empty(N)]
        rec = [np.empty((N, n)), np.empty((N, n, n)), np.empty((N, n, n))]
        skipped = fn(
            idx, Phi, Q, B, R, H, kernels.STEP_TABLES, np.zeros((N, 0)), u, y, hm, cfg.beta,
            cfg.policy_code,
            cfg.fading, cfg.lambda_max, cfg.c0_spec.code, cfg.c0_spec.b, cfg.warmup,
            c0s, D1, wsum, wbuf, x, P, *outs, *rec,
        )  # fmt: skip
        results.append((outs, rec, x, P, skipped))
    state = init_state(np.zeros(n), P0, m, cfg)
    ref = [np.empty((N, n)), np.empty(N), np.empty((N, n, m)), np.empty(N)]
    P_post = np.empty((N, n, n))
    skipped = 0
    eye = np.eye(n)
    for k in range(N):
        j = idx[k]
        state, d = step(
            state, y[k], Phi[j], eye, Q[j], H, R[j], cfg, B=B[j], u=u[k], has_meas=bool(hm[k]),
        )  # fmt: skip
        ref[0][k], ref[1][k], ref[2][k], ref[3][k] = d.x, d.lam, d.K, d.nis
        P_post[k] = state.P
        skipped += d.skipped
    assert skipped > 0
    # With λ fed back from the innovations (afkf: λ jumps between 1 and ~100 from
    # step to step on these random models), a 1-ulp change of the input already
    # moves step()'s own output by ~1e-10, so the adaptive policies agree to
    # 1e-9; with λ fixed (kf, ffkf) the paths agree to 1e-12.
    rtol = 1e-9 if cfg.adaptive else 1e-12
    for outs, rec, x, P, sk in results:
        assert sk == skipped
        for got, want in zip(outs, ref, strict=True):
            np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
            np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol)
        np.testing.assert_allclose(rec[2], P_post, rtol=rtol, atol=rtol)
        np.testing.assert_allclose(x, state.x, rtol=rtol, atol=rtol)
        np.testing.assert_allclose(P, state.P, rtol=rtol, atol=rtol)
    if policy.startswith("afkf"):
        assert np.nanmax(ref[1]) > 1.0


def test_model_kernel_is_numba_compiled():
    fast = kernels.model_kernel()
    assert fast is not kernels.model_loop and fast.py_func is kernels.model_loop


@pytest.mark.parametrize("jitter", [False, True])
def test_bank_zupt_fast_path_equals_generic_step(jitter):
    """The bank's zupt path (tables per distinct Δt + scalar kernel) == step() per sample."""
    rng = np.random.default_rng(41)
    N = 400
    dt = rng.uniform(0.009, 0.011, N) if jitter else np.full(N, 0.01)
    u = rng.normal(scale=0.2, size=(N, 2)) + 0.05
    y = np.zeros((N, 2))
    y[rng.random((N, 2)) < 0.02] = np.nan
    hm = (np.arange(N) // 50) % 2 == 0  # still / moving in turns
    spec = ModelSpec("zupt", n_axes=2, r=1e-4, error=ModelError(phi=0.99, q=5.0))
    cfgs = [FilterConfig(p, c0=c, fading=1.1, name=f"{p}-{c}") for p in POLICIES for c in C0S]
    fast, slow = FilterBank(spec, cfgs), FilterBank(spec, cfgs, fast=False)
    assert fast._path == "model"
    for a, b in ((0, 170), (170, 400)):
        f_out = fast.process(dt[a:b], y[a:b], u=u[a:b], has_meas=hm[a:b])
        s_out = slow.process(dt[a:b], y[a:b], u=u[a:b], has_meas=hm[a:b])
        for label in f_out:
            for field in ("x", "lam", "gain", "nis", "bias"):
                np.testing.assert_allclose(
                    getattr(f_out[label], field), getattr(s_out[label], field),
                    rtol=1e-11, atol=1e-13, err_msg=f"{label}.{field}",
                )  # fmt: skip
    assert fast.skipped == slow.skipped > 0


@pytest.mark.parametrize("m", [2, 3, 6])
@pytest.mark.parametrize("rank", ["full", "singular"])
def test_trace_n_pinv_m_equals_numpy_pinv(m, rank):
    """Algorithm 1's tr(N M⁺) (Jacobi eigen-decomposition) against numpy.linalg.pinv."""
    from imu_tui.estimation.recursion import _trace_n_pinv_m

    rng = np.random.default_rng(7 * m)
    for _ in range(50):
        k = m if rank == "full" else m - 1
        F = rng.normal(size=(m, k)) * rng.uniform(1e-3, 1e3)
        M = F @ F.T  # symmetric PSD, rank k
        N = rng.normal(size=(m, m))
        N = N + N.T
        want = np.trace(N @ np.linalg.pinv(M, rcond=1e-10, hermitian=True))
        got = _trace_n_pinv_m(N, M)
        assert got == pytest.approx(want, rel=1e-7, abs=1e-9 * abs(want) + 1e-300)
    assert _trace_n_pinv_m(np.eye(m), np.zeros((m, m))) == 0.0  # M = 0: no direction seen


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("c0", C0S)
def test_plain_python_loop_is_bit_identical(policy, c0):
    """velocity_loop_plain (floats and lists, the uncompiled path) gives exactly the
    numbers of velocity_loop, run as plain Python and compiled, and the same state."""
    spec = ModelSpec("velocity", n_axes=1, q=0.5, r=1e-3, p0=2.0, error=ModelError(phi=0.97))
    compiled = kernels.velocity_kernel()  # numba's
    assert compiled is not kernels.velocity_loop_plain
    for seed, (warmup, beta, lmax) in enumerate([(0, 1.0, 1e6), (5, 1.5, 30.0), (2, 1.0, 2.0)]):
        cfg = FilterConfig(policy, fading=1.3, c0=c0, warmup=warmup, beta=beta, lambda_max=lmax)
        dt, y, has_meas = sequence(seed, 600, 1)
        want = run_kernel(kernels.velocity_loop, cfg, spec, dt, y, has_meas)
        for fn in (kernels.velocity_loop_plain, compiled):
            # two chunks: the state carried in st/wbuf must continue exactly
            st, wbuf = kernels.new_velocity_state(spec.p0, cfg.c0_spec.window, 1)
            outs = [np.empty_like(y) for _ in range(4)]
            skipped = 0
            for lo, hi in ((0, 250), (250, 600)):
                part = [o[lo:hi] for o in outs]
                skipped += fn(
                    dt[lo:hi], y[lo:hi], has_meas[lo:hi], 0, 1, 0.97, 0.5, 1e-3, cfg.beta,
                    cfg.policy_code, cfg.fading, cfg.lambda_max, cfg.c0_spec.code,
                    cfg.c0_spec.b, cfg.warmup, st, wbuf, *part,
                )  # fmt: skip
            for got, ref in zip(outs, want[0], strict=True):
                np.testing.assert_array_equal(got, ref)
            np.testing.assert_array_equal(st, want[1])
            assert skipped == want[2] > 0
        if policy.startswith("afkf"):
            assert np.nanmax(want[0][1]) > 1.0


LANE_FILTERS = [
    FilterConfig("kf"),
    FilterConfig("ffkf", fading=1.2, name="ff"),
    FilterConfig("afkf1", c0="window:7", warmup=3),
    FilterConfig("afkf2", c0="forget:0.95", beta=1.5, lambda_max=30.0),
    FilterConfig("afkf1", c0="hybrid:0.9", name="hyb"),
    FilterConfig("afkf2", c0="window:2", name="w2"),
]


@pytest.mark.parametrize("model, n_axes", [("velocity", 2), ("joint", 3)])
def test_lanes_are_the_single_filter_loop_bit_for_bit(model, n_axes):
    """velocity_lanes (every filter and axis interleaved in one loop, as FilterBank runs
    them), compiled and plain, gives exactly the numbers of velocity_loop run filter by
    filter and axis by axis, over two chunks (the lanes' state carried), with mixed
    policies, C0 kinds and window lengths in one bank."""
    spec = ModelSpec(model, n_axes=n_axes, q=0.5, r=1e-3, p0=2.0, error=ModelError(phi=0.97))
    dt, y, hm = sequence(21, 500, n_axes)
    ref = {}
    m = 1 if model == "velocity" else n_axes
    for f in LANE_FILTERS:
        outs = [np.empty_like(y) for _ in range(4)]
        for a in range(n_axes // m):
            st, wbuf = kernels.new_velocity_state(spec.p0, f.c0_spec.window, m)
            kernels.velocity_loop(
                dt, y, hm, a * m, m, 0.97, 0.5, 1e-3, f.beta, f.policy_code, f.fading,
                f.lambda_max, f.c0_spec.code, f.c0_spec.b, f.warmup, st, wbuf, *outs,
            )  # fmt: skip
        ref[f.label] = outs
    assert any(np.nanmax(ref[f.label][1]) > 1.0 for f in LANE_FILTERS)  # fading happens
    fast = kernels.lanes_kernel()
    assert fast is not kernels.velocity_lanes_plain and fast.py_func is kernels.velocity_lanes
    for kernel in (fast, kernels.velocity_lanes_plain):
        bank = FilterBank(spec, LANE_FILTERS)
        bank._kernel = kernel
        got = [
            bank.process(dt[lo:hi], y[lo:hi], has_meas=hm[lo:hi])
            for lo, hi in ((0, 180), (180, 500))
        ]
        for f in LANE_FILTERS:
            g = got[0][f.label], got[1][f.label]
            for i, name in enumerate(("x", "lam", "gain", "nis")):
                joined = np.concatenate([getattr(g[0], name), getattr(g[1], name)])
                np.testing.assert_array_equal(joined, ref[f.label][i], err_msg=f"{f.label} {name}")


def table_run(fn, spec: ModelSpec, cfg: FilterConfig, dt, y, u, hm):
    """The reference: model_loop over a table per distinct Δt (np.unique, the model's
    matrices_many, G Q Gᵀ by matrix products); per instance (x, λ, K, NIS)."""
    from imu_tui.estimation.models import matrices_many

    N, n, m = len(dt), spec.state_dim, spec.meas_dim
    uniq, idx = np.unique(dt, return_inverse=True)
    res = []
    for a in range(spec.n_axes if spec.per_axis else 1):
        mm = matrices_many(spec, uniq, a)
        GQG = np.ascontiguousarray(mm.G @ mm.Q @ np.swapaxes(mm.G, 1, 2))
        B = np.zeros((len(uniq), n, 0)) if mm.B is None else np.ascontiguousarray(mm.B)
        c0, D1, wsum, wbuf = new_c0_state(m, cfg.c0_spec.window)
        x, P = np.zeros(n), np.array(initial_covariance(spec, a), dtype=float)
        outs = [np.empty((N, n)), np.empty(N), np.empty((N, n, m)), np.empty(N)]
        none = [np.empty((0, n)), np.empty((0, n, n)), np.empty((0, n, n))]
        ya = np.ascontiguousarray(y[:, a : a + 1] if spec.per_axis else y)
        ua = np.ascontiguousarray(u[:, a : a + 1]) if B.shape[2] else np.zeros((N, 0))
        fn(
            idx.astype(np.int64).reshape(-1), np.ascontiguousarray(mm.Phi), GQG, B,
            np.ascontiguousarray(mm.R), np.ascontiguousarray(mm.H[0]), kernels.STEP_TABLES,
            np.zeros((N, 0)), ua, ya, hm, cfg.beta, cfg.policy_code, cfg.fading,
            cfg.lambda_max, cfg.c0_spec.code, cfg.c0_spec.b, cfg.warmup, c0, D1, wsum, wbuf,
            x, P, *outs, *none,
        )  # fmt: skip
        res.append(outs)
    return res


@pytest.mark.parametrize("jitter", [False, True])
@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "plain"])
@pytest.mark.parametrize(
    "spec",
    [
        ModelSpec("zupt", n_axes=2, r=1e-4, error=ModelError(phi=0.99, q=5.0)),
        ModelSpec("zupt", n_axes=1, qb=0.0),
        ModelSpec("joint", n_axes=3, q=(0.5, 2.0, 1.0), r=(1e-3, 1e-2, 1e-3)),
    ],
    ids=["zupt", "zupt-qb0", "joint-per-axis"],
)
def test_matrices_built_per_step_equal_the_tables(spec, compiled, jitter):
    """The bank's model loop builds each step's Φ, G Q Gᵀ, B from the sample's Δt:
    the same numbers, bit for bit, as a table per distinct Δt (host-clock Δt: nearly
    every one distinct), compiled and plain, over two chunks."""
    rng = np.random.default_rng(7)
    N, A = 700, spec.n_axes
    dt = np.full(N, 0.01) + (np.abs(rng.normal(0, 3e-4, N)) if jitter else 0.0)
    u = rng.normal(0, 0.3, (N, A)) + 0.05
    if spec.name == "zupt":
        y, hm = np.zeros((N, A)), (np.arange(N) // 60) % 2 == 0
    else:
        y, hm = np.cumsum(rng.normal(0, 0.05, (N, A)), axis=0), rng.random(N) > 0.05
        y[N // 2 :] += 1.0
    y[rng.random((N, A)) < 0.02] = np.nan
    fn = kernels.model_kernel() if compiled else kernels.model_loop
    for cfg in (FilterConfig("kf"), FilterConfig("afkf1", c0="window:9"), FilterConfig("afkf2")):
        want = table_run(fn, spec, cfg, dt, y, u, hm)
        bank = FilterBank(spec, [cfg])
        bank._model = fn
        parts = []
        for a, b in ((0, 300), (300, N)):
            ua = u[a:b] if spec.name == "zupt" else None
            parts.append(bank.process(dt[a:b], y[a:b], u=ua, has_meas=hm[a:b])[cfg.label])
        x = np.concatenate([p.x for p in parts])
        lam = np.concatenate([p.lam for p in parts])
        nis = np.concatenate([p.nis for p in parts])
        if spec.per_axis:
            for a in range(A):
                np.testing.assert_array_equal(x[:, a], want[a][0][:, 0])
                np.testing.assert_array_equal(lam[:, a], want[a][1])
                np.testing.assert_array_equal(nis[:, a], want[a][3])
            bias = np.concatenate([p.bias for p in parts])
            np.testing.assert_array_equal(bias[:, 0], want[0][0][:, 1])
        else:
            np.testing.assert_array_equal(x, want[0][0])
            np.testing.assert_array_equal(lam[:, 0], want[0][1])
            np.testing.assert_array_equal(nis[:, 0], want[0][3])
        assert np.isfinite(x).all()
        if cfg.adaptive:
            assert np.nanmax(lam) > 1.0 or spec.name == "zupt"
