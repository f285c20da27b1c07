"""Filter throughput: steps per second of the estimation core beside FilterPy.

Prints, for the per-axis ``velocity`` model (1 state, 1 measurement):

- ``kf`` and ``afkf1`` on the fast path (the numba-compiled kernel) over
  1,000,000 samples, and on the plain path (``kernels.velocity_loop_plain``, what
  the install without numba or ``IMU_TUI_NO_NUMBA=1`` runs: Python floats, the
  same numbers) over a subset, scaled;
- the generic matrix ``step()`` (the reference loop) on a subset, scaled;
- FilterPy's ``KalmanFilter`` doing one ``predict()`` + ``update()`` per sample on
  a subset (default 20,000), scaled; FilterPy has no adaptive fading filter, so
  its plain KF is the reference for both (its fixed ``alpha`` costs the same);
- the ratio of each figure to FilterPy's (target: fast path ≥ 30×);
- the FilterBank the batch mode uses: 1M samples × 2 axes × kf,afkf1,afkf2.

Timings are the best of ``--repeat`` runs after one warm-up call (numba compile
time is reported separately). Figures only: nothing is asserted.

    python benchmarks/filter_throughput.py [--samples 1000000] [--subset 20000]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from imu_tui.estimation import (
    FilterBank,
    FilterConfig,
    ModelSpec,
    init_state,
    initial_covariance,
    kernels,
    matrices,
    run_steps,
)

DT = 0.01  # s (100 Hz)
SPEC = ModelSpec("velocity", n_axes=1, q=1.0, r=1e-4)


def make_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Δt (n,) with jitter and a measured velocity (n,) from white acceleration."""
    rng = np.random.default_rng(seed)
    dt = DT * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    y = np.cumsum(rng.normal(size=n) * dt) + rng.normal(scale=0.01, size=n)
    return dt, y


