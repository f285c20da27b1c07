"""Fading policies, C0 estimators, guards, models, observability and bad input."""

import numpy as np
import pytest

from imu_tui.estimation import (
    FilterConfig,
    ModelError,
    ModelSpec,
    check_observable,
    init_state,
    matrices,
    step,
    unobservable_directions,
)
from imu_tui.estimation.policies import C0Spec

ONE = np.ones((1, 1))


def run(cfg, ys, Phi, G, Q, H, R, x0=None, P0=None):
    n, m = Phi.shape[0], H.shape[0]
    state = init_state(np.zeros(n) if x0 is None else x0, np.eye(n) if P0 is None else P0, m, cfg)
    diags = []
    for y in ys:
        state, d = step(state, y, Phi, G, Q, H, R, cfg)
        diags.append(d)
    return state, diags


def jumpy(rng, steps, m):
    ys = np.cumsum(rng.normal(size=(steps, m)), axis=0)
    ys[steps // 2 :] += 8.0
    return ys


def test_m1_algorithms_1_and_2_give_identical_lambda():
    rng = np.random.default_rng(10)
    Phi = np.array([[1.0, 0.1], [0.0, 0.95]])
    G, Q, H, R = np.eye(2), 0.01 * np.eye(2), np.array([[1.0, 0.5]]), 0.2 * ONE
    ys = jumpy(rng, 200, 1)
    _, d1 = run(FilterConfig("afkf1"), ys, Phi, G, Q, H, R)
    _, d2 = run(FilterConfig("afkf2"), ys, Phi, G, Q, H, R)
    l1, l2 = np.array([d.lam for d in d1]), np.array([d.lam for d in d2])
    assert l1.max() > 2.0
    np.testing.assert_array_equal(l1, l2)


def test_m2_algorithms_differ():
    rng = np.random.default_rng(11)
    Phi = np.array([[1.0, 0.1, 0.0], [0.0, 0.9, 0.2], [0.0, 0.0, 1.0]])
    G, Q = np.eye(3), np.diag([0.01, 0.05, 0.001])
    H, R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 3.0]]), np.diag([0.1, 1.0])
    ys = jumpy(rng, 200, 2)
    _, d1 = run(FilterConfig("afkf1"), ys, Phi, G, Q, H, R)
    _, d2 = run(FilterConfig("afkf2"), ys, Phi, G, Q, H, R)
    l1, l2 = np.array([d.lam for d in d1]), np.array([d.lam for d in d2])
    assert l1.max() > 1.0 and l2.max() > 1.0
    assert np.max(np.abs(l1 - l2)) > 0.1


def test_m2_singular_M_does_not_crash_algorithm_1():
    """P0 = diag(1, 0), Q = 0 on state 2 ⇒ M = H Φ P Φᵀ Hᵀ is singular at step 1."""
    rng = np.random.default_rng(12)
    Phi, G, Q = np.eye(2), np.eye(2), np.diag([0.1, 0.0])
    H, R = np.eye(2), 0.5 * np.eye(2)
    P0 = np.diag([1.0, 0.0])
    state = init_state(np.zeros(2), P0, 2, FilterConfig("afkf1"))
    M = H @ Phi @ P0 @ Phi.T @ H.T
    assert np.linalg.matrix_rank(M) == 1
    ys = jumpy(rng, 30, 2)
    state, diags = run(FilterConfig("afkf1"), ys, Phi, G, Q, H, R, P0=P0)
    assert all(np.isfinite(d.lam) and d.lam >= 1.0 for d in diags)
    assert np.all(np.isfinite(state.P))


def test_lambda_cap_and_warmup():
    rng = np.random.default_rng(13)
    ys = jumpy(rng, 80, 1)
    Z = np.zeros((1, 1))
    _, free = run(FilterConfig("afkf2"), ys, ONE, ONE, Z, ONE, ONE)
    assert max(d.lam for d in free) > 20
    _, capped = run(FilterConfig("afkf2", lambda_max=5.0), ys, ONE, ONE, Z, ONE, ONE)
    assert max(d.lam for d in capped) == 5.0
    _, warm = run(FilterConfig("afkf2", warmup=45), ys, ONE, ONE, Z, ONE, ONE)
    assert all(d.lam == 1.0 for d in warm[:45]) and max(d.lam for d in warm[45:]) > 1.0
    _, ff = run(FilterConfig("ffkf", fading=9.0, lambda_max=3.0), ys, ONE, ONE, Z, ONE, ONE)
    assert all(d.lam == 3.0 for d in ff)


