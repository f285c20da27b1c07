"""Strapdown mechanisation and error-state pieces against closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imu_tui.estimation import strapdown as sd

G = 9.80665


def _q(phi) -> np.ndarray:
    return sd.quat_exp(np.asarray(phi, dtype=float), np.empty(4))


def _mul(p, q) -> np.ndarray:
    return sd.quat_mul(p, q, np.empty(4))


def _dcm(q) -> np.ndarray:
    return sd.quat_to_dcm(q, np.empty((3, 3)))


def _log(q) -> np.ndarray:
    return sd.quat_log(q, np.empty(3))


def _angle_between(q_a, q_b) -> float:
    """Rotation angle of q_a ⊗ q_b*, rad."""
    return float(np.linalg.norm(_log(_mul(q_a, sd.quat_conj(q_b, np.empty(4))))))


def _random_quat(rng) -> np.ndarray:
    q = rng.standard_normal(4)
    return sd.quat_normalize(q, np.empty(4))


def _skew(a) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _rodrigues(phi) -> np.ndarray:
    th = np.linalg.norm(phi)
    k = _skew(phi / th)
    return np.eye(3) + math.sin(th) * k + (1 - math.cos(th)) * k @ k


# --- quaternion identities -------------------------------------------------------------


def test_product_norm_dcm_orthonormal_and_homomorphism():
    rng = np.random.default_rng(1)
    for _ in range(200):
        p, q = _random_quat(rng), _random_quat(rng)
        pq = _mul(p, q)
        assert abs(np.linalg.norm(pq) - 1) < 1e-15
        C = _dcm(pq)
        np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-15)
        assert abs(np.linalg.det(C) - 1) < 1e-14
        np.testing.assert_allclose(C, _dcm(p) @ _dcm(q), atol=1e-15)  # C(p ⊗ q) = C(p) C(q)
        v = rng.standard_normal(3)
        vq = np.concatenate([[0.0], v])
        rotated = _mul(_mul(pq, vq), sd.quat_conj(pq, np.empty(4)))  # q v q*
        np.testing.assert_allclose(rotated[1:], C @ v, atol=1e-14)
        unit = _mul(pq, sd.quat_conj(pq, np.empty(4)))
        np.testing.assert_allclose(unit, [1, 0, 0, 0], atol=1e-15)


def test_aliasing_outputs_give_the_same_product():
    rng = np.random.default_rng(2)
    p, q = _random_quat(rng), _random_quat(rng)
    expect = _mul(p, q)
    pa, qa = p.copy(), q.copy()
    sd.quat_mul(pa, q, pa)
    sd.quat_mul(p, qa, qa)
    np.testing.assert_array_equal(pa, expect)
    np.testing.assert_array_equal(qa, expect)


@pytest.mark.parametrize("scale", [1e-12, 1e-9, 1e-6, 3e-5, 1e-4, 1e-3, 0.3, 1.0, 3.0, 3.14])
def test_exp_log_round_trip_and_rodrigues(scale):
    rng = np.random.default_rng(3)
    for _ in range(50):
        u = rng.standard_normal(3)
        phi = scale * u / np.linalg.norm(u)
        q = _q(phi)
        assert abs(np.linalg.norm(q) - 1) < 1e-15
        np.testing.assert_allclose(_log(q), phi, rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(_log(-q), phi, rtol=1e-12, atol=1e-300)  # same rotation
        np.testing.assert_allclose(_dcm(q), _rodrigues(phi), atol=1e-15)


def test_small_angle_series_is_continuous_at_the_switch():
    u = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    below = _q(u * sd.SMALL_ANGLE * (1 - 1e-12))
    above = _q(u * sd.SMALL_ANGLE * (1 + 1e-12))
    np.testing.assert_allclose(below, above, rtol=0, atol=1e-16)


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-10, 1.5707])
def test_euler_at_and_near_gimbal_lock_gives_the_same_rotation(pitch):
    for roll, yaw in ((0.0, 0.0), (0.3, -1.2), (-2.0, 2.5), (math.pi, 0.1)):
        q = sd.euler_to_quat(roll, pitch, yaw, np.empty(4))
        rpy = sd.quat_to_euler(q, np.empty(3))
        assert abs(rpy[1] - pitch) < 1e-9
        assert _angle_between(sd.euler_to_quat(*rpy, np.empty(4)), q) < 1e-9


def test_euler_round_trip_and_zyx_order():
    rng = np.random.default_rng(4)
    for _ in range(200):
        r, p, y = rng.uniform(-3.1, 3.1), rng.uniform(-1.5, 1.5), rng.uniform(-3.1, 3.1)
        q = sd.euler_to_quat(r, p, y, np.empty(4))
        np.testing.assert_allclose(sd.quat_to_euler(q, np.empty(3)), [r, p, y], atol=1e-12)
        cr, sr, cp, sp, cy, sy = (f(a) for a in (r, p, y) for f in (math.cos, math.sin))
        Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        np.testing.assert_allclose(_dcm(q), Rz @ Ry @ Rx, atol=1e-15)


# --- attitude propagation --------------------------------------------------------------


@pytest.mark.parametrize("rate_hz", [100.0, 1000.0])
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("variable_dt", [False, True])
def test_constant_rate_gives_the_exact_angle(rate_hz, axis, variable_dt):
    rng = np.random.default_rng(5 + axis)
    n = int(rate_hz)
    dts = np.full(n, 1.0 / rate_hz)
    if variable_dt:
        dts = dts * rng.uniform(0.5, 1.5, n)  # a serial link's jittery intervals
    rate = 2.3  # rad/s
    b_g = np.array([0.01, -0.02, 0.015])
    w = b_g.copy()
    w[axis] += rate  # measured = true + bias
    q0 = sd.euler_to_quat(0.2, -0.4, 1.0, np.empty(4))
    q = q0.copy()
    for dt in dts:
        sd.attitude_step(q, w, b_g, float(dt), q)
    e = np.zeros(3)
    e[axis] = rate * dts.sum()
    expect = _mul(q0, _q(e))  # q0 ⊗ exp(ω T)
    assert _angle_between(q, expect) < 1e-12
    assert abs(np.linalg.norm(q) - 1) < 1e-15


def _coning_truth(t, alpha, big_omega):
    """Classic coning: q(t) = A(t) B A(t)*, A = exp(Ω t ẑ), B = exp(α x̂) (half angles
    inside exp): the body z axis sweeps a cone of half angle α about the nav z axis."""
    a = _q([0, 0, big_omega * t])
    b = _q([alpha, 0, 0])
    return _mul(_mul(a, b), sd.quat_conj(a, np.empty(4)))


def _coning_increment(t0, t1, alpha, big_omega):
    """∫ ω_b dt over [t0, t1] in closed form: ω_b(t) = Ω R_z(Ω t) [0, sin α, cos α − 1]."""
    u = np.array([0.0, math.sin(alpha), math.cos(alpha) - 1.0])
    ds = math.sin(big_omega * t1) - math.sin(big_omega * t0)
    dc = math.cos(big_omega * t1) - math.cos(big_omega * t0)
    return np.array([ds * u[0] + dc * u[1], -dc * u[0] + ds * u[1], big_omega * (t1 - t0) * u[2]])


def test_coning_closed_form_rate_is_the_derivative_of_the_truth():
    alpha, big_omega, t, h = 0.1, 2 * math.pi * 2, 0.37, 1e-6
    inc = _coning_increment(t - h, t + h, alpha, big_omega)
    q_a, q_b = _coning_truth(t - h, alpha, big_omega), _coning_truth(t + h, alpha, big_omega)
    rel = _log(_mul(sd.quat_conj(q_a, np.empty(4)), q_b))  # body-frame rotation over 2h
    np.testing.assert_allclose(rel, inc, rtol=1e-8, atol=1e-14)


def test_coning_term_cuts_the_coning_drift():
    """Coning at 2 Hz with a 0.1 rad cone, 10 s at 100 Hz, the gyro giving each interval's
    exact angle increment. Plain exact-per-interval rotation drifts about the cone axis
    (the increments do not commute); the second-order term removes most of it."""
    alpha, big_omega, rate, T = 0.1, 2 * math.pi * 2.0, 100.0, 10.0
    n = int(T * rate)
    dt = 1.0 / rate
    q_plain = _coning_truth(0.0, alpha, big_omega)
    q_con = q_plain.copy()
    zero = np.zeros(3)
    phi = np.empty(3)
    w_prev = None
    for k in range(n):
        w = _coning_increment(k * dt, (k + 1) * dt, alpha, big_omega) / dt  # interval mean rate
        sd.attitude_step(q_plain, w, zero, dt, q_plain)
        sd.coning_rotation_vector(w, w if w_prev is None else w_prev, zero, dt, dt, phi)
        sd.rotate_body(q_con, phi, q_con)
        w_prev = w
    truth = _coning_truth(T, alpha, big_omega)
    err_plain, err_con = _angle_between(q_plain, truth), _angle_between(q_con, truth)
    # the classic coning drift of a one-sample update, ½ Ω sin²α (1 − sin x / x) per
    # second with x = Ω Δt: 1.65e-3 rad over the 10 s (measured 1.647e-3)
    x = big_omega * dt
    drift = 0.5 * big_omega * math.sin(alpha) ** 2 * (1 - math.sin(x) / x) * T
    assert abs(err_plain / drift - 1) < 0.02
    assert err_con < err_plain / 100  # measured 6.8e-6 rad: 240 times smaller


# --- navigation -------------------------------------------------------------------------


def _run_nominal(q0, f, w, dts, b_a=None, b_g=None):
    p, v, q = np.zeros(3), np.zeros(3), q0.copy()
    c = np.empty((3, 3))
    b_a = np.zeros(3) if b_a is None else b_a
    b_g = np.zeros(3) if b_g is None else b_g
    for k, dt in enumerate(dts):
        sd.nominal_step(p, v, q, f[k], w[k], b_a, b_g, float(dt), G, p, v, q, c)
    return p, v, q


def test_stationary_level_board_stays_at_rest_60_s():
    n = 6000
    f = np.tile([0.0, 0.0, G], (n, 1))
    w = np.zeros((n, 3))
    p, v, q = _run_nominal(np.array([1.0, 0, 0, 0]), f, w, np.full(n, 0.01))
    assert np.abs(v).max() < 1e-9 and np.abs(p).max() < 1e-9
    np.testing.assert_array_equal(q, [1.0, 0, 0, 0])


def test_tilted_board_alignment_recovers_roll_pitch_and_stays_at_rest():
    rng = np.random.default_rng(6)
    for _ in range(50):
        roll, pitch, yaw = rng.uniform(-3.0, 3.0), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
        q_true = sd.euler_to_quat(roll, pitch, yaw, np.empty(4))
        f = _dcm(q_true).T @ [0.0, 0.0, G]  # f_b = Cᵀ g ẑ
        b_g = rng.normal(0, 0.02, 3)
        q0, bg0 = sd.alignment(f, b_g)
        rpy = sd.quat_to_euler(q0, np.empty(3))
        np.testing.assert_allclose(rpy, [roll, pitch, 0.0], atol=1e-9)
        np.testing.assert_array_equal(bg0, b_g)
    # the last pose, 60 s at 100 Hz with the gyro bias estimated: still at rest
    n = 6000
    p, v, q = _run_nominal(q0, np.tile(f, (n, 1)), np.tile(b_g, (n, 1)), np.full(n, 0.01), b_g=bg0)
    assert np.abs(v).max() < 1e-9 and np.abs(p).max() < 1e-9


def test_constant_acceleration_along_a_rotated_axis_is_exact():
    """Yawed and tilted board accelerating at a constant nav-frame a: p = ½ a t² exactly
    (the step is exact for a constant a_n), with random Δt."""
    rng = np.random.default_rng(7)
    q0 = sd.euler_to_quat(0.3, -0.2, 2.0, np.empty(4))
    a_n = np.array([0.7, -1.1, 0.4])
    f_b = _dcm(q0).T @ (a_n + [0, 0, G])
    dts = rng.uniform(0.005, 0.015, 500)
    n = len(dts)
    p, v, q = _run_nominal(q0, np.tile(f_b, (n, 1)), np.zeros((n, 3)), dts)
    T = dts.sum()
    np.testing.assert_allclose(v, a_n * T, rtol=1e-12)
    np.testing.assert_allclose(p, 0.5 * a_n * T * T, rtol=1e-11)


# --- error-state model ------------------------------------------------------------------


def _state(rng):
    return dict(
        p=rng.normal(0, 5, 3),
        v=rng.normal(0, 1, 3),
        q=_random_quat(rng),
        b_a=rng.normal(0, 0.1, 3),
        b_g=rng.normal(0, 0.01, 3),
    )


def _step(s, f, w, dt):
    p, v, q, c = np.empty(3), np.empty(3), np.empty(4), np.empty((3, 3))
    sd.nominal_step(s["p"], s["v"], s["q"], f, w, s["b_a"], s["b_g"], dt, G, p, v, q, c)
    return dict(p=p, v=v, q=q, b_a=s["b_a"].copy(), b_g=s["b_g"].copy()), c


def _perturb(s, dx):
    """The true state of nominal s and error δx (the convention, written independently
    of ``inject``): p + δp, v + δv, exp(δθ) ⊗ q, b_a + δb_a, b_g + δb_g."""
    return dict(
        p=s["p"] + dx[0:3],
        v=s["v"] + dx[3:6],
        q=_mul(_q(dx[6:9]), s["q"]),
        b_a=s["b_a"] + dx[9:12],
        b_g=s["b_g"] + dx[12:15],
    )


def _error(true, nom):
    dth = _log(_mul(true["q"], sd.quat_conj(nom["q"], np.empty(4))))
    return np.concatenate(
        [
            true["p"] - nom["p"],
            true["v"] - nom["v"],
            dth,
            true["b_a"] - nom["b_a"],
            true["b_g"] - nom["b_g"],
        ]
    )


@pytest.mark.parametrize("rate_hz", [100.0, 1000.0])
def test_transition_matches_finite_differences_of_the_nominal_step(rate_hz):
    """Each of the 15 error components perturbed by ε (both signs: central differences),
    the nominal propagated with and without it, and the propagated error compared with
    Φ δx. Φ = I + FΔt + F²Δt²/2 leaves out O(Δt³) terms (F³ in the (p, b_g) block, the
    variation of C over the interval), so the off-identity part of each column must match
    to a relative error of order (‖F‖ Δt)²: measured 9.8e-4 at 100 Hz and 9.8e-6 at 1 kHz
    (a hundredth for a tenth of the Δt: the missing terms are the third-order ones)."""
    rng = np.random.default_rng(8)
    dt = 1.0 / rate_hz
    tol = {100.0: 2e-3, 1000.0: 2e-5}[rate_hz]
    worst = 0.0
    for _ in range(10):
        s = _state(rng)
        f = rng.normal(0, 4, 3) + _dcm(s["q"]).T @ [0, 0, G]
        w = rng.normal(0, 2.0, 3)
        nom, c = _step(s, f, w, dt)
        phi = sd.error_transition(c, f, s["b_a"], dt, np.empty((15, 15)))
        for j in range(15):
            eps = 1e-6
            dx = np.zeros(15)
            dx[j] = eps
            up = _error(_step(_perturb(s, dx), f, w, dt)[0], nom)
            down = _error(_step(_perturb(s, -dx), f, w, dt)[0], nom)
            col = (up - down) / (2 * eps)
            off = col - np.eye(15)[j]
            model = phi[:, j] - np.eye(15)[j]
            if np.linalg.norm(model) == 0:
                assert np.linalg.norm(off) < 1e-9  # e.g. δp: only the identity
                continue
            rel = np.linalg.norm(off - model) / np.linalg.norm(model)
            worst = max(worst, rel)
    assert worst < tol, worst


def test_first_order_transition_would_fail_the_same_check():
    """The check above can fail: Φ without the F²Δt²/2 term misses the δp/δθ coupling."""
    rng = np.random.default_rng(9)
    dt = 0.01
    s = _state(rng)
    f = _dcm(s["q"]).T @ [0, 0, G] + [2.0, 0, 0]
    w = np.array([0.5, -1.0, 0.3])
    nom, c = _step(s, f, w, dt)
    phi = sd.error_transition(c, f, s["b_a"], dt, np.empty((15, 15)))
    eps = 1e-6
    dx = np.zeros(15)
    dx[6] = eps
    col = (_error(_step(_perturb(s, dx), f, w, dt)[0], nom) - _error(nom, nom)) / eps
    np.testing.assert_allclose(col[0:3], phi[0:3, 6], rtol=1e-3)
    assert np.abs(phi[0:3, 6]).max() > 1e-4  # the Δt² term is there and it matters


def test_injection_inverts_the_error_convention():
    rng = np.random.default_rng(10)
    for _ in range(20):
        s = _state(rng)
        dx = rng.normal(0, 1e-2, 15)
        p, v, q, b_a, b_g = (s[k].copy() for k in ("p", "v", "q", "b_a", "b_g"))
        sd.inject(p, v, q, b_a, b_g, dx)
        got = _error(dict(p=p, v=v, q=q, b_a=b_a, b_g=b_g), s)
        np.testing.assert_allclose(got, dx, atol=1e-15, rtol=1e-12)
        assert abs(np.linalg.norm(q) - 1) < 1e-15


def test_process_noise_is_g_q_gt_dt_and_rotates_unequal_densities():
    rng = np.random.default_rng(11)
    c = _dcm(_random_quat(rng))
    dt = 0.004
    na2, ng2 = np.array([1e-4, 4e-4, 9e-4]), np.array([1e-6, 2e-6, 5e-6])
    ka2, kg2 = np.array([1e-8, 2e-8, 3e-8]), np.array([1e-10, 1e-10, 4e-10])
    Q = sd.process_noise(c, dt, na2, ng2, ka2, kg2, np.empty((15, 15)))
    Gm = sd.noise_input(c, np.empty((15, 12)))
    expect = Gm @ np.diag(np.concatenate([na2, ng2, ka2, kg2])) @ Gm.T * dt
    np.testing.assert_allclose(Q, expect, rtol=1e-13, atol=1e-30)
    np.testing.assert_allclose(Q[3:6, 3:6], c @ np.diag(na2) @ c.T * dt, rtol=1e-13)
    assert not np.allclose(Q[3:6, 3:6], np.diag(na2) * dt)  # the rotation matters here
    np.testing.assert_array_equal(Q, Q.T)
    assert np.linalg.eigvalsh(Q).min() >= -1e-20
    assert np.all(Q[0:3] == 0)  # first order: no direct position noise


def test_zupt_and_zaru_innovations_equal_h_times_the_true_error():
    rng = np.random.default_rng(12)
    v = rng.normal(0, 0.1, 3)  # nominal velocity; true velocity is 0
    b_g = rng.normal(0, 0.01, 3)  # nominal gyro bias
    b_g_true = b_g + rng.normal(0, 1e-3, 3)
    w = b_g_true.copy()  # at rest the gyro reads its bias: ω = ω_true + b_g_true
    dx = rng.normal(0, 1, 15)
    dx[3:6] = -v  # δv = v_true − v
    dx[12:15] = b_g_true - b_g  # δb_g
    H, y = np.empty((3, 15)), np.empty(3)
    sd.zupt_measurement(v, H, y)
    np.testing.assert_allclose(H @ dx, y, atol=1e-17)
    assert np.count_nonzero(H) == 3
    sd.zaru_measurement(w, b_g, H, y)
    np.testing.assert_allclose(H @ dx, y, atol=1e-17)
    assert np.count_nonzero(H) == 3


# --- numba --------------------------------------------------------------------------------


def test_per_sample_functions_compile_with_numba_and_match():
    import numba  # noqa: F401  in the test extra: a missing numba fails here, not skips

    from imu_tui.jit import compiled

    def everything(q, p2, phi, w, w_prev, b_g, f, b_a, v, p, dx, dens, dt, out):
        o = 0
        r = np.empty(4)
        for x in (
            sd.quat_mul(q, p2, r),
            sd.quat_conj(q, np.empty(4)),
            sd.quat_normalize(p2, np.empty(4)),
            sd.quat_exp(phi, np.empty(4)),
            sd.euler_to_quat(phi[0], phi[1], phi[2], np.empty(4)),
            sd.attitude_step(q, w, b_g, dt, np.empty(4)),
            sd.rotate_body(q, phi, np.empty(4)),
        ):
            for i in range(4):
                out[o] = x[i]
                o += 1
        for x in (
            sd.quat_log(q, np.empty(3)),
            sd.quat_to_euler(q, np.empty(3)),
            sd.rotation_vector(w, b_g, dt, np.empty(3)),
            sd.coning_rotation_vector(w, w_prev, b_g, dt, 0.9 * dt, np.empty(3)),
        ):
            for i in range(3):
                out[o] = x[i]
                o += 1
        c = sd.quat_to_dcm(q, np.empty((3, 3)))
        for i in range(3):
            for j in range(3):
                out[o] = c[i, j]
                o += 1
        pn, vn, qn, cm = np.empty(3), np.empty(3), np.empty(4), np.empty((3, 3))
        sd.nominal_step(p, v, q, f, w, b_a, b_g, dt, 9.80665, pn, vn, qn, cm)
        sd.nominal_step_phi(pn, vn, qn, f, phi, b_a, dt, 9.80665, pn, vn, qn, cm)
        big = (
            sd.error_transition(cm, f, b_a, dt, np.empty((15, 15))),
            sd.process_noise(cm, dt, dens[0], dens[1], dens[2], dens[3], np.empty((15, 15))),
        )
        gm = sd.noise_input(cm, np.empty((15, 12)))
        for m in big:
            for i in range(15):
                for j in range(15):
                    out[o] = m[i, j]
                    o += 1
        for i in range(15):
            for j in range(12):
                out[o] = gm[i, j]
                o += 1
        sd.inject(pn, vn, qn, b_a, b_g, dx)
        h, y = np.empty((3, 15)), np.empty(3)
        for k in range(2):
            if k == 0:
                sd.zupt_measurement(vn, h, y)
            else:
                sd.zaru_measurement(w, b_g, h, y)
            for i in range(3):
                out[o] = y[i]
                o += 1
                for j in range(15):
                    out[o] = h[i, j]
                    o += 1
        for x in (pn, vn, qn, b_a, b_g):
            for i in range(x.shape[0]):
                out[o] = x[i]
                o += 1
        return o

    rng = np.random.default_rng(13)
    args = [
        _random_quat(rng),
        rng.standard_normal(4),
        rng.normal(0, 0.5, 3),
        rng.normal(0, 2, 3),
        rng.normal(0, 2, 3),
        rng.normal(0, 0.01, 3),
        rng.normal(0, 5, 3) + [0, 0, G],
        rng.normal(0, 0.1, 3),
        rng.normal(0, 1, 3),
        rng.normal(0, 5, 3),
        rng.normal(0, 1e-2, 15),
        np.abs(rng.normal(0, 1e-3, (4, 3))),
        0.01,
    ]
    plain_out = np.full(1000, np.nan)
    fast_out = np.full(1000, np.nan)
    n_plain = everything(*[a.copy() if isinstance(a, np.ndarray) else a for a in args], plain_out)
    fast = compiled(everything, sd.PER_SAMPLE)  # how the filter loop compiles its helpers
    assert fast is not everything
    n_fast = fast(*[a.copy() if isinstance(a, np.ndarray) else a for a in args], fast_out)
    assert n_plain == n_fast > 700
    np.testing.assert_allclose(fast_out[:n_fast], plain_out[:n_plain], rtol=1e-12, atol=1e-15)


def test_rotation_angles_is_attitude_step_repeated_bit_for_bit():
    """The turn check's loop (compiled, and as plain Python) gives exactly the angles and
    final q of ``attitude_step`` applied sample by sample: it is the same arithmetic
    with its scratch vectors hoisted out of the loop."""
    from imu_tui.jit import compiled

    rng = np.random.default_rng(11)
    n = 500
    dt = np.full(n, 0.01)
    dt[rng.random(n) < 0.05] = 0.0
    w = rng.normal(0.0, 2.0, (n, 3))
    w[::7] *= 1e-4  # rotations below SMALL_ANGLE take the series branch
    b = np.array([0.02, -0.01, 0.005])
    q_ref = np.array([1.0, 0.0, 0.0, 0.0])
    a_ref = np.empty(n)
    for k in range(n):
        sd.attitude_step(q_ref, w[k], b, dt[k], q_ref)
        a_ref[k] = 2.0 * math.acos(min(abs(q_ref[0]), 1.0))
    fast = compiled(sd.rotation_angles, sd.PER_SAMPLE)
    for loop in (sd.rotation_angles, fast):
        q = np.array([1.0, 0.0, 0.0, 0.0])
        a = np.empty(n)
        loop(dt, w, b, q, a)
        assert a.max() > 0.5  # the board really turns
        np.testing.assert_array_equal(a, a_ref)
        np.testing.assert_array_equal(q, q_ref)


def test_rotation_angles_scan_equals_the_sequential_loop_across_chunks():
    """The uncompiled turn check's prefix product gives the sequential attitude's angles
    and final q to rounding, chunk after chunk (q carried), with gaps (Δt = 0) and
    several full turns."""
    rng = np.random.default_rng(5)
    b = np.array([0.01, -0.02, 0.03])
    q_seq = np.array([0.9, 0.1, -0.3, 0.2])
    q_seq /= np.linalg.norm(q_seq)
    q_scan = q_seq.copy()
    for n in (1, 2, 7, 1000, 4096):
        dt = np.full(n, 0.01)
        dt[rng.random(n) < 0.02] = 0.0
        w = rng.normal(0.0, 3.0, (n, 3))
        a_seq, a_scan = np.empty(n), np.empty(n)
        sd.rotation_angles(dt, w, b, q_seq, a_seq)
        sd.rotation_angles_scan(dt, w, b, q_scan, a_scan)
        assert a_seq.max() > 0.1 or n < 10  # the board really turns
        np.testing.assert_allclose(a_scan, a_seq, rtol=0, atol=1e-11)
        np.testing.assert_allclose(q_scan, q_seq, rtol=0, atol=1e-11)


def test_the_turn_warning_is_the_same_on_both_installs():
    """--batch of the turntable recording with a sensor-frame model warns about the
    turn with the same figures compiled and uncompiled (the scan path); the bench
    recording, which does not turn, gives no such warning."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    rec = Path(__file__).resolve().parents[1] / "recordings"
    out = {}
    for plain in ("0", "1"):
        env = {**os.environ, "IMU_TUI_NO_NUMBA": plain}
        for name in ("turntable", "bench"):
            proc = subprocess.run(
                [sys.executable, "-m", "imu_tui", "--batch", str(rec / f"{name}.csv"), "--json"],
                capture_output=True,
                env=env,
                timeout=300,
            )
            assert proc.returncode == 0, proc.stderr
            warn = json.loads(proc.stdout)["warnings"]
            out[plain, name] = [w for w in warn if "board turned" in w]
    assert out["0", "turntable"] == out["1", "turntable"]
    assert len(out["0", "turntable"]) == 1 and "use --model ins" in out["0", "turntable"][0]
    assert out["0", "bench"] == out["1", "bench"] == []
