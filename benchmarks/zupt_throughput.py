"""zupt throughput: the zero-velocity filter, the RTS smoother and the stillness detector.

Prints samples per second, one axis, jittered 100 Hz timestamps, stops every few seconds:

- the ``zupt`` model through ``FilterBank`` (the path ``--batch --model zupt``
  uses), ``kf`` and ``afkf1``, over ``--samples`` samples;
- FilterPy's ``KalmanFilter`` on the same model (``predict(u)`` every sample,
  ``update(0)`` on still samples, F, B, Q set per Δt from prebuilt matrices) over
  ``--subset`` samples, scaled;
- our RTS smoother (``ZuptSmoother``: the backward pass over the recorded covariances) beside
  FilterPy's ``rts_smoother`` on the same forward pass (``--subset`` samples);
- the stillness detector (3-axis accelerometer + gyro) over ``--samples`` samples;

with the ratio of ours to FilterPy's. Best of ``--repeat`` runs after a warm-up
call (numba compile time not included). Figures only: nothing is asserted.

    python benchmarks/zupt_throughput.py [--samples 1000000] [--subset 20000]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec, matrices
from imu_tui.estimation.smoother import ZuptSmoother
from imu_tui.estimation.stillness import StillnessDetector

DT = 0.01  # s
SPEC = ModelSpec("zupt", n_axes=1, r=1e-4, qa=1e-6, qb=1e-8)


def make_data(n: int, seed: int = 0):
    """Δt (n,) jittered; u (n, 1) m/s² with a 0.05 bias; still (n,) every other 2 s."""
    rng = np.random.default_rng(seed)
    dt = DT * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    t = np.cumsum(dt)
    still = (t % 4.0) < 2.0
    a = np.where(still, 0.0, np.sin(np.pi * (t % 4.0)))
    u = (a + 0.05 + rng.normal(scale=0.01, size=n))[:, None]
    return dt, u, still


def best_of(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def model_tables(dt):
    """Per-sample matrices (built before timing: FilterPy is timed on its own work)."""
    return [matrices(SPEC, d) for d in dt]


def filterpy_forward(mats, u, still):
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.zeros((2, 1))
    kf.P = SPEC.p0 * np.eye(2)
    kf.H, kf.R = mats[0].H, mats[0].R
    z = np.zeros((1, 1))
    xs, Ps = [], []
    for k, m in enumerate(mats):
        kf.F, kf.B, kf.Q = m.Phi, m.B, m.Q
        kf.predict(u=u[k : k + 1])
        if still[k]:
            kf.update(z)
        xs.append(kf.x.ravel().copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--subset", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n, s = args.samples, args.subset
    dt, u, still = make_data(n)
    y = np.zeros((n, 1))

    def bank(policy: str, k: int) -> Callable[[], object]:
        return lambda: FilterBank(SPEC, [FilterConfig(policy)]).process(
            dt[:k], y[:k], u=u[:k], has_meas=still[:k]
        )

    bank("kf", 100)()  # compile
    bank("afkf1", 100)()
    t_kf = best_of(bank("kf", n), args.repeat) / n
    t_af = best_of(bank("afkf1", n), args.repeat) / n
    mats = model_tables(dt[:s])
    t_fp = best_of(lambda: filterpy_forward(mats, u[:s], still[:s]), 1) / s
    print(f"zupt filter, 1 axis ({n:,} samples; FilterPy on {s:,}, scaled):")
    print(f"  ours kf     {1 / t_kf:14,.0f} samples/s   {t_fp / t_kf:8.1f}x FilterPy")
    print(f"  ours afkf1  {1 / t_af:14,.0f} samples/s   {t_fp / t_af:8.1f}x FilterPy (kf)")
    print(f"  FilterPy kf {1 / t_fp:14,.0f} samples/s")

    from filterpy.kalman import rts_smoother

    bank = FilterBank(SPEC, [FilterConfig("kf")])
    bank.record = True  # the smoother takes the x⁻, P⁻, P the filter used
    fo = bank.process(dt[:s], y[:s], u=u[:s], has_meas=still[:s])["kf"]

    def ours() -> None:
        sm = ZuptSmoother(SPEC)
        sm.add(dt[:s], fo)
        sm.smooth()

    ours()  # compile
    xs, Ps = filterpy_forward(mats, u[:s], still[:s])
    Fs = [m.Phi for m in mats[1:]] + [mats[-1].Phi]  # FilterPy: Fs[k] takes k to k+1
    Qs = [m.Q for m in mats[1:]] + [mats[-1].Q]
    t_ours = best_of(ours, args.repeat) / s
    t_rts = best_of(lambda: rts_smoother(xs, Ps, Fs, Qs), 1) / s
    print(f"RTS smoother, 1 axis ({s:,} samples):")
    print(f"  ours         {1 / t_ours:14,.0f} samples/s   {t_rts / t_ours:8.1f}x FilterPy")
    print(f"  FilterPy rts {1 / t_rts:14,.0f} samples/s")

    rng = np.random.default_rng(1)
    acc = np.column_stack([u[:, 0], u[:, 0] * 0.5, np.full(n, 9.80665)])
    acc += rng.normal(scale=0.01, size=(n, 3))
    gyro = rng.normal(scale=0.01, size=(n, 3))
    t = np.cumsum(dt)
    det_t = best_of(lambda: StillnessDetector().process(t, acc, gyro), args.repeat) / n
    print(f"stillness detector ({n:,} samples, 3-axis accel + gyro):")
    print(f"  ours         {1 / det_t:14,.0f} samples/s   (no peer library)")


if __name__ == "__main__":
    main()