def best_of(fn: Callable[[], object], repeat: int) -> float:
    """Best wall time of ``repeat`` calls, seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def kernel_runner(fn: Callable, cfg: FilterConfig, dt: np.ndarray, y: np.ndarray):
    """A closure running kernel ``fn`` over (dt, y) from the initial state."""
    n = dt.shape[0]
    hm = np.ones(n, dtype=np.bool_)
    y2 = np.ascontiguousarray(y.reshape(n, 1))
    outs = [np.empty((n, 1)) for _ in range(4)]

    def run() -> None:
        st, wbuf = kernels.new_velocity_state(SPEC.p0, cfg.c0_spec.window)
        fn(
            dt, y2, hm, 0, 1, 1.0, SPEC.q, SPEC.r, cfg.beta, cfg.policy_code, cfg.fading,
            cfg.lambda_max, cfg.c0_spec.code, cfg.c0_spec.b, cfg.warmup, st, wbuf, *outs,
        )  # fmt: skip

    return run


def generic_runner(cfg: FilterConfig, dt: np.ndarray, y: np.ndarray):
    """A closure running the reference loop of ``step()`` over (dt, y)."""

    def run() -> None:
        state = init_state(np.zeros(1), initial_covariance(SPEC), 1, cfg)
        run_steps(state, dt, y[:, None], lambda d: matrices(SPEC, d), cfg)

    return run


def filterpy_runner(dt: np.ndarray, y: np.ndarray):
    """A closure running FilterPy's KalmanFilter, predict + update per sample."""
    from filterpy.kalman import KalmanFilter

    def run() -> None:
        kf = KalmanFilter(dim_x=1, dim_z=1)
        kf.F[:] = 1.0
        kf.H[:] = 1.0
        kf.R[:] = SPEC.r
        kf.P[:] = SPEC.p0
        for k in range(dt.shape[0]):
            kf.predict(Q=np.array([[dt[k] * SPEC.q * dt[k]]]))
            kf.update(y[k])

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="fast-path samples")
    ap.add_argument("--subset", type=int, default=20_000, help="FilterPy/generic samples")
    ap.add_argument("--plain", type=int, default=200_000, help="plain-path samples")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = ap.parse_args()

    dt, y = make_data(args.samples)
    n_sub, n_plain = min(args.subset, args.samples), min(args.plain, args.samples)
    print(f"numba available: {kernels.numba_available()}")
    t0 = time.perf_counter()
    fast = kernels.velocity_kernel()
    kernel_runner(fast, FilterConfig("kf"), dt[:10], y[:10])()
    print(f"first call (numba compile or cache load): {time.perf_counter() - t0:.2f} s")

    t_fp = best_of(filterpy_runner(dt[:n_sub], y[:n_sub]), 1) / n_sub
    fp_rate = 1.0 / t_fp
    print(f"\nFilterPy KalmanFilter predict+update: {fp_rate:12,.0f} steps/s  ({n_sub:,} samples)")
    print(f"{'filter':8} {'path':8} {'samples':>10} {'steps/s':>14} {'× FilterPy':>11}")
    for policy in ("kf", "afkf1"):
        cfg = FilterConfig(policy)
        rows = [
            ("fast", args.samples, kernel_runner(fast, cfg, dt, y), args.repeat),
            (
                "plain",
                n_plain,
                kernel_runner(kernels.velocity_loop_plain, cfg, dt[:n_plain], y[:n_plain]),
                1,
            ),
            ("step()", n_sub, generic_runner(cfg, dt[:n_sub], y[:n_sub]), 1),
        ]
        for path, n, run, repeat in rows:
            rate = n / best_of(run, repeat)
            print(f"{policy:8} {path:8} {n:>10,} {rate:>14,.0f} {rate / fp_rate:>10.1f}×")

    bank_filters = FilterConfig.parse_list("kf,afkf1,afkf2")
    y2 = np.column_stack([y, y[::-1]])
    print()
    for model in ("velocity", "joint"):
        bank = FilterBank(ModelSpec(model, n_axes=2), bank_filters)

        def bank_run(bank: FilterBank = bank) -> None:
            bank.reset()
            bank.process(dt, y2)

        t_bank = best_of(bank_run, args.repeat)
        steps = args.samples * 2 * len(bank_filters)
        print(
            f"FilterBank {model:8}, {args.samples:,} samples × 2 axes × kf,afkf1,afkf2: "
            f"{t_bank:.3f} s; FilterPy (per axis, scaled) {steps * t_fp:.1f} s "
            f"= {steps * t_fp / t_bank:.0f}× longer"
        )

    # zupt (x = [v, b] per axis, acceleration input, updates on still rows): the
    # compiled scalar-measurement kernel over per-Δt tables, vs the generic step()
    u = np.column_stack([y, y[::-1]]) * 0.1
    still = (np.arange(args.samples) // 200) % 2 == 0
    zspec = ModelSpec("zupt", n_axes=2, r=1e-4)
    n_gen = min(2000, args.samples)
    for label, zdt in (("constant Δt", np.full(args.samples, DT)), ("jittered Δt", dt)):
        zbank = FilterBank(zspec, bank_filters)

        def zupt_run(zbank: FilterBank = zbank, zdt: np.ndarray = zdt) -> None:
            zbank.reset()
            zbank.process(zdt, np.zeros_like(u), u=u, has_meas=still)

        t_z = best_of(zupt_run, 1)
        gbank = FilterBank(zspec, bank_filters, fast=False)
        t0 = time.perf_counter()
        gbank.process(zdt[:n_gen], np.zeros((n_gen, 2)), u=u[:n_gen], has_meas=still[:n_gen])
        t_g = (time.perf_counter() - t0) * args.samples / n_gen
        print(
            f"FilterBank zupt    , {args.samples:,} samples × 2 axes × kf,afkf1,afkf2 ({label}): "
            f"{t_z:.3f} s; generic step() (scaled) {t_g:.1f} s = {t_g / t_z:.0f}× longer"
        )


if __name__ == "__main__":
    main()