def test_trace_M_guard_holds_the_previous_lambda():
    """P = 0 and Q = 0 ⇒ M = 0: λ is held at λ(k−1) (1 at start), no division by 0."""
    Z = np.zeros((1, 1))
    _, diags = run(FilterConfig("afkf1"), [[5.0], [9.0]], ONE, ONE, Z, ONE, ONE, P0=Z)
    assert [d.lam for d in diags] == [1.0, 1.0]
    assert all(np.isfinite(d.x).all() for d in diags)


def test_c0_estimators_against_direct_formulas():
    """C0 read back through N = C0 − GQGᵀ − βR and λ = N/M with M = 1 fixed."""
    rng = np.random.default_rng(14)
    zs = rng.normal(size=40)
    Z = np.zeros((1, 1))

    def c0_sequence(c0):
        # Φ = 1, P kept at 1 by resetting, x = 0: z = y, M = 1, N = C0 − 0 − 1·R(=tiny)
        cfg = FilterConfig("afkf2", c0=c0, lambda_max=np.inf)
        state = init_state(np.zeros(1), ONE, 1, cfg)
        out = []
        for z in zs:
            state = state.__class__(**{**state.__dict__, "x": np.zeros(1), "P": ONE.copy()})
            state, d = step(state, [z], ONE, ONE, Z, ONE, 1e-300 * ONE, cfg)
            out.append(d.lam)  # = max(1, C0)
        return np.array(out)

    lam_forget = c0_sequence("forget:0.8")
    k = np.arange(len(zs))
    for i in range(len(zs)):
        w = 0.8 ** (i - k[: i + 1])
        want = max(1.0, np.sum(w * zs[: i + 1] ** 2) / np.sum(w))
        assert lam_forget[i] == pytest.approx(want, rel=1e-12)
    lam_window = c0_sequence("window:6")
    for i in range(len(zs)):
        want = max(1.0, np.mean(zs[max(0, i - 5) : i + 1] ** 2))
        assert lam_window[i] == pytest.approx(want, rel=1e-12)
    lam_thesis = c0_sequence("thesis")
    D1 = D2 = 0.0
    lam_prev = 1.0
    for i in range(len(zs)):
        D1, D2 = D1 / lam_prev + zs[i] ** 2, D2 / lam_prev + 1.0
        lam_prev = max(1.0, D1 / D2)
        assert lam_thesis[i] == pytest.approx(lam_prev, rel=1e-12)
    lam_hybrid = c0_sequence("hybrid:0.5")
    D1 = D2 = 0.0
    lam_prev = 1.0
    for i in range(len(zs)):
        d = max(lam_prev, 2.0)
        D1, D2 = D1 / d + zs[i] ** 2, D2 / d + 1.0
        lam_prev = max(1.0, D1 / D2)
        assert lam_hybrid[i] == pytest.approx(lam_prev, rel=1e-12)


def test_models_built_from_dt_with_model_error():
    spec = ModelSpec("velocity", q=2.0, r=1e-3, error=ModelError(phi=0.9, q=1e-4, r=10))
    m = matrices(spec, 0.02)
    assert m.Phi[0, 0] == 0.9 and m.G[0, 0] == 0.02
    assert m.Q[0, 0] == pytest.approx(2e-4) and m.R[0, 0] == pytest.approx(1e-2)
    j = matrices(ModelSpec("joint", n_axes=3, q=1.0, r=1e-4), 0.01)
    assert j.Phi.shape == (3, 3) and np.allclose(j.G, 0.01 * np.eye(3))
    assert np.allclose(j.H, np.eye(3)) and np.allclose(j.R, 1e-4 * np.eye(3))
    with pytest.raises(ValueError, match="^dt:"):
        matrices(spec, 0.0)


def test_model_error_parse():
    e = ModelError.parse("phi=0.9, q=1e-4,r=10,bias=0.05")
    assert e == ModelError(phi=0.9, q=1e-4, r=10.0, bias_mps2=0.05)
    assert ModelError.parse("") == ModelError() and ModelError.parse(None).is_identity
    for text, word in [
        ("phi=abc", "phi"),
        ("foo=1", "foo"),
        ("phi", "key=value"),
        ("q=-1", "q"),
        ("r=0", "r"),
        ("phi=0", "phi"),
        ("q=1,q=2", "twice"),
        ("phi=nan", "phi"),
    ]:
        with pytest.raises(ValueError, match=word):
            ModelError.parse(text)


