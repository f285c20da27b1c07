"""Smoothing the strapdown filter (estimation/ins_smoother.py): the closed-loop error-state
RTS pass against truth and against a numpy reference, chunking, x-io's linear drift
removal, and ``--batch --model ins --smooth [rts|linear]`` through the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest
from test_ins import run, stance_midpoints

from imu_tui.estimation import FilterConfig
from imu_tui.estimation import strapdown as sd
from imu_tui.estimation.ins import RECORD_ALL, RECORD_INJECTIONS, InsBank, InsConfig
from imu_tui.estimation.ins_smoother import (
    RTS_BYTES,
    InsSmoothedRun,
    InsSmoother,
    ins_rts_loop,
    rts_kernel,
)


def recorded_run(method, seconds=60.0, rate=100.0, filters="kf"):
    """The walk through a recording bank: (case, dt, still, bank, outputs, forward outputs)."""
    c, dt, still, plain, fwd = run("walk", seconds=seconds, rate=rate, filters=filters)
    bank = InsBank(InsConfig(), FilterConfig.parse_list(filters))
    bank.record = RECORD_ALL if method == "rts" else RECORD_INJECTIONS
    out = bank.process(dt, c.accel_mps2, c.gyro_radps, still)
    return c, dt, still, bank, out, fwd


def smoothed(method, dt, still, out):
    sm = InsSmoother(method)
    sm.add(dt, still, out)
    return sm.smooth()


def rms(err):
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def strides(p, mids):
    return np.linalg.norm(np.diff(p[mids, :2], axis=0), axis=1)


@pytest.fixture(scope="module")
def walk_rts():
    return recorded_run("rts")


def test_recording_leaves_the_forward_pass_bit_identical(walk_rts):
    _, _, _, _, out, fwd = walk_rts
    for field in ("p", "x", "q", "rpy", "bias", "gyro_bias", "lam", "nis", "gain"):
        np.testing.assert_array_equal(getattr(out["kf"], field), getattr(fwd["kf"], field))
    assert fwd["kf"].recorded is None and out["kf"].recorded.P.shape == (len(out["kf"].p), 120)


def test_rts_lowers_the_errors_keeps_strides_and_never_raises_the_covariance(walk_rts):
    """60 s walk at 100 Hz, calibrated board: position RMS 0.153 → 0.150 m (heading
    drift dominates it), velocity RMS 0.0133 → 0.0067 m/s, worst stride 0.9 % → 0.2 %."""
    c, dt, still, bank, out, _ = walk_rts
    o = out["kf"]
    s = smoothed("rts", dt, still, o)
    k0 = bank.aligned_at
    pt, vt = c.pos_true_m[k0:], c.vel_true_mps[k0:]
    ep_f, ep_s = rms(o.p[k0:] - pt), rms(s["p"][k0:] - pt)
    ev_f, ev_s = rms(o.v[k0:] - vt), rms(s["v"][k0:] - vt)
    assert ep_s < ep_f and ev_s < 0.7 * ev_f, (ep_f, ep_s, ev_f, ev_s)
    mids = [k for k in stance_midpoints(c.vel_true_mps) if k >= k0]
    st = strides(c.pos_true_m, mids)
    walking = st > 0.5
    assert walking.sum() > 20
    rel_f = np.abs(strides(o.p, mids) - st)[walking] / st[walking]
    rel_s = np.abs(strides(s["p"], mids) - st)[walking] / st[walking]
    assert np.max(rel_s) < 0.02 and np.mean(rel_s) < np.mean(rel_f), (rel_f.max(), rel_s.max())
    P = np.array([np.diag(sd.unpack_upper(r, np.zeros((15, 15)))) for r in o.recorded.P[k0:]])
    assert np.all(s["P_diag"][k0:] <= P * (1 + 1e-9))
    moving = ~still[k0:]  # δv while moving: the variance about halves (median ratio 0.48)
    assert np.median(s["P_diag"][k0:, 3:6][moving] / P[:, 3:6][moving]) < 0.6
    assert np.all(np.isnan(s["p"][:k0])) and np.all(np.isfinite(s["p"][k0:]))
    np.testing.assert_allclose(np.linalg.norm(s["q"][k0:], axis=1), 1.0, atol=1e-12)


def reference_backward(rec):
    """The backward pass in matrix form with np.linalg: Φ = I + F Δt + F² Δt²/2 built
    from F, C = P Φᵀ (P⁻)⁻¹, δxˢ_k = C (δxˢ_{k+1} + δx_inj,{k+1}),
    Pˢ_k = P + C (Pˢ_{k+1} − P⁻) Cᵀ."""
    iu = np.triu_indices(15)

    def full(row):
        m = np.zeros((15, 15))
        m[iu] = row
        return m + np.triu(m, 1).T

    N = rec.P.shape[0]
    dxs = np.zeros((N, 15))
    Ps = full(rec.P[-1])
    pd = np.zeros((N, 15))
    pd[-1] = np.diag(Ps)
    for k in range(N - 2, -1, -1):
        C = rec.phi[k + 1, :9].reshape(3, 3)
        a = C @ rec.phi[k + 1, 9:12]
        h = rec.phi[k + 1, 12]
        ax = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        F = np.zeros((15, 15))
        F[0:3, 3:6] = np.eye(3)
        F[3:6, 6:9], F[3:6, 9:12], F[6:9, 12:15] = -ax, -C, -C
        Phi = np.eye(15) + F * h + F @ F * h * h / 2
        P, Pp = full(rec.P[k]), full(rec.P_prior[k + 1])
        G = P @ Phi.T @ np.linalg.inv(Pp)
        dxs[k] = G @ (dxs[k + 1] + rec.dx[k + 1])
        Ps = P + G @ (Ps - Pp) @ G.T
        pd[k] = np.diag(Ps)
    return dxs, pd


def test_backward_loop_equals_the_numpy_reference_compiled_and_plain():
    c, dt, still, bank, out, _ = recorded_run("rts", seconds=8.0, filters="afkf2")
    k0 = bank.aligned_at
    r = out["afkf2"].recorded
    rec = type(r)(dx=r.dx[k0:], P=r.P[k0:], P_prior=r.P_prior[k0:], phi=r.phi[k0:])
    assert np.count_nonzero(np.any(rec.dx != 0, axis=1)) > 100  # updates in the run
    ref_dx, ref_pd = reference_backward(rec)
    assert np.max(np.abs(ref_dx[:, 3:6])) > 1e-3  # the pass does move the velocity
    fast = rts_kernel()
    assert fast is not ins_rts_loop
    for loop in (fast, ins_rts_loop):
        dxs, pd = np.empty_like(rec.dx), np.empty_like(rec.dx)
        loop(rec.P, rec.P_prior, rec.phi, rec.dx, dxs, pd)
        np.testing.assert_allclose(dxs, ref_dx, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(pd, ref_pd, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("method", ["rts", "linear"])
def test_chunking_the_forward_run_changes_nothing(method):
    c, dt, still, bank, whole, _ = recorded_run(method, seconds=20.0, filters="kf,afkf1")
    parts = InsBank(InsConfig(), FilterConfig.parse_list("kf,afkf1"))
    parts.record = bank.record
    sms = {f: InsSmoother(method) for f in ("kf", "afkf1")}
    for s in np.split(np.arange(len(dt)), [3, 40, 41, 700, 1500]):
        out = parts.process(dt[s], c.accel_mps2[s], c.gyro_radps[s], still[s])
        for f, sm in sms.items():
            sm.add(dt[s], still[s], out[f])
    for f, sm in sms.items():
        got, want = sm.smooth(), smoothed(method, dt, still, whole[f])
        assert set(got) == set(want)
        for key in got:
            np.testing.assert_array_equal(got[key], want[key], err_msg=f"{f} {key}")


def test_linear_drift_removal_zeroes_each_stance_start_and_improves_on_none():
    """60 s walk: velocity RMS 0.0133 → 0.0094 m/s, position 0.153 → 0.142 m, worst
    stride 0.9 % → 0.2 %."""
    c, dt, still, bank, out, _ = recorded_run("linear")
    o = out["kf"]
    s = smoothed("linear", dt, still, o)
    k0 = bank.aligned_at
    st, v, vf = still[k0:], s["v"][k0:], o.v[k0:]
    assert np.all(v[st] == 0.0)  # exactly 0 on every still sample, stance starts included
    starts = np.flatnonzero(st[1:] & ~st[:-1]) + 1
    assert len(starts) > 40
    # over each span, forward − smoothed is a ramp in time: 0 before the span, d at its stance
    tau = np.cumsum(dt[k0:])
    dv = o.recorded.dx[k0:, 3:6]
    for e in starts[:10]:
        s0 = e - 1
        while s0 > 0 and not st[s0 - 1]:
            s0 -= 1
        d = vf[e] - dv[e]  # the velocity the forward pass predicted at the stance start
        assert np.linalg.norm(d) > 1e-4
        frac = (tau[s0:e] - tau[s0 - 1]) / (tau[e] - tau[s0 - 1])
        np.testing.assert_allclose(vf[s0:e] - v[s0:e], frac[:, None] * d, rtol=1e-9, atol=1e-15)
    # attitude and biases stay the forward pass's; position is integrated from v
    np.testing.assert_array_equal(s["q"], o.q)
    np.testing.assert_array_equal(s["bias"], o.bias)
    p = s["p"][k0:]
    step = 0.5 * (v[1:] + v[:-1]) * dt[k0 + 1 :, None]  # trapezoid
    np.testing.assert_allclose(np.diff(p, axis=0), step, rtol=1e-9, atol=1e-12)
    pt, vt = c.pos_true_m[k0:], c.vel_true_mps[k0:]
    assert rms(v - vt) < rms(vf - vt)
    assert rms(p - pt) < rms(o.p[k0:] - pt)
    mids = [k for k in stance_midpoints(c.vel_true_mps) if k >= k0]
    tr = strides(c.pos_true_m, mids)
    walking = tr > 0.5
    rel = np.abs(strides(s["p"], mids) - tr)[walking] / tr[walking]
    rel_f = np.abs(strides(o.p, mids) - tr)[walking] / tr[walking]
    assert np.max(rel) < 0.02 and np.mean(rel) < np.mean(rel_f)


def test_smoother_refuses_past_its_limit_and_without_records():
    c, dt, still, bank, out, fwd = recorded_run("rts", seconds=4.0)
    sm = InsSmoother("rts", max_samples=len(dt) + 10)
    sm.add(dt, still, out["kf"])
    with pytest.raises(ValueError, match=f"rts keeps .* \\({RTS_BYTES} bytes per sample"):
        sm.add(dt[:11], still[:11], out["kf"])
    with pytest.raises(ValueError, match="did not record"):
        InsSmoother("rts").add(dt, still, fwd["kf"])
    with pytest.raises(ValueError, match="one of rts, linear"):
        InsSmoother("spline")
    assert RTS_BYTES == 2144
    # the records plus the held estimates, not two copies of the records (joined in place)
    assert RTS_BYTES < InsSmoothedRun.bytes_per_sample(1, "rts") < 2 * RTS_BYTES


WIDE = "minimu9v5:accel=4g,gyro=1000dps"


def cli(*args, code=None):
    cmd = [sys.executable, "-m", "imu_tui"] if code is None else [sys.executable, "-c", code]
    return subprocess.run([*cmd, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def walk_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("smooth") / "walk.csv"
    proc = cli("--simulate", "walk", "--out", path, "--duration", 40, "--seed", 3,
               "--sensor", WIDE, "-q")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return path


def test_batch_smooth_rts_and_linear_through_the_cli(walk_file, tmp_path):
    res = {}
    for name, extra in (("fwd", ()), ("rts", ("--smooth",)), ("linear", ("--smooth", "linear"))):
        est = tmp_path / f"{name}.csv"
        proc = cli("--batch", walk_file, "--model", "ins", "--json", "--out", est, *extra)
        assert proc.returncode == 0, proc.stderr
        res[name] = (json.loads(proc.stdout), np.genfromtxt(est, delimiter=",", names=True))
    speed = {k: s["model"]["ins"]["kf"]["speed_rmse_true"] for k, (s, _) in res.items()}
    assert speed["rts"] < 0.7 * speed["fwd"] and speed["linear"] < speed["fwd"], speed
    fwd, rts, lin = (res[k][1] for k in ("fwd", "rts", "linear"))
    assert fwd.dtype.names == rts.dtype.names == lin.dtype.names
    assert not np.allclose(fwd["p_kf_x_m"], rts["p_kf_x_m"], equal_nan=True)
    np.testing.assert_array_equal(fwd["lambda_kf"], rts["lambda_kf"])  # forward λ kept
    np.testing.assert_array_equal(fwd["roll_kf_rad"], lin["roll_kf_rad"])  # linear: attitude kept
    moving_end = lin["still"][1:].astype(bool) & ~lin["still"][:-1].astype(bool)
    at_start = lin["v_kf_x_mps"][1:][moving_end]
    at_start = at_start[np.isfinite(at_start)]  # after the alignment
    assert len(at_start) > 20 and np.all(at_start == 0.0)


def test_memory_bound_is_one_line_exit_1(walk_file):
    code = (
        "import sys; import imu_tui.estimation.smoother as s; s.SMOOTH_MEMORY_BYTES = 10**6; "
        "from imu_tui.cli import main; sys.argv[0] = 'imu-tui'; sys.exit(main(sys.argv[1:]))"
    )
    proc = cli("--batch", walk_file, "--model", "ins", "--smooth", code=code)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.count("\n") == 1 and "--smooth rts keeps the whole forward pass" in (
        proc.stderr
    ), proc.stderr


def test_linear_with_zupt_is_a_usage_error(walk_file):
    proc = cli("--batch", walk_file, "--model", "zupt", "--smooth", "linear")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "--smooth linear is for --model ins" in proc.stderr
