"""The strapdown filter (estimation/ins.py): FilterPy on the same 15-state linearised
model step by step, seeded simulations with full truth (turntable, walk), fading on the
zero-velocity innovations, alignment, chunking and the compiled path."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from imu_tui.estimation import FilterConfig
from imu_tui.estimation import strapdown as sd
from imu_tui.estimation.ins import InsBank, InsConfig, ins_kernel, ins_loop
from imu_tui.estimation.shoe import shoe
from imu_tui.simulation import SensorModel, simulate

#: a calibrated board: small residual biases, no scale or misalignment errors, wide ranges
CALIBRATED = SensorModel.calibrated()


def run(scenario, seconds=60.0, rate=100.0, sensor=CALIBRATED, filters="kf", config=None, seed=1):
    c = simulate(scenario, duration_s=seconds, rate_hz=rate, seed=seed, sensor=sensor)
    dt = np.diff(c.t_s, prepend=c.t_s[0] - 1.0 / rate)
    still, _ = shoe(c.accel_mps2, c.gyro_radps, rate)
    bank = InsBank(config or InsConfig(), FilterConfig.parse_list(filters))
    out = bank.process(dt, c.accel_mps2, c.gyro_radps, still)
    return c, dt, still, bank, out


def test_kf_matches_filterpy_step_by_step():
    """The loop's error-state filter against FilterPy's KalmanFilter fed the same Φ, Q_d,
    H, R, y per sample (the nominal propagation rebuilt from the loop's own output)."""
    cfg = InsConfig(zaru_after_s=0.5)
    c, dt, still, bank, out = run("walk", seconds=12.0, config=cfg)
    o = out["kf"]
    k0 = bank.aligned_at
    nav = np.hstack([o.p, o.v, o.q, o.bias, o.gyro_bias])
    f, w, g = c.accel_mps2, c.gyro_radps, cfg.gravity_mps2
    kf = KalmanFilter(dim_x=15, dim_z=3)
    s0 = k0  # the aligning rest: the still run that ends at k0
    while s0 > 0 and still[s0 - 1]:
        s0 -= 1
    assert k0 - s0 >= round(cfg.align_s * 100)
    q0, bg0 = sd.alignment(np.mean(f[s0:k0], axis=0), np.mean(w[s0:k0], axis=0))
    kf.P = cfg.initial_covariance(np.std(w[s0:k0], axis=0) / np.sqrt(k0 - s0))  # σ/√n
    nom = np.zeros(16)
    nom[6:10], nom[13:16] = q0, bg0
    run_s = float(np.sum(dt[s0:k0]))
    Phi, Qd, Cm = np.zeros((15, 15)), np.zeros((15, 15)), np.zeros((3, 3))
    H, y = np.zeros((3, 15)), np.zeros(3)
    updates = 0
    for k in range(k0, len(dt)):
        p, v, q, ba, bg = nom[0:3], nom[3:6], nom[6:10], nom[10:13], nom[13:16]
        sd.nominal_step(p, v, q, f[k], w[k], ba, bg, dt[k], g, p, v, q, Cm)
        sd.error_transition(Cm, f[k], ba, dt[k], Phi)
        n = cfg.noise
        sd.process_noise(Cm, dt[k], n[0], n[1], n[2], n[3], Qd)
        kf.x = np.zeros((15, 1))
        kf.F, kf.Q = Phi.copy(), Qd.copy()
        kf.predict()
        run_s = run_s + dt[k] if still[k] else 0.0
        if still[k]:
            sd.zupt_measurement(v, H, y)
            kf.update(y[:, None], R=cfg.zupt_sigma**2 * np.eye(3), H=H.copy())
            sd.inject(p, v, q, ba, bg, kf.x[:, 0])
            updates += 1
            if run_s >= cfg.zaru_after_s:
                sd.zaru_measurement(w[k], bg, H, y)
                S = H @ kf.P @ H.T + cfg.zaru_sigma**2 * np.eye(3)
                if y @ np.linalg.solve(S, y) <= cfg.zaru_gate:
                    kf.x = np.zeros((15, 1))
                    kf.update(y[:, None], R=cfg.zaru_sigma**2 * np.eye(3), H=H.copy())
                    sd.inject(p, v, q, ba, bg, kf.x[:, 0])
        np.testing.assert_allclose(nav[k], nom, rtol=1e-9, atol=1e-9, err_msg=f"sample {k}")
    assert updates > 200


def test_turntable_velocity_stays_near_zero():
    c, _, _, bank, out = run("turntable")
    ok = np.isfinite(out["kf"].v[:, 0])
    rms = np.sqrt(np.mean(np.sum((out["kf"].v[ok] - c.vel_true_mps[ok]) ** 2, axis=1)))
    assert rms < 0.05, rms
    assert ok.mean() > 0.95  # aligned on the first rest


def stance_midpoints(v_true: np.ndarray) -> list[int]:
    """Middle sample of every run of true zero velocity."""
    rest = np.linalg.norm(v_true, axis=1) < 1e-12
    edges = np.flatnonzero(np.diff(np.r_[0, rest.astype(int), 0]))
    return [(a + b - 1) // 2 for a, b in zip(edges[::2], edges[1::2], strict=True)]


@pytest.mark.parametrize("rate", [100.0, 400.0])
def test_walk_closes_the_loop_and_measures_strides(rate):
    c, _, _, bank, out = run("walk", seconds=60.0, rate=rate)
    p = out["kf"].p
    k0 = bank.aligned_at
    mids = [k for k in stance_midpoints(c.vel_true_mps) if k >= k0]
    true_p = c.pos_true_m
    strides_true = np.linalg.norm(np.diff(true_p[mids, :2], axis=0), axis=1)
    strides_ins = np.linalg.norm(np.diff(p[mids, :2], axis=0), axis=1)
    walking = strides_true > 0.5  # leave out the rests between loops
    assert walking.sum() > 20
    rel = np.abs(strides_ins[walking] - strides_true[walking]) / strides_true[walking]
    assert np.max(rel) < 0.02, np.max(rel)
    path = np.sum(np.linalg.norm(np.diff(true_p[k0:], axis=0), axis=1))
    closure_err = np.linalg.norm((p[-1] - p[k0]) - (true_p[-1] - true_p[k0]))
    assert closure_err < 0.01 * path, (closure_err, path)


def test_fading_on_a_wrong_model_and_the_two_algorithms_differ():
    """Uncalibrated board (scale errors, misalignment, 25 mg biases): λ > 1 on the
    zero-velocity innovations, and with m = 3 algorithms 1 and 2 give different λ."""
    c, _, still, bank, out = run("turntable", sensor=SensorModel(), filters="kf,afkf1,afkf2")
    l1, l2 = out["afkf1"].lam[:, 0], out["afkf2"].lam[:, 0]
    upd = np.isfinite(l1)
    assert np.array_equal(upd, np.isfinite(l2)) and upd.sum() > 1000
    assert np.nanmax(l1) > 2.0 and np.nanmax(l2) > 2.0
    faded = upd & ((l1 > 1.0) | (l2 > 1.0))
    assert faded.sum() > 5
    assert np.mean(np.abs(l1[faded] - l2[faded]) > 1e-9 * l1[faded]) > 0.5
    assert np.all(np.isnan(out["kf"].lam[~upd])) and np.all(np.isnan(out["kf"].gain[~upd]))
    assert np.all(out["kf"].gain[upd] > 0)
    for o in out.values():  # position and yaw are not faded: everything stays finite
        assert np.all(np.isfinite(o.p[bank.aligned_at :]))


def test_rows_before_the_first_rest_are_nan_and_no_rest_means_no_alignment():
    c, dt, still, bank, out = run("walk", seconds=10.0)
    k0 = bank.aligned_at
    o = out["kf"]
    assert k0 is not None and 0 < k0 < len(dt)
    assert np.all(np.isnan(o.p[:k0])) and np.all(np.isfinite(o.p[k0:]))
    moving = np.zeros(len(dt), dtype=bool)
    fresh = InsBank(InsConfig(), [FilterConfig("kf")])
    none = fresh.process(dt, c.accel_mps2, c.gyro_radps, moving)["kf"]
    assert fresh.aligned_at is None and np.all(np.isnan(none.v))


def test_chunking_changes_nothing():
    c, dt, still, bank, whole = run("walk", seconds=20.0, filters="kf,afkf2")
    parts = InsBank(InsConfig(), FilterConfig.parse_list("kf,afkf2"))
    pieces = []
    for s in np.split(np.arange(len(dt)), [3, 40, 41, 700, 1500]):
        pieces.append(parts.process(dt[s], c.accel_mps2[s], c.gyro_radps[s], still[s]))
    for label in ("kf", "afkf2"):
        for field in ("p", "x", "q", "rpy", "bias", "gyro_bias", "lam", "nis", "gain"):
            got = np.concatenate([getattr(p[label], field) for p in pieces])
            np.testing.assert_array_equal(got, getattr(whole[label], field), err_msg=field)


def test_compiled_and_plain_loops_agree():
    fast = ins_kernel()
    assert fast is not ins_loop and fast.py_func is ins_loop
    c, dt, still, bank, out = run("walk", seconds=4.0, filters="afkf1")
    bank_plain = InsBank(InsConfig(), FilterConfig.parse_list("afkf1"))
    bank_plain._kernel = ins_loop
    plain = bank_plain.process(dt, c.accel_mps2, c.gyro_radps, still)["afkf1"]
    for field in ("p", "v", "q", "lam"):
        np.testing.assert_allclose(
            getattr(plain, field), getattr(out["afkf1"], field), rtol=1e-12, atol=1e-12
        )
