"""Recording write and read speed, beside numpy's own savetxt / loadtxt.

Prints (best of ``--repeat`` runs, wall and CPU seconds):

- writing N simulated rows with truth through ``RecordingWriter`` vs
  ``numpy.savetxt`` of the same numbers (on a subset, scaled to N rows);
- reading them back with ``open_table`` (every chunk, SI + truth columns) vs
  ``numpy.loadtxt`` of the whole file (the I/O floor), as a ratio;
- peak RSS of a process that only reads the file with ``open_table``, for N
  and 4 N rows (memory must not grow with the file);
- the CSV block parser on a 7-column recording shaped like real ones
  (``shapes.py``, ``%.6f``): the compiled parser (``imu_tui.io.fastparse``) beside
  the ``numpy.loadtxt`` call it replaces, over the same 65536-row blocks, and
  ``open_table`` with either beside ``numpy.loadtxt`` of the whole file; medians
  of ``--repeat`` alternating runs (``--blocks-only``: this part alone).

Usage: ``python benchmarks/table_io.py [--rows 1000000] [--repeat 3] [--no-rss]
[--blocks-only]``
"""

from __future__ import annotations

import argparse
import io
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from imu_tui.io.recording import RecordingWriter
from imu_tui.io.table import open_table
from imu_tui.simulation import Simulator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from shapes import write_recording as write_7_columns  # noqa: E402


def timed(fn, repeat: int) -> tuple[float, float]:
    """(best wall s, best CPU s) of ``fn()`` over ``repeat`` runs."""
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def write_recording(path: Path, rows: int, chunk: int = 65536) -> None:
    sim = Simulator("bench", rate_hz=100.0, seed=0)
    with RecordingWriter(path, {"sensor": "minimu9v5"}, truth=True, flush_interval_s=None) as w:
        done = 0
        while done < rows:
            c = sim.next(min(chunk, rows - done))
            truth = np.hstack([c.accel_true_mps2, c.vel_true_mps])
            w.write(c.t_s, c.seq, c.accel_raw, c.gyro_raw, c.accel_mps2, c.gyro_radps, truth)
            done += len(c)


def simulate_only(rows: int, chunk: int = 65536) -> None:
    sim = Simulator("bench", rate_hz=100.0, seed=0)
    done = 0
    while done < rows:
        c = sim.next(min(chunk, rows - done))
        np.hstack([c.accel_true_mps2, c.vel_true_mps])
        done += len(c)


def read_all(path: Path) -> int:
    n = 0
    for chunk in open_table(path):
        n += len(chunk)
    return n


RSS_CHILD = """
import sys
from imu_tui.io.table import open_table
n = sum(len(c) for c in open_table(sys.argv[1]))
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM")][0].split()[1]
print(n, hwm)
"""  # VmHWM: this process's peak RSS in kB (ru_maxrss would carry the parent's over exec)


def peak_rss_mb(path: Path) -> tuple[int, float]:
    out = subprocess.run(
        [sys.executable, "-c", RSS_CHILD, str(path)], capture_output=True, text=True, check=True
    ).stdout.split()
    return int(out[0]), int(out[1]) / 1024.0


