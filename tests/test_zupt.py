"""The zupt model: matrices (closed form vs Van Loan), FilterPy, all policies, fallbacks."""

import json

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.linalg import expm

from imu_tui.calibration.noisefile import noise_from_allan
from imu_tui.errors import DataError
from imu_tui.estimation import FilterBank, FilterConfig, ModelError, ModelSpec, matrices
from imu_tui.estimation.zupt import DEFAULT_QA, DEFAULT_QB, zupt_matrices

POLICIES = ["kf", "ffkf", "afkf1", "afkf2"]


@pytest.mark.parametrize("dt", [1e-3, 0.01, 0.37])
def test_q_is_the_exact_discretisation_of_the_continuous_model(dt):
    # v' = u - b + w_a, b' = w_b: A = [[0, -1], [0, 0]], Qc = diag(qa, qb); Van Loan (1978)
    qa, qb = 3e-4, 2e-6
    A = np.array([[0.0, -1.0], [0.0, 0.0]])
    Qc = np.diag([qa, qb])
    M = np.block([[-A, Qc], [np.zeros((2, 2)), A.T]]) * dt
    F = expm(M)
    Phi = F[2:, 2:].T
    Q = Phi @ F[:2, 2:]
    mats = matrices(ModelSpec("zupt", n_axes=1, qa=qa, qb=qb), dt)
    np.testing.assert_allclose(mats.Phi, Phi, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(mats.Q, Q, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(mats.B, [[dt], [0.0]])
    np.testing.assert_allclose(mats.H, [[1.0, 0.0]])
    assert np.all(np.linalg.eigvalsh(mats.Q) > 0)


def test_vectorised_matrices_equal_the_scalar_ones():
    from imu_tui.estimation.zupt import zupt_matrices_many

    spec = ModelSpec("zupt", n_axes=2, qa=2e-5, qb=3e-7, r=5e-4, error=ModelError(phi=0.95, q=2))
    dts = np.random.default_rng(0).uniform(1e-3, 0.05, 7)
    many = zupt_matrices_many(spec, dts)
    for i, d in enumerate(dts):
        one = zupt_matrices(spec, d)
        for key in ("Phi", "G", "Q", "H", "R", "B"):
            np.testing.assert_array_equal(getattr(many, key)[i], getattr(one, key), err_msg=key)


def test_defaults_and_model_error_scale_phi_q_r():
    spec = ModelSpec("zupt", n_axes=2, r=1e-4)
    m = zupt_matrices(spec, 0.01)
    assert m.Q[1, 1] == pytest.approx(DEFAULT_QB * 0.01)
    assert m.Q[0, 0] == pytest.approx(DEFAULT_QA * 0.01 + DEFAULT_QB * 1e-6 / 3)
    e = ModelError(phi=0.9, q=1e-2, r=10.0)
    w = zupt_matrices(ModelSpec("zupt", n_axes=2, r=1e-4, error=e), 0.01)
    assert w.Phi[0, 0] == 0.9 and w.Phi[0, 1] == -0.01
    np.testing.assert_allclose(w.Q, 1e-2 * m.Q)
    assert w.R[0, 0] == pytest.approx(1e-3)


def scenario(seed: int, n: int = 400):
    """Acceleration with a bias, rests (has_meas True) and moves, irregular Δt."""
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.008, 0.012, n)
    move = (np.arange(n) // 50) % 2 == 1
    a_true = np.where(move[:, None], np.sin(np.arange(n) / 7.0)[:, None] * [1.0, -0.5], 0.0)
    u = a_true + [0.05, -0.03] + rng.normal(scale=0.01, size=(n, 2))
    return dt, u, ~move


def test_kf_matches_filterpy_with_control_input_and_predict_only_steps():
    dt, u, still = scenario(1)
    spec = ModelSpec("zupt", n_axes=2, r=1e-4, p0=0.5, qa=1e-4, qb=1e-6)
    out = FilterBank(spec, [FilterConfig("kf")]).process(dt, np.zeros_like(u), u=u, has_meas=still)
    for a in range(2):
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.x = np.zeros((2, 1))
        kf.P = 0.5 * np.eye(2)
        for k in range(len(dt)):
            m = matrices(spec, dt[k])
            kf.F, kf.B, kf.Q, kf.H, kf.R = m.Phi, m.B, m.Q, m.H, m.R
            kf.predict(u=np.array([[u[k, a]]]))
            if still[k]:
                kf.update(np.array([[0.0]]))
            assert out["kf"].x[k, a] == pytest.approx(kf.x[0, 0], rel=1e-10, abs=1e-12)
            assert out["kf"].bias[k, a] == pytest.approx(kf.x[1, 0], rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("policy", POLICIES)
def test_every_policy_runs_and_fades_only_on_still_steps(policy):
    dt, u, still = scenario(2)
    spec = ModelSpec("zupt", n_axes=2, r=1e-5, qa=1e-5, qb=1e-8)
    out = FilterBank(spec, [FilterConfig(policy)]).process(
        dt, np.zeros_like(u), u=u, has_meas=still
    )[policy]
    assert np.all(np.isnan(out.lam[~still])) and np.all(np.isfinite(out.lam[still]))
    assert np.all(out.lam[still] >= 1.0)
    assert np.all(np.isfinite(out.x)) and np.all(np.isfinite(out.bias))
    # the bias is learnt from the rests: close to the injected 0.05, -0.03 at their ends
    ends = np.flatnonzero(still[:-1] & ~still[1:])
    # (ffkf's constant fading forgets the bias learnt over earlier rests: looser)
    tol = 0.03 if policy == "ffkf" else 0.005
    np.testing.assert_allclose(out.bias[ends[-1]], [0.05, -0.03], atol=tol)
    # and velocity at the end of each rest is near zero
    assert np.max(np.abs(out.x[ends])) < 0.01


def test_without_still_samples_zupt_is_plain_integration():
    dt, u, _ = scenario(3)
    spec = ModelSpec("zupt", n_axes=2)
    never = np.zeros(len(dt), dtype=bool)
    out = FilterBank(spec, [FilterConfig("kf")]).process(dt, np.zeros_like(u), u=u, has_meas=never)
    np.testing.assert_allclose(out["kf"].x, np.cumsum(u * dt[:, None], axis=0), rtol=1e-12)
    assert np.all(out["kf"].bias == 0.0)


def test_streaming_chunks_give_the_same_numbers():
    dt, u, still = scenario(4)
    spec = ModelSpec("zupt", n_axes=2, qa=1e-5, qb=1e-8)
    filters = [FilterConfig("kf"), FilterConfig("afkf1")]
    whole = FilterBank(spec, filters).process(dt, np.zeros_like(u), u=u, has_meas=still)
    bank = FilterBank(spec, filters)
    parts = [
        bank.process(dt[s], np.zeros_like(u[s]), u=u[s], has_meas=still[s])
        for s in (slice(0, 123), slice(123, 124), slice(124, None))
    ]
    for f in ("kf", "afkf1"):
        np.testing.assert_array_equal(np.vstack([p[f].x for p in parts]), whole[f].x)
        np.testing.assert_array_equal(np.vstack([p[f].bias for p in parts]), whole[f].bias)


def allan_doc(tmp_path, k=(1e-4, 2e-4, 3e-4), n=(1e-3, 2e-3, 5e-3)):
    doc = {"axes": {}}
    for i, a in enumerate("xyz"):
        doc["axes"][a] = {
            "white_noise_density": n[i],
            "bias_instability": 1e-4,
            "tau_bias_instability_s": 10.0,
            "random_walk": k[i],
        }
    path = tmp_path / "allan.json"
    path.write_text(json.dumps(doc))
    return path


def test_noise_from_allan_takes_the_noisiest_filtered_axis(tmp_path):
    path = allan_doc(tmp_path)
    qa, qb, notes = noise_from_allan(path, ("x", "y"))
    assert qa == pytest.approx(2e-3**2) and qb == pytest.approx(2e-4**2) and notes == []
    path = allan_doc(tmp_path, k=(None, None, None))
    qa, qb, notes = noise_from_allan(path, ("x",))
    assert qb == pytest.approx(3e-8 / 10.0) and "bias instability" in notes[0]


@pytest.mark.parametrize(
    "text, word",
    [("{", "JSON"), ("[]", "axes"), ('{"axes": {"x": {}}}', "white_noise_density")],
)
def test_noise_from_allan_refuses_bad_files(tmp_path, text, word):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises((ValueError, DataError), match=word):  # DataError: the file itself
        noise_from_allan(path, ("x",))
    with pytest.raises(DataError, match="not found"):
        noise_from_allan(tmp_path / "missing.json", ("x",))
