"""Property tests (hypothesis): P stays symmetric PSD; λ pinned to 1 is the plain KF."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.estimation import FilterConfig, init_state, step

POLICY_CONFIGS = [
    FilterConfig("kf"),
    FilterConfig("ffkf", fading=1.3),
    FilterConfig("afkf1"),
    FilterConfig("afkf2"),
    FilterConfig("afkf1", c0="forget:0.9", lambda_max=1e3),
    FilterConfig("afkf2", c0="window:4", warmup=2, beta=2.0),
    FilterConfig("afkf1", c0="hybrid:0.7"),
]

floats = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)


@st.composite
def scenario(draw):
    n = draw(st.integers(1, 3))
    m = draw(st.integers(1, min(n, 2)))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    Phi = rng.normal(size=(n, n)) * draw(st.floats(0.1, 1.5))
    G = rng.normal(size=(n, n))
    A = rng.normal(size=(n, n))
    Q = A @ A.T * draw(st.floats(0.0, 10.0))
    H = rng.normal(size=(m, n))
    Bm = rng.normal(size=(m, m))
    R = Bm @ Bm.T + draw(st.floats(1e-3, 10.0)) * np.eye(m)
    steps = draw(st.integers(1, 40))
    ys = draw(st.lists(st.lists(floats, min_size=m, max_size=m), min_size=steps, max_size=steps))
    cfg = draw(st.sampled_from(POLICY_CONFIGS))
    # per step: 0 = measurement, 1 = predict only, 2 = NaN measurement (skipped)
    kinds = draw(st.lists(st.sampled_from([0, 0, 0, 1, 2]), min_size=steps, max_size=steps))
    return Phi, G, Q, H, R, np.array(ys, dtype=float), cfg, kinds


@settings(max_examples=150, deadline=None)
@given(scenario())
def test_P_stays_symmetric_positive_semidefinite(case):
    Phi, G, Q, H, R, ys, cfg, kinds = case
    n, m = Phi.shape[0], H.shape[0]
    state = init_state(np.zeros(n), np.eye(n), m, cfg)
    tol = 0.0  # the rounding carried in P so far (an eigenvalue this far below 0 is rounding)
    phi2 = float(np.linalg.norm(Phi, 2)) ** 2
    for y, kind in zip(ys, kinds, strict=True):
        before = state
        if kind == 2:
            y = y.copy()
            y[0] = np.nan
        state, diag = step(state, y, Phi, G, Q, H, R, cfg, has_meas=kind != 1)
        P = state.P
        assert np.array_equal(P, P.T)
        if np.all(np.isfinite(P)):
            # rounding in one update is relative to the prior it starts from (λ Φ P Φᵀ +
            # G Q Gᵀ can be 1e4 times the posterior when λ is large and Q = 0), and the
            # rounding already in P is carried into the next prior times λ ‖Φ‖²: so the
            # tolerance grows the same way (with λ ≈ 1e4 for a few steps it compounds)
            lam = 1.0 if kind != 0 else diag.lam
            prior = lam * Phi @ before.P @ Phi.T + G @ Q @ G.T
            scale = max(1.0, float(np.max(np.abs(P))), float(np.max(np.abs(prior))))
            tol = lam * phi2 * tol + 1e-9 * scale
            assert np.min(np.linalg.eigvalsh(P)) >= -tol
        if kind == 0:
            assert diag.lam >= 1.0
        else:
            assert np.isnan(diag.lam) and np.isnan(diag.nis)
            assert state.lam == before.lam and state.n_updates == before.n_updates
        if kind == 2:  # a NaN measurement: a predict-only step, marked skipped
            assert diag.skipped and state.n_updates == before.n_updates


@settings(max_examples=100, deadline=None)
@given(scenario())
def test_lambda_one_policies_equal_plain_kf(case):
    """ffkf with c = 1, and afkf1/afkf2 capped at λ_max = 1, are exactly the KF."""
    Phi, G, Q, H, R, ys, _, _ = case
    n, m = Phi.shape[0], H.shape[0]
    configs = [
        FilterConfig("kf"),
        FilterConfig("ffkf", fading=1.0),
        FilterConfig("afkf1", lambda_max=1.0),
        FilterConfig("afkf2", lambda_max=1.0, c0="window:3"),
    ]
    states = [init_state(np.zeros(n), np.eye(n), m, c) for c in configs]
    for y in ys:
        states = [step(s, y, Phi, G, Q, H, R, c)[0] for s, c in zip(states, configs, strict=True)]
        for s in states[1:]:
            np.testing.assert_array_equal(s.x, states[0].x)
            np.testing.assert_array_equal(s.P, states[0].P)
