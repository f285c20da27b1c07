"""kf and ffkf against FilterPy's KalmanFilter (the peer library), step by step."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from imu_tui.estimation import FilterBank, FilterConfig, ModelError, ModelSpec, init_state, step


def random_model(rng: np.random.Generator, n: int, m: int, c: int = 0):
    """A random stable-ish model: Φ (n,n), G (n,p), Q (p,p) PD, H (m,n), R (m,m) PD, B."""
    p = rng.integers(1, n + 1)
    Phi = rng.normal(size=(n, n))
    Phi *= 0.98 / max(1e-9, np.max(np.abs(np.linalg.eigvals(Phi))))
    Phi += 0.02 * np.eye(n)
    G = rng.normal(size=(n, p))
    A = rng.normal(size=(p, p))
    Q = A @ A.T + 0.1 * np.eye(p)
    H = rng.normal(size=(m, n))
    Bm = rng.normal(size=(m, m))
    R = Bm @ Bm.T + 0.1 * np.eye(m)
    B = rng.normal(size=(n, c)) if c else None
    return Phi, G, Q, H, R, B


def run_pair(seed: int, n: int, m: int, config: FilterConfig, alpha: float, c: int = 0):
    rng = np.random.default_rng(seed)
    Phi, G, Q, H, R, B = random_model(rng, n, m, c)
    x0 = rng.normal(size=n)
    A = rng.normal(size=(n, n))
    P0 = A @ A.T + 0.5 * np.eye(n)
    steps = 60
    ys = rng.normal(scale=3.0, size=(steps, m))
    us = rng.normal(size=(steps, c)) if c else [None] * steps

    kf = KalmanFilter(dim_x=n, dim_z=m, dim_u=c)
    kf.F, kf.H, kf.Q, kf.R = Phi.copy(), H.copy(), G @ Q @ G.T, R.copy()
    kf.P, kf.x = P0.copy(), x0.reshape(n, 1).copy()
    if c:
        kf.B = B.copy()
    kf.alpha = alpha

    state = init_state(x0, P0, m, config)
    worst = 0.0
    for k in range(steps):
        kf.predict(u=None if us[k] is None else us[k].reshape(c, 1))
        kf.update(ys[k].reshape(m, 1))
        state, diag = step(state, ys[k], Phi, G, Q, H, R, config, B=B, u=us[k])
        scale = 1.0 + np.max(np.abs(kf.x))
        worst = max(worst, np.max(np.abs(state.x - kf.x.ravel())) / scale)
        np.testing.assert_allclose(state.x, kf.x.ravel(), rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(state.P, kf.P, rtol=1e-10, atol=1e-10 * np.max(np.abs(kf.P)))
        np.testing.assert_allclose(diag.K, kf.K, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(diag.z, kf.y.ravel(), rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(diag.S, kf.S, rtol=1e-10)
        assert diag.lam == pytest.approx(alpha * alpha, rel=1e-15)
    return worst


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (2, 2), (3, 1), (3, 2)])
def test_kf_equals_filterpy(seed, n, m):
    run_pair(seed, n, m, FilterConfig("kf"), alpha=1.0)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("n,m", [(1, 1), (2, 2), (3, 2)])
def test_kf_with_control_input_equals_filterpy(seed, n, m):
    run_pair(100 + seed, n, m, FilterConfig("kf"), alpha=1.0, c=2)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("alpha", [1.01, 1.1, 1.5])
@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (3, 2)])
def test_ffkf_with_c_alpha_squared_equals_filterpy_alpha(seed, alpha, n, m):
    run_pair(200 + seed, n, m, FilterConfig("ffkf", fading=alpha * alpha), alpha=alpha)


def test_nis_matches_filterpy_mahalanobis():
    rng = np.random.default_rng(7)
    Phi, G, Q, H, R, _ = random_model(rng, 3, 2)
    kf = KalmanFilter(dim_x=3, dim_z=2)
    kf.F, kf.H, kf.Q, kf.R = Phi, H, G @ Q @ G.T, R
    kf.P, kf.x = np.eye(3), np.zeros((3, 1))
    state = init_state(np.zeros(3), np.eye(3), 2, FilterConfig("kf"))
    for _ in range(20):
        y = rng.normal(size=2)
        kf.predict()
        kf.update(y.reshape(2, 1))
        state, diag = step(state, y, Phi, G, Q, H, R, FilterConfig("kf"))
        assert diag.nis == pytest.approx(kf.mahalanobis**2, rel=1e-9)


@pytest.mark.parametrize("policy, alpha", [("kf", 1.0), ("ffkf", 1.05)])
@pytest.mark.parametrize("model", ["velocity", "joint"])
def test_filter_bank_equals_filterpy_per_axis(policy, alpha, model):
    """The bank (fast kernel, varying Δt, a model error) against FilterPy, axis by axis."""
    rng = np.random.default_rng(31)
    n = 500
    dt = rng.uniform(0.008, 0.012, n)
    y = np.cumsum(rng.normal(scale=0.03, size=(n, 2)), axis=0)
    spec = ModelSpec(model, n_axes=2, q=0.8, r=2e-4, p0=0.5, error=ModelError(phi=0.95, q=3.0))
    cfg = FilterConfig(policy, fading=alpha * alpha)
    out = FilterBank(spec, [cfg]).process(dt, y)[policy]
    nis = np.empty((n, 2))
    for a in range(2):
        kf = KalmanFilter(dim_x=1, dim_z=1)
        kf.F[:] = 0.95
        kf.H[:] = 1.0
        kf.R[:] = 2e-4
        kf.P[:] = 0.5
        kf.alpha = alpha
        for k in range(n):
            kf.predict(Q=np.array([[dt[k] * (0.8 * 3.0) * dt[k]]]))
            kf.update(y[k, a])
            assert out.x[k, a] == pytest.approx(kf.x[0, 0], rel=1e-10, abs=1e-12)
            assert out.gain[k, a] == pytest.approx(kf.K[0, 0], rel=1e-10)
            nis[k, a] = kf.mahalanobis**2
    # joint: one NIS zᵀ S⁻¹ z over both axes = the sum of the per-axis ones
    want = nis if model == "velocity" else np.repeat(nis.sum(axis=1, keepdims=True), 2, axis=1)
    np.testing.assert_allclose(out.nis, want, rtol=1e-9, atol=1e-12)
