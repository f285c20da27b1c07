"""Closed forms and known cases (algorithms.md section 4)."""

import math

import numpy as np
import pytest

from imu_tui.estimation import FilterConfig, init_state, step

ONE = np.ones((1, 1))
ZERO = np.zeros((1, 1))


def test_scalar_steady_state_golden_ratio():
    """Φ = H = Q = R = 1: P⁻∞ = (1+√5)/2, K∞ = P⁻∞/(P⁻∞+1) = 0.618…"""
    rng = np.random.default_rng(1)
    cfg = FilterConfig("kf")
    state = init_state(np.zeros(1), 10.0 * ONE, 1, cfg)
    for _ in range(60):
        state, diag = step(state, rng.normal(size=1), ONE, ONE, ONE, ONE, ONE, cfg)
    golden = (1 + math.sqrt(5)) / 2
    p_prior = diag.S[0, 0] - 1.0  # S = P⁻ + R
    assert p_prior == pytest.approx(golden, abs=1e-12)
    assert diag.K[0, 0] == pytest.approx(golden - 1, abs=1e-12)
    assert diag.K[0, 0] == pytest.approx(0.618, abs=5e-4)


@pytest.mark.parametrize("c", [1.05, 1.5, 2.0, 4.0])
def test_fixed_fading_on_a_constant_gain(c):
    """Q = 0, Φ = H = 1: P⁻ = cP, P = P⁻R/(P⁻+R) ⇒ K∞ = (c − 1)/c."""
    rng = np.random.default_rng(2)
    cfg = FilterConfig("ffkf", fading=c)
    state = init_state(np.zeros(1), ONE, 1, cfg)
    for _ in range(2000):
        state, diag = step(state, 3.0 + rng.normal(size=1), ONE, ONE, ZERO, ONE, ONE, cfg)
    assert diag.K[0, 0] == pytest.approx((c - 1) / c, rel=1e-9)


def test_plain_kf_on_a_constant_gain_is_one_over_k_plus_one():
    cfg = FilterConfig("kf")
    state = init_state(np.zeros(1), ONE, 1, cfg)
    for k in range(1, 30):
        state, diag = step(state, np.array([1.0]), ONE, ONE, ZERO, ONE, ONE, cfg)
        assert diag.K[0, 0] == pytest.approx(1.0 / (k + 1), rel=1e-12)


def simon_final_errors(cfg: FilterConfig, runs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Simon ex. 5.3: the filter assumes a constant, the truth ramps +10 per step.

    Φ = H = 1, Q = 0, R = 1, P0 = 1, x0 = 0; y = x + N(0, 1); 51 steps.
    Returns the final errors (truth − estimate) and final λ of each run.
    """
    rng = np.random.default_rng(seed)
    errors, lams = np.empty(runs), np.empty(runs)
    for r in range(runs):
        state = init_state(np.zeros(1), ONE, 1, cfg)
        truth = 0.0
        for _ in range(51):
            truth += 10.0
            y = np.array([truth + rng.normal()])
            state, diag = step(state, y, ONE, ONE, ZERO, ONE, ONE, cfg)
        errors[r] = truth - state.x[0]
        lams[r] = diag.lam
    return errors, lams


def test_simon_kf_diverges_to_255():
    errors, _ = simon_final_errors(FilterConfig("kf"), runs=200, seed=53)
    # gain 1/(k+1): the estimate is the mean of 0, y1..yk ⇒ E[error] = 5 k = 255
    assert errors.mean() == pytest.approx(255.0, abs=0.5)


@pytest.mark.parametrize("policy", ["afkf1", "afkf2"])
def test_simon_afkf_tracks_the_ramp(policy):
    errors, lams = simon_final_errors(FilterConfig(policy), runs=200, seed=54)
    assert abs(errors.mean()) < 0.5  # near 0 (a single run's error has sd ≈ 1)
    assert np.median(lams) > 50  # nearly a pass-through: λ ≈ 100


def test_simon_fixed_fading_settles_at_s_over_c_minus_one():
    errors, _ = simon_final_errors(FilterConfig("ffkf", fading=2.0), runs=200, seed=55)
    assert errors.mean() == pytest.approx(10.0, abs=0.5)  # s/(c−1) = 10


def test_kf_nis_is_consistent_on_a_right_model():
    """Data drawn from the model itself: mean NIS over 1000 steps in [0.914, 1.090]."""
    rng = np.random.default_rng(5)
    dt, q, r = 0.01, 1.0, 1e-4
    Phi, G, Q, H, R = ONE, dt * ONE, q * ONE, ONE, r * ONE
    v = rng.normal()
    cfg = FilterConfig("kf")
    state = init_state(np.zeros(1), ONE, 1, cfg)
    nis = []
    for k in range(1100):
        v += dt * rng.normal(scale=math.sqrt(q))
        y = np.array([v + rng.normal(scale=math.sqrt(r))])
        state, diag = step(state, y, Phi, G, Q, H, R, cfg)
        if k >= 100:  # past the initial transient of P0
            nis.append(diag.nis)
    assert 0.914 <= np.mean(nis) <= 1.090
