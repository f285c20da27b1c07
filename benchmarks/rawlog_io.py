"""Raw serial log read speed (``open_table`` on the board's own lines), beside numpy.

Writes N lsm6 lines (``A: %6d %6d %6d    G: %6d %6d %6d``, as the emulator and
the Pololu LSM6 sketch print them) from a seeded simulator run, then prints
(best of ``--repeat`` runs, wall and CPU seconds):

- ``open_table(log, rate_hz=100)``: every line through ``LineFramer`` and
  ``LineParser`` (format held, malformed lines counted), chunks in SI units;
- ``numpy.loadtxt`` of the same file, whitespace separated, the six number
  columns (a parse that knows the layout and accepts no bad line), as a ratio.

Usage: ``python benchmarks/rawlog_io.py [--rows 200000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from imu_tui.io.emulator import LineFormatter
from imu_tui.io.table import open_table
from imu_tui.simulation import Simulator


def timed(fn, repeat: int) -> tuple[float, float]:
    """(best wall s, best CPU s) of ``fn()`` over ``repeat`` runs."""
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    opts = ap.parse_args()
    n = opts.rows
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "log.txt"
        chunk = Simulator("bench", rate_hz=100.0, seed=0).next(n)
        log.write_bytes(b"".join(LineFormatter("lsm6", 100.0).lines(chunk)))
        size_mb = log.stat().st_size / 1e6

        def ours() -> None:
            got = sum(len(c) for c in open_table(log, rate_hz=100.0))
            assert got == n

        def peer() -> None:
            a = np.loadtxt(log, usecols=(1, 2, 3, 5, 6, 7), comments=None)
            assert a.shape == (n, 6)

        o_wall, o_cpu = timed(ours, opts.repeat)
        p_wall, p_cpu = timed(peer, opts.repeat)
        print(f"read a raw lsm6 log of {n} lines ({size_mb:.0f} MB), best of {opts.repeat}:")
        for name, wall, cpu in (("open_table", o_wall, o_cpu), ("numpy.loadtxt", p_wall, p_cpu)):
            rate = n / wall / 1e3
            print(f"  {name:<14}  {wall:7.2f} s wall {cpu:7.2f} s CPU {rate:6.0f} klines/s")
        ratio = f"{o_wall / p_wall:7.2f} x loadtxt (wall), {o_cpu / p_cpu:.2f} x (CPU)"
        print(f"  ratio           {ratio}")


if __name__ == "__main__":
    main()
