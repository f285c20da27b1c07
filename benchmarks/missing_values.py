"""Reading a table with missing values, beside the same rows without them.

An interleaved log (the airbrakes CX5 layout: every other row a record whose
accelerometer and gyro cells are empty) and the same samples pre-filtered to
the complete rows, read with ``open_table`` (every chunk); and a recording with
one ``nan`` cell in 50 rows (a cut device line) beside the same file without it.
Prints the best wall time of ``--repeat`` runs and the ratio (the rows without a
value cost their parse, the file being twice as long; cells with missing values
leave the compiled parser for one ``numpy.loadtxt`` call per block).

Usage: ``python benchmarks/missing_values.py [--samples 500000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from imu_tui.io.table import open_table

HEADER = "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps,extra\n"


def write(path: Path, samples: int, mode: str, seed: int = 0) -> None:
    """``mode``: ``plain`` (complete rows), ``interleaved`` (an empty record after
    each sample) or ``cut`` (az missing, ``nan``, in one row in 50)."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((samples, 6)) * 0.01 + [0, 0, 9.8, 0, 0, 0]
    with open(path, "w") as f:
        f.write(HEADER)
        for k in range(samples):
            cells = [f"{x:.6f}" for x in v[k]]
            if mode == "cut" and k % 50 == 25:
                cells[2] = "nan"
            f.write(f"{0.002 * k:.6f}," + ",".join(cells) + ",\n")
            if mode == "interleaved":
                f.write(f"{0.002 * k + 0.001:.6f},,,,,,,{v[k, 0]:.6f}\n")


def read_time(path: Path, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        rows = sum(len(c) for c in open_table(path))
        best = min(best, time.perf_counter() - t0)
    assert rows > 0
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=500_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        times = {}
        for mode in ("plain", "interleaved", "cut"):
            path = Path(tmp) / f"{mode}.csv"
            write(path, args.samples, mode)
            times[mode] = read_time(path, args.repeat)
        print(f"{args.samples} samples, open_table, best of {args.repeat}:")
        for mode, t in times.items():
            ratio = t / times["plain"]
            print(f"  {mode:<12} {t:7.3f} s  ({ratio:.2f} x the complete rows)")


if __name__ == "__main__":
    main()