def alternating(fns: dict[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    """Median wall seconds of each ``fn`` over ``repeat`` rounds, the fns in turn
    within a round (a load change on a shared machine hits all of them)."""
    walls: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            w0 = time.perf_counter()
            fn()
            walls[name].append(time.perf_counter() - w0)
    return {k: statistics.median(v) for k, v in walls.items()}


def blocks_of(path: Path, rows: int = 65536) -> list[tuple[bytes, int]]:
    """The data lines of ``path`` as (block, lines) of ``rows`` lines each, as the
    reader cuts them (whole lines)."""
    lines = path.read_bytes().split(b"\n")[1:-1]
    return [
        (b"\n".join(lines[i : i + rows]) + b"\n", len(lines[i : i + rows]))
        for i in range(0, len(lines), rows)
    ]


def block_parsers(n: int, repeat: int, tmp: str) -> None:
    """The compiled block parser vs loadtxt on the same blocks; open_table with each."""
    import numba

    from imu_tui.io import fastparse

    path = Path(tmp) / "r7.csv"
    write_7_columns(path, n)
    blocks = blocks_of(path)
    layout = fastparse.Layout(",", 7, tuple(range(7)))
    w0 = time.perf_counter()
    loop = fastparse.kernel()  # numba is loaded: the compiled loop (cached on disk)
    assert loop is not None, "numba disabled (IMU_TUI_NO_NUMBA?): no compiled parser"
    first = fastparse.parse_plain(blocks[0][0], layout, blocks[0][1], loop)
    load_s = time.perf_counter() - w0
    assert first is not None, "the recording's blocks did not take the fast path"

    def compiled_blocks() -> None:
        for data, k in blocks:
            assert fastparse.parse_plain(data, layout, k, loop) is not None

    def loadtxt_blocks() -> None:
        for data, _ in blocks:
            np.loadtxt(io.BytesIO(data), delimiter=",", dtype=np.float64, ndmin=2, comments=None)

    def reader(with_kernel: bool) -> Callable[[], object]:
        def run() -> None:
            real = fastparse.kernel
            if not with_kernel:
                fastparse.kernel = lambda: None  # as a run without numba
            try:
                assert read_all(path) == n
            finally:
                fastparse.kernel = real

        return run

    med = alternating({"compiled": compiled_blocks, "loadtxt": loadtxt_blocks}, repeat)
    size_mb = path.stat().st_size / 1e6
    print(
        f"CSV blocks of {n} rows, 7 columns of %.6f ({size_mb:.0f} MB), 65536-row blocks "
        f"(median of {repeat} alternating; numpy {np.__version__}, numba {numba.__version__}):"
    )
    for name, label in (("compiled", "fastparse (numba)"), ("loadtxt", "numpy.loadtxt")):
        rate = n / med[name] / 1e6
        us = med[name] / n * 1e6
        print(f"  {label:18s} {med[name]:6.3f} s {rate:6.2f} Mrows/s {us:6.3f} us/row")
    print(f"  ratio              {med['loadtxt'] / med['compiled']:6.2f} x faster than loadtxt")
    print(f"  (first call, loading the cached loop or compiling it: {load_s:.2f} s)")
    med = alternating(
        {
            "compiled": reader(True),
            "loadtxt": reader(False),
            "whole": lambda: np.loadtxt(path, delimiter=",", skiprows=1),
        },
        repeat,
    )
    print("  open_table, whole file (in turn with numpy.loadtxt of it):")
    for name, label in (("compiled", "compiled blocks"), ("loadtxt", "loadtxt blocks")):
        ratio = med[name] / med["whole"]
        print(f"    {label:16s} {med[name]:6.3f} s  {ratio:5.2f} x numpy.loadtxt of the file")
    print(f"    numpy.loadtxt    {med['whole']:6.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-rss", action="store_true", help="skip the peak-memory runs")
    ap.add_argument("--blocks-only", action="store_true", help="only the block parsers")
    opts = ap.parse_args()
    n = opts.rows
    with tempfile.TemporaryDirectory() as tmp:
        block_parsers(n, opts.repeat, tmp)
        if opts.blocks_only:
            return
        path = Path(tmp) / "rec.csv"
        w_wall, w_cpu = timed(lambda: write_recording(path, n), 1)
        sim_wall, _ = timed(lambda: simulate_only(n), 1)
        w_wall -= sim_wall  # the writer's own share
        size_mb = path.stat().st_size / 1e6
        # the peer: numpy.savetxt on the same 20 columns (subset, scaled)
        sub = min(n, 100_000)
        c = Simulator("bench", rate_hz=100.0, seed=0).next(sub)
        block = np.hstack(
            [
                c.t_s[:, None],
                c.seq[:, None],
                c.accel_raw,
                c.gyro_raw,
                c.accel_mps2,
                c.gyro_radps,
                c.accel_true_mps2,
                c.vel_true_mps,
            ]
        )
        fmt = ["%.6f", "%d"] + ["%d"] * 6 + ["%.9g"] * 12
        s_wall, _ = timed(lambda: np.savetxt(Path(tmp) / "s.csv", block, fmt=fmt, delimiter=","), 1)
        s_wall *= n / sub
        print(f"write {n} rows ({size_mb:.0f} MB, 20 columns):")
        rate_w, rate_s = n / w_wall / 1e3, n / s_wall / 1e3
        print(f"  RecordingWriter {w_wall:7.2f} s {rate_w:7.0f} krows/s (+ sim {sim_wall:.1f} s)")
        print(f"  numpy.savetxt   {s_wall:7.2f} s {rate_s:7.0f} krows/s (scaled from {sub})")
        print(f"  ratio           {s_wall / w_wall:7.2f} x faster than savetxt")

        r_wall, r_cpu = timed(lambda: read_all(path), opts.repeat)
        l_wall, l_cpu = timed(lambda: np.loadtxt(path, delimiter=",", skiprows=1), opts.repeat)
        print(f"read {n} rows (best of {opts.repeat}):")
        print(f"  open_table      {r_wall:7.2f} s wall {r_cpu:7.2f} s CPU")
        print(f"  numpy.loadtxt   {l_wall:7.2f} s wall {l_cpu:7.2f} s CPU")
        print(
            f"  ratio           {r_wall / l_wall:7.2f} x loadtxt (wall), "
            f"{r_cpu / l_cpu:.2f} x (CPU)"
        )
        if not opts.no_rss:
            rows1, rss1 = peak_rss_mb(path)
            big = Path(tmp) / "rec4.csv"
            write_recording(big, 4 * n)
            rows4, rss4 = peak_rss_mb(big)
            print("peak RSS of a reading process:")
            print(f"  {rows1:>9} rows  {rss1:7.1f} MB")
            print(f"  {rows4:>9} rows  {rss4:7.1f} MB   ratio {rss4 / rss1:.2f}")
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"(this process: peak RSS {own:.0f} MB)")


if __name__ == "__main__":
    main()
