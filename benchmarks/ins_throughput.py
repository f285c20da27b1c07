"""ins throughput: the strapdown filter (15-state error-state KF) and its RTS pass.

A simulated walk (``--minutes`` at ``--rate`` Hz, a calibrated board), stances from
SHOE; prints samples per second of:

- ``InsBank`` (the path ``--batch --model ins`` uses, numba-compiled): one filter
  (``kf``) and the bank ``kf,afkf1,afkf2`` (samples per second of the bank);
- FilterPy's ``KalmanFilter`` on the same linearised model: ``predict()`` every
  sample and ``update()`` on the stance samples, with Φ, Q_d, H, R of each sample
  taken from our run (built before timing), over ``--subset`` samples, scaled;
- the RTS pass (``InsSmoother``: join the records, backward pass, ⊕ into the
  nominal state) over the whole run, beside FilterPy's ``rts_smoother`` on the
  same subset's forward pass;

with the ratio of ours to FilterPy's. Best of ``--repeat`` runs after a warm-up
call (numba compile time not included). Figures only: nothing is asserted.

    python benchmarks/ins_throughput.py [--minutes 10] [--rate 400] [--subset 20000]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from imu_tui.estimation import FilterConfig
from imu_tui.estimation import strapdown as sd
from imu_tui.estimation.ins import RECORD_ALL, InsBank, InsConfig
from imu_tui.estimation.ins_smoother import InsSmoother
from imu_tui.estimation.shoe import shoe
from imu_tui.simulation import SensorModel, simulate

CALIBRATED = SensorModel.calibrated()


def best_of(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def model_tables(rec, still: np.ndarray, v: np.ndarray, cfg: InsConfig, k0: int, s: int):
    """Per-sample Φ, Q_d (15, 15), and y (3,) of the zero-velocity updates, from our run's
    records (rows k0 … k0 + s − 1)."""
    Phis, Qs, ys = [], [], []
    C, zero = np.zeros((3, 3)), np.zeros(3)
    n = cfg.noise
    for k in range(k0, k0 + s):
        C[:] = rec.phi[k, :9].reshape(3, 3)
        h = rec.phi[k, 12]
        Phis.append(sd.error_transition(C, rec.phi[k, 9:12], zero, h, np.zeros((15, 15))))
        Qs.append(sd.process_noise(C, h, n[0], n[1], n[2], n[3], np.zeros((15, 15))))
        ys.append((-(v[k] - rec.dx[k, 3:6]))[:, None])  # y = 0 − v⁻
    return Phis, Qs, ys


def filterpy_forward(Phis, Qs, ys, still, cfg: InsConfig):
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=15, dim_z=3)
    kf.P = cfg.initial_covariance()
    kf.H = np.zeros((3, 15))
    kf.H[:, 3:6] = np.eye(3)
    kf.R = cfg.zupt_sigma**2 * np.eye(3)
    xs, Ps = [], []
    for k in range(len(Phis)):
        kf.x = np.zeros((15, 1))  # closed loop: δx⁻ = 0
        kf.F, kf.Q = Phis[k], Qs[k]
        kf.predict()
        if still[k]:
            kf.update(ys[k])
        xs.append(kf.x.copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=400.0)
    ap.add_argument("--subset", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    c = simulate("walk", duration_s=60 * args.minutes, rate_hz=args.rate, seed=1, sensor=CALIBRATED)
    dt = np.diff(c.t_s, prepend=c.t_s[0] - 1.0 / args.rate)
    f, w = c.accel_mps2, c.gyro_radps
    still, _ = shoe(f, w, args.rate)
    n = len(dt)
    cfg = InsConfig()

    def bank(filters: str, k: int, record: str = "none") -> Callable[[], object]:
        def go() -> object:
            b = InsBank(cfg, FilterConfig.parse_list(filters))
            b.record = record
            return b.process(dt[:k], f[:k], w[:k], still[:k]), b

        return go

    bank("kf", 2000)()  # compile
    t_kf = best_of(bank("kf", n), args.repeat) / n
    t_bank = best_of(bank("kf,afkf1,afkf2", n), args.repeat) / n
    out, b = bank("kf", n, RECORD_ALL)()
    o, k0 = out["kf"], b.aligned_at
    s = min(args.subset, n - k0)
    Phis, Qs, ys = model_tables(o.recorded, still, o.v, cfg, k0, s)
    st = still[k0 : k0 + s]
    t_fp = best_of(lambda: filterpy_forward(Phis, Qs, ys, st, cfg), 1) / s
    minutes = f"{args.minutes:g}-minute walk at {args.rate:g} Hz, {n:,} samples"
    print(f"ins filter, 15 states ({minutes}; FilterPy on {s:,}, scaled):")
    print(f"  ours kf              {1 / t_kf:12,.0f} samples/s   {t_fp / t_kf:7.1f}x FilterPy")
    print(f"  ours kf,afkf1,afkf2  {1 / t_bank:12,.0f} samples/s   {t_fp / t_bank:7.1f}x FilterPy")
    print(f"  FilterPy kf          {1 / t_fp:12,.0f} samples/s")

    def ours() -> None:
        sm = InsSmoother("rts")
        sm.add(dt, still, o)
        sm.smooth()

    ours()  # compile
    t_rts = best_of(ours, args.repeat) / n
    from filterpy.kalman import rts_smoother

    xs, Ps = filterpy_forward(Phis, Qs, ys, st, cfg)
    Fs = Phis[1:] + [Phis[-1]]  # FilterPy: Fs[k] takes k to k+1
    Qn = Qs[1:] + [Qs[-1]]
    t_fprts = best_of(lambda: rts_smoother(xs, Ps, Fs, Qn), 1) / s
    print(f"RTS pass, 15 states ({n:,} samples; FilterPy rts_smoother on {s:,}, scaled):")
    print(f"  ours                 {1 / t_rts:12,.0f} samples/s   {t_fprts / t_rts:7.1f}x FilterPy")
    print(f"  FilterPy rts         {1 / t_fprts:12,.0f} samples/s")
    print(f"one hour at {args.rate:g} Hz: forward kf {3600 * args.rate * t_kf:.1f} s, "
          f"RTS {3600 * args.rate * t_rts:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