def test_observability_refuses_fading_on_an_unobservable_model():
    """x = [p, v] with only v measured: p is unobservable; kf is fine, fading refused."""
    dt = 0.01
    Phi = np.array([[1.0, dt], [0.0, 1.0]])
    H = np.array([[0.0, 1.0]])
    null = unobservable_directions(Phi, H)
    assert null.shape == (2, 1) and abs(null[0, 0]) == pytest.approx(1.0)
    check_observable(Phi, H, "kf")  # λ = 1: nothing to refuse
    with pytest.raises(ValueError, match=r"afkf1.*not observable.*without bound"):
        check_observable(Phi, H, "afkf1", "position-velocity")
    check_observable(Phi, np.array([[1.0, 0.0]]), "afkf1")  # p measured: observable
    # and why: with λ > 1 the unobserved covariance grows without bound
    cfg = FilterConfig("ffkf", fading=1.5)
    state = init_state(np.zeros(2), np.eye(2), 1, cfg)
    G, Q, R = np.eye(2), 1e-6 * np.eye(2), 0.1 * ONE
    for _ in range(200):
        state, _ = step(state, [0.0], Phi, G, Q, H, R, cfg)
    assert state.P[0, 0] > 1e30


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"policy": "ukf"}, "policy"),
        ({"policy": "ffkf", "fading": 0.9}, "fading"),
        ({"lambda_max": 0.5}, "lambda_max"),
        ({"lambda_max": float("nan")}, "lambda_max"),
        ({"warmup": -1}, "warmup"),
        ({"warmup": 1.5}, "warmup"),
        ({"beta": 0.5}, "beta"),
        ({"c0": "forget:1.5"}, "c0"),
        ({"c0": "hybrid:x"}, "c0"),
        ({"c0": "window:0"}, "c0"),
        ({"c0": "median"}, "c0"),
        ({"c0": "thesis:3"}, "c0"),
    ],
)
def test_filter_config_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=rf"^{word}:"):
        FilterConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"name": "pv"}, "model"),
        ({"q": -1.0}, "q"),
        ({"r": 0.0}, "r"),
        ({"r": -1e-4}, "r"),
        ({"p0": -1.0}, "p0"),
        ({"n_axes": 4}, "n_axes"),
        ({"name": "joint", "n_axes": 1}, "n_axes"),
        ({"qa": -1.0}, "qa"),
    ],
)
def test_model_spec_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=rf"^{word}:"):
        ModelSpec(**kwargs)


def test_parse_list_and_labels():
    fs = FilterConfig.parse_list("kf, afkf1,ffkf", fading=1.5, c0="window:9", warmup=2)
    assert [f.label for f in fs] == ["kf", "afkf1", "ffkf"]
    assert fs[2].fading == 1.5 and fs[1].c0_spec == C0Spec("window", window=9)
    assert FilterConfig("afkf2", name="mine").label == "mine"
    with pytest.raises(ValueError, match="filter: unknown filter 'ekf'"):
        FilterConfig.parse_list("kf,ekf")
    with pytest.raises(ValueError, match="twice"):
        FilterConfig.parse_list("kf,kf")
    with pytest.raises(ValueError, match="filter"):
        FilterConfig.parse_list(" , ")


def test_step_refuses_wrong_shapes_and_negative_variances():
    cfg = FilterConfig("kf")
    state = init_state(np.zeros(2), np.eye(2), 1, cfg)
    Phi, G, Q, H, R = np.eye(2), np.eye(2), np.eye(2), np.array([[1.0, 0.0]]), ONE
    step(state, [1.0], Phi, G, Q, H, R, cfg)  # fine
    bad = [
        ({"Phi": np.eye(3)}, "Phi"),
        ({"G": np.ones((3, 2))}, "G"),
        ({"Q": np.eye(3)}, "Q"),
        ({"H": np.ones((2, 2))}, "H"),
        ({"R": np.eye(2)}, "R"),
        ({"y": [1.0, 2.0]}, "y"),
        ({"Q": -np.eye(2)}, "Q"),
        ({"R": -ONE}, "R"),
        ({"B": np.ones((2, 1))}, "B, u"),
        ({"B": np.ones((3, 1)), "u": [1.0]}, "B"),
    ]
    for change, word in bad:
        args = {"y": [1.0], "Phi": Phi, "G": G, "Q": Q, "H": H, "R": R} | change
        with pytest.raises(ValueError, match=f"^{word}:"):
            step(state, config=cfg, **args)


def test_numbers_are_stored_as_floats():
    """Integers given by a caller become floats (one compiled kernel specialisation)."""
    spec = ModelSpec(q=1, r=1, p0=2)
    assert all(type(v) is float for v in (spec.q, spec.r, spec.p0))
    cfg = FilterConfig("ffkf", fading=2, lambda_max=10, beta=1)
    assert all(type(v) is float for v in (cfg.fading, cfg.lambda_max, cfg.beta))
