"""Per-axis q, r, p0: the joint model stops being isotropic and Xia's algorithms 1 and 2
give different λ (algorithms.md section 1), checked against a slow numpy reference,
FilterPy, and through the command line."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec

ROOT = Path(__file__).resolve().parents[1]


def numpy_reference(policy, q, r, p0, dt, y):
    """The step of algorithms.md section 1 for Φ = I, G = Δt I, Q = diag(q), H = I,
    R = diag(r), written with numpy (pinv, solve), thesis C0, no guards needed here."""
    m = len(q)
    x, P = np.zeros(m), np.diag(p0).astype(float)
    Q, R = np.diag(q), np.diag(r)
    D1, D2, lam_prev = np.zeros((m, m)), 0.0, 1.0
    lams, xs = [], []
    for k in range(len(dt)):
        G = dt[k] * np.eye(m)
        z = y[k] - x
        D1 = D1 / lam_prev + np.outer(z, z)
        D2 = D2 / lam_prev + 1.0
        C0 = D1 / D2
        M = P.copy()
        N = C0 - G @ Q @ G.T - R
        if policy == "afkf1":
            lam = max(1.0, np.trace(N @ np.linalg.pinv(M, hermitian=True)) / m)
        else:
            lam = max(1.0, np.trace(N) / np.trace(M))
        Pp = lam * P + G @ Q @ G.T
        K = np.linalg.solve(Pp + R, Pp).T
        x = x + K @ z
        IKH = np.eye(m) - K
        P = IKH @ Pp @ IKH.T + K @ R @ K.T
        P = (P + P.T) / 2
        lam_prev = lam
        lams.append(lam)
        xs.append(x.copy())
    return np.array(lams), np.array(xs)


def data(seed=3, n=600):
    rng = np.random.default_rng(seed)
    dt = rng.uniform(0.008, 0.012, n)
    v = np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0)
    v[n // 2 :, 1] += 1.5  # a jump on y the model does not expect
    y = v + rng.normal(size=(n, 3)) * np.sqrt([1e-4, 1e-2, 1e-3])
    return dt, y


Q3, R3, P03 = (1.0, 0.5, 2.0), (1e-4, 1e-2, 1e-3), (1.0, 0.3, 0.1)


@pytest.mark.parametrize("policy", ["afkf1", "afkf2"])
def test_per_axis_joint_matches_the_numpy_reference(policy):
    dt, y = data()
    spec = ModelSpec("joint", n_axes=3, q=Q3, r=R3, p0=P03)
    bank = FilterBank(spec, [FilterConfig(policy)])
    assert bank._path == "model"  # not isotropic: the general loop
    out = bank.process(dt, y)[policy]
    lam, x = numpy_reference(policy, Q3, R3, P03, dt, y)
    np.testing.assert_allclose(out.lam[:, 0], lam, rtol=1e-9)
    np.testing.assert_allclose(out.x, x, rtol=1e-9, atol=1e-12)
    assert lam.max() > 2.0  # the jump really drives λ


def test_algorithms_1_and_2_differ_on_a_per_axis_joint_model():
    dt, y = data()
    spec = ModelSpec("joint", n_axes=3, q=Q3, r=R3, p0=P03)
    out = FilterBank(spec, FilterConfig.parse_list("afkf1,afkf2")).process(dt, y)
    l1, l2 = out["afkf1"].lam[:, 0], out["afkf2"].lam[:, 0]
    assert np.mean(np.abs(l1 - l2) > 1e-6 * np.maximum(l1, l2)) > 0.2


def test_isotropic_joint_keeps_the_fast_path_where_the_algorithms_agree():
    dt, y = data()
    spec = ModelSpec("joint", n_axes=3, q=(1.0, 1.0, 1.0), r=1e-3)
    assert spec.q == 1.0 and spec.isotropic  # equal values collapse to one
    bank = FilterBank(spec, FilterConfig.parse_list("afkf1,afkf2"))
    assert bank._path == "velocity"
    out = bank.process(dt, y)
    np.testing.assert_array_equal(out["afkf1"].lam, out["afkf2"].lam)


def test_singular_M_does_not_break_algorithm_1():
    """z has no process noise and P0 = 0: M = H Φ P Φᵀ Hᵀ is singular (rank 2) on
    every step; algorithm 1 uses the pseudo-inverse and stays finite."""
    dt, y = data()
    spec = ModelSpec("joint", n_axes=3, q=(1.0, 0.5, 0.0), r=R3, p0=(1.0, 0.3, 0.0))
    out = FilterBank(spec, FilterConfig.parse_list("afkf1,afkf2")).process(dt, y)
    lam, _ = numpy_reference("afkf1", (1.0, 0.5, 0.0), R3, (1.0, 0.3, 0.0), dt, y)
    np.testing.assert_allclose(out["afkf1"].lam[:, 0], lam, rtol=1e-8)
    assert np.all(np.isfinite(out["afkf1"].x))
    assert not np.allclose(out["afkf1"].lam, out["afkf2"].lam)


def test_per_axis_kf_matches_filterpy():
    dt, y = data()
    spec = ModelSpec("joint", n_axes=3, q=Q3, r=R3, p0=P03)
    out = FilterBank(spec, [FilterConfig("kf")]).process(dt, y)["kf"]
    kf = KalmanFilter(dim_x=3, dim_z=3)
    kf.x, kf.P, kf.H, kf.R, kf.F = np.zeros((3, 1)), np.diag(P03), np.eye(3), np.diag(R3), np.eye(3)
    for k in range(len(dt)):
        kf.Q = dt[k] ** 2 * np.diag(Q3)
        kf.predict()
        kf.update(y[k][:, None])
        np.testing.assert_allclose(out.x[k], kf.x[:, 0], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"name": "joint", "n_axes": 3, "r": (1e-4, 1e-2)}, "one per filtered axis"),
        ({"name": "zupt", "n_axes": 2, "r": (1e-4, 1e-2)}, "one value for every axis"),
        ({"name": "velocity", "n_axes": 2, "q": (1.0, -1.0)}, "finite and >= 0"),
    ],
)
def test_bad_per_axis_values_are_refused(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ModelSpec(**kwargs)


def test_velocity_model_takes_per_axis_values_axis_by_axis():
    dt, y = data()
    spec = ModelSpec("velocity", n_axes=3, q=Q3, r=R3, p0=P03)
    out = FilterBank(spec, FilterConfig.parse_list("kf,afkf1")).process(dt, y)
    for a in range(3):
        one = ModelSpec("velocity", n_axes=1, q=Q3[a], r=R3[a], p0=P03[a])
        ref = FilterBank(one, FilterConfig.parse_list("kf,afkf1")).process(dt, y[:, a : a + 1])
        for f in ("kf", "afkf1"):
            np.testing.assert_array_equal(out[f].x[:, a], ref[f].x[:, 0])
            np.testing.assert_array_equal(out[f].lam[:, a], ref[f].lam[:, 0])


def test_cli_per_axis_r_gives_different_lambdas(tmp_path):
    out = tmp_path / "est.csv"
    cmd = [
        sys.executable, "-m", "imu_tui", "--batch", str(ROOT / "recordings" / "white-accel.csv"),
        "--model", "joint", "--axes", "x,y,z", "--r", "1e-4,1e-2,1e-3",
        "--filter", "afkf1,afkf2", "--model-error", "q=1e-4", "--out", str(out), "-q",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    l1 = np.array([float(r["lambda_afkf1"]) for r in rows])
    l2 = np.array([float(r["lambda_afkf2"]) for r in rows])
    ok = np.isfinite(l1) & np.isfinite(l2)
    assert ok.sum() > 1000
    assert np.mean(np.abs(l1[ok] - l2[ok]) > 1e-6 * l1[ok]) > 0.2


def test_cli_refuses_a_per_axis_list_of_the_wrong_length(tmp_path):
    cmd = [
        sys.executable, "-m", "imu_tui", "--batch", str(ROOT / "recordings" / "bench.csv"),
        "--model", "joint", "--axes", "x,y", "--r", "1e-4,1e-2,1e-3",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "one per filtered axis (2)" in proc.stderr
