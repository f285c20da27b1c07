"""RTS smoother of the zupt model: FilterPy's rts_smoother, a slow reference, chunking."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter, rts_smoother

from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec, init_state, matrices, step
from imu_tui.estimation.smoother import ZuptSmoother, rts_loop


def scenario(seed: int, n: int = 500):
    """Biased acceleration, rests and moves, irregular Δt."""
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.008, 0.012, n)
    move = (np.arange(n) // 60) % 2 == 1
    a_true = np.where(move[:, None], np.sin(np.arange(n) / 9.0)[:, None] * [1.0, -0.7], 0.0)
    u = a_true + [0.04, -0.02] + rng.normal(scale=0.02, size=(n, 2))
    return dt, u, ~move


SPEC = ModelSpec("zupt", n_axes=2, r=1e-4, p0=0.3, qa=4e-4, qb=1e-5)


def forward(spec, config, dt, u, still, cuts=()):
    bank = FilterBank(spec, [config])
    bank.record = True
    sm = ZuptSmoother(spec)
    for s in np.split(np.arange(len(dt)), list(cuts)):
        o = bank.process(dt[s], np.zeros_like(u[s]), u=u[s], has_meas=still[s])[config.label]
        sm.add(dt[s], o)
    return sm


def test_kf_smoother_matches_filterpy_rts_smoother():
    dt, u, still = scenario(1)
    vs, bs, Ps = forward(SPEC, FilterConfig("kf"), dt, u, still).smooth()
    N = len(dt)
    for a in range(2):
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.x, kf.P = np.zeros((2, 1)), SPEC.p0 * np.eye(2)
        Xs, Pf, Fs, Qs, D = [], [], [], [], []
        d = np.zeros((2, 1))  # the input's deterministic part: d[k] = Φ d[k−1] + B u[k]
        for k in range(N):
            m = matrices(SPEC, dt[k])
            kf.F, kf.B, kf.Q, kf.H, kf.R = m.Phi, m.B, m.Q, m.H, m.R
            kf.predict(u=np.array([[u[k, a]]]))
            if still[k]:
                kf.update(np.array([[0.0]]))
            d = m.Phi @ d + m.B * u[k, a]
            Xs.append(kf.x.ravel().copy())
            Pf.append(kf.P.copy())
            D.append(d.ravel().copy())
        for k in range(N):  # FilterPy: Fs[k], Qs[k] take step k to k+1
            m = matrices(SPEC, dt[min(k + 1, N - 1)])
            Fs.append(m.Phi)
            Qs.append(m.Q)
        D = np.array(D)
        # rts_smoother has no control input: smooth x − d (a linear system without
        # input, same covariances), then add d back
        xs, Pss, _, _ = rts_smoother(np.array(Xs) - D, np.array(Pf), Fs, Qs)
        xs = xs + D
        np.testing.assert_allclose(vs[:, a], xs[:, 0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(bs[:, a], xs[:, 1], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(Ps[:, a, 0], Pss[:, 0, 0], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(Ps[:, a, 1], Pss[:, 0, 1], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(Ps[:, a, 2], Pss[:, 1, 1], rtol=1e-9, atol=1e-15)


def reference(spec, config, dt, u, still, a):
    """Slow reference: step() states as recorded P⁻, P, Φ, then RTS in matrix form."""
    st = init_state(np.zeros(2), spec.p0 * np.eye(2), 1, config)
    xs, Ps, xps, Pps, Phis = [], [], [], [], []
    for k in range(len(dt)):
        m = matrices(spec, dt[k])
        x_prior = m.Phi @ st.x + (m.B @ [u[k, a]])
        P_prev = st.P
        st, d = step(st, np.zeros(1), m.Phi, m.G, m.Q, m.H, m.R, config, B=m.B, u=[u[k, a]],
                     has_meas=bool(still[k]))  # fmt: skip
        lam = d.lam if still[k] else 1.0
        xps.append(x_prior)
        Pps.append(lam * m.Phi @ P_prev @ m.Phi.T + m.Q)
        xs.append(st.x)
        Ps.append(st.P)
        Phis.append(m.Phi)
    N = len(dt)
    out_x, out_P = [None] * N, [None] * N
    out_x[-1], out_P[-1] = xs[-1], Ps[-1]
    for k in range(N - 2, -1, -1):
        C = Ps[k] @ Phis[k + 1].T @ np.linalg.inv(Pps[k + 1])
        out_x[k] = xs[k] + C @ (out_x[k + 1] - xps[k + 1])
        out_P[k] = Ps[k] + C @ (out_P[k + 1] - Pps[k + 1]) @ C.T
    return np.array(xs), np.array(Ps), np.array(out_x), np.array(out_P)


@pytest.mark.parametrize("policy", ["kf", "ffkf", "afkf1", "afkf2"])
def test_every_policy_matches_the_slow_reference_and_chunking_changes_nothing(policy):
    dt, u, still = scenario(2, n=300)
    cfg = FilterConfig(policy)
    sm = forward(SPEC, cfg, dt, u, still, cuts=(1, 77, 78, 200))
    vs, bs, Ps = sm.smooth()
    for a in range(2):
        xf, Pf, xr, Pr = reference(SPEC, cfg, dt, u, still, a)
        P = np.concatenate(sm._P)[:, a]
        np.testing.assert_allclose(P[:, 0], Pf[:, 0, 0], rtol=1e-10)
        np.testing.assert_allclose(P[:, 2], Pf[:, 1, 1], rtol=1e-10)
        np.testing.assert_allclose(vs[:, a], xr[:, 0], rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(bs[:, a], xr[:, 1], rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(Ps[:, a, 0], Pr[:, 0, 0], rtol=1e-8, atol=1e-15)
    whole = forward(SPEC, cfg, dt, u, still).smooth()
    np.testing.assert_allclose(whole[0], vs, rtol=1e-12, atol=1e-14)


def test_smoothing_lowers_the_error_between_stops():
    rng = np.random.default_rng(7)
    n = 1200
    dt = np.full(n, 0.01)
    t = np.arange(n) * 0.01
    move = (t % 4.0) >= 2.0
    ph = (t % 4.0 - 2.0) / 2.0
    a_true = np.where(move, np.pi / 2.0 * np.sin(2 * np.pi * ph), 0.0)  # v = 0.5 sin²(π ph)
    v_true = np.cumsum(a_true * dt)
    u = (a_true + 0.05 + rng.normal(scale=0.01, size=n))[:, None]
    spec = ModelSpec("zupt", n_axes=1, r=1e-6, qa=1e-6, qb=1e-8)
    sm = ZuptSmoother(spec)
    bank = FilterBank(spec, [FilterConfig("kf")])
    bank.record = True
    o = bank.process(dt, np.zeros((n, 1)), u=u, has_meas=~move)
    sm.add(dt, o["kf"])
    vs, bs, Ps = sm.smooth()
    err_f = np.sqrt(np.mean((o["kf"].x[:, 0] - v_true) ** 2))
    err_s = np.sqrt(np.mean((vs[:, 0] - v_true) ** 2))
    assert err_s < 0.5 * err_f
    assert np.all(Ps[:, 0, 0] <= np.concatenate(sm._P)[:, 0, 0] * (1 + 1e-9))  # P̂ ≤ P


def test_limit_and_bad_spec_are_refused():
    with pytest.raises(ValueError, match="zupt"):
        ZuptSmoother(ModelSpec("velocity"))
    sm = ZuptSmoother(ModelSpec("zupt", n_axes=1), max_samples=10)
    bank = FilterBank(ModelSpec("zupt", n_axes=1), [FilterConfig("kf")])
    dt, z = np.full(8, 0.01), np.zeros((8, 1))
    o = bank.process(dt, z, u=z, has_meas=np.ones(8, dtype=bool))["kf"]
    with pytest.raises(ValueError, match="did not record"):
        sm.add(dt, o)  # the bank was not recording
    bank.record = True
    o = bank.process(dt, z, u=z, has_meas=np.ones(8, dtype=bool))["kf"]
    sm.add(dt, o)
    with pytest.raises(ValueError, match="--smooth keeps the whole forward pass"):
        sm.add(dt, o)
    assert ZuptSmoother.bytes_per_sample(2) == 168
    assert callable(rts_loop)
