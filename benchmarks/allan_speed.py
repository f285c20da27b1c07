"""Allan deviation speed: ``allan_deviation`` beside allantools' ``oadev``.

A 6-hour static capture at 100 Hz (2,160,000 samples per axis; seeded white
noise of 90 µg/√Hz plus a bias random walk on top of gravity), octave τ:

- our overlapping ADEV of one axis and of the three axes at once;
- allantools ``oadev(y, rate, data_type="freq", taus="octave")`` of one axis
  (and × 3 for the three axes);
- the ratio allantools / ours (target: >= 1, i.e. no slower), and the largest
  relative difference of the two results (they must agree to ~1e-12).

Timings are the best of ``--repeat`` runs. Figures only: nothing is asserted.

    python benchmarks/allan_speed.py [--hours 6] [--rate 100] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import allantools
import numpy as np

from imu_tui.calibration.allan import allan_deviation

G0 = 9.80665


def best_of(repeat: int, fn) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=6.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=3)
    ns = ap.parse_args()
    n = int(ns.hours * 3600 * ns.rate)
    rng = np.random.default_rng(0)
    dt = 1.0 / ns.rate
    white = rng.normal(0.0, 90e-6 * G0 / np.sqrt(dt), (n, 3))
    walk = np.cumsum(rng.normal(0.0, 5e-5 * np.sqrt(dt), (n, 3)), axis=0)
    y = np.array([0.02, -0.03, G0]) + white + walk
    x_axis = np.ascontiguousarray(y[:, 0])
    print(f"data: {ns.hours:g} h at {ns.rate:g} Hz = {n:,} samples per axis, octave tau")

    t_ours1, ours1 = best_of(ns.repeat, lambda: allan_deviation(x_axis, ns.rate))
    t_ours3, _ = best_of(ns.repeat, lambda: allan_deviation(y, ns.rate))
    t_at, ref = best_of(
        ns.repeat,
        lambda: allantools.oadev(x_axis, rate=ns.rate, data_type="freq", taus="octave"),
    )
    taus, dev, _, _ = ref
    assert np.allclose(ours1.tau_s, taus)
    rel = float(np.max(np.abs(ours1.adev[:, 0] / dev - 1)))
    print(f"{'':32} {'seconds':>9} {'allantools/ours':>16}")
    print(f"{'ours, 1 axis':32} {t_ours1:9.3f} {t_at / t_ours1:16.2f}")
    print(f"{'allantools oadev, 1 axis':32} {t_at:9.3f} {1.0:16.2f}")
    print(f"{'ours, 3 axes':32} {t_ours3:9.3f} {3 * t_at / t_ours3:16.2f}")
    print(f"{'allantools oadev x 3 axes':32} {3 * t_at:9.3f} {1.0:16.2f}")
    print(f"tau points: {len(taus)}; largest relative difference from allantools: {rel:.2e}")


if __name__ == "__main__":
    main()
