"""Throughput and memory of ``imu-tui --batch`` on large generated recordings.

Prints, for a 1,000,000-row and a 4,000,000-row recording (100 Hz, the contract's
14 columns, board flat with strokes on x and y, seeded):

- the wall time of ``imu-tui --batch FILE -q`` (default filters kf,afkf1,afkf2,
  axes x,y) run as a subprocess, and its peak RSS (the child's VmHWM);
- the same with ``--out`` (estimates CSV written);
- the time ``numpy.loadtxt`` takes just to read the same file (the I/O floor), and
  the time the project's table reader takes alone (to show where the time goes);
- FilterPy's ``KalmanFilter`` doing the same filtering (3 filters × 2 axes, one
  predict+update per sample), timed on a subset and scaled to the full length,
  against the run's wall time and against our filter bank alone.

Targets (issue 3): end-to-end ≤ 2 × loadtxt; ≥ 30 × faster than FilterPy;
peak RSS of the 4M run ≤ 1.2 × that of the 1M run and < 300 MB.

    python benchmarks/batch_throughput.py [--rows 1000000 4000000] [--dir /tmp/bench]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HEADER = (
    "t_s,seq,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw,"
    "ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps"
)
G0 = 9.80665
RATE_HZ = 100.0
ACCEL_SCALE = 0.061e-3 * G0  # m/s^2 per count, minimu9v5 ±2 g
GYRO_SCALE = 8.75e-3 * np.pi / 180  # rad/s per count, ±245 °/s


def generate(path: Path, rows: int, seed: int = 0, chunk: int = 200_000) -> None:
    """Write a recording in the contract's columns, chunk by chunk (bounded memory)."""
    rng = np.random.default_rng(seed)
    fmt = "%.4f,%d,%d,%d,%d,%d,%d,%d,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n"
    with open(path, "w") as fh:
        fh.write(HEADER + "\n")
        for start in range(0, rows, chunk):
            n = min(chunk, rows - start)
            k = np.arange(start, start + n)
            t = k / RATE_HZ
            a = rng.normal(0, 0.05, (n, 3))
            a[:, 0] += 0.8 * np.sin(2 * np.pi * 0.2 * t)
            a[:, 1] += 0.5 * np.sin(2 * np.pi * 0.13 * t)
            a[:, 2] += G0
            raw = np.rint(a / ACCEL_SCALE)
            a = raw * ACCEL_SCALE
            graw = np.rint(rng.normal(0, 0.01, (n, 3)) / GYRO_SCALE)
            table = np.column_stack([t, k, raw, graw, a, graw * GYRO_SCALE])
            fh.write((fmt * n) % tuple(table.ravel().tolist()))


# Runs imu-tui's main in the child and reports the child's own peak RSS (VmHWM of
# its address space). getrusage's ru_maxrss would also count the image of this
# (large) parent process that the child was forked from before its exec.
_CHILD = (
    "import sys\n"
    "from imu_tui.cli import main\n"
    "rc = main(sys.argv[1:])\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]\n"
    "sys.stderr.write(f'VmHWM {hwm}\\n')\n"
    "sys.exit(rc)\n"
)

_READ_ONLY = (
    "import sys, time\n"
    "from imu_tui.io.table import open_table\n"
    "s = time.perf_counter()\n"
    "n = sum(len(c.t_s) for c in open_table(sys.argv[1]))\n"
    "print(time.perf_counter() - s)\n"
)


def run_child(args: list[str]) -> tuple[float, float, int]:
    """(wall s, peak RSS MB, exit code) of ``imu-tui ARGS`` in a fresh interpreter."""
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    wall = time.perf_counter() - start
    err = proc.stderr.decode()
    lines = [x for x in err.splitlines() if x.startswith("VmHWM")]
    peak = float(lines[-1].split()[1]) / 1024.0 if lines else float("nan")
    if proc.returncode != 0:
        print(f"  imu-tui {' '.join(args)} failed ({proc.returncode}):\n{err}", file=sys.stderr)
    return wall, peak, proc.returncode


def time_reader(path: Path) -> float:
    """Seconds the project's table reader takes to read the file (no filtering)."""
    out = subprocess.run(
        [sys.executable, "-c", _READ_ONLY, str(path)], capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip())


def time_loadtxt(path: Path) -> float:
    """Seconds numpy.loadtxt takes to read the file (in a child, so RSS stays ours)."""
    code = (
        "import time, numpy as np, sys; s = time.perf_counter(); "
        f"np.loadtxt({str(path)!r}, delimiter=',', skiprows=1); "
        "print(time.perf_counter() - s)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def filterpy_seconds_per_step(steps: int = 20_000, seed: int = 1) -> float:
    """FilterPy KalmanFilter predict+update, seconds per sample per filter-axis."""
    from filterpy.kalman import KalmanFilter

    rng = np.random.default_rng(seed)
    y = np.cumsum(rng.normal(0, 0.01, steps))
    kf = KalmanFilter(dim_x=1, dim_z=1)
    kf.F[:] = 1.0
    kf.H[:] = 1.0
    kf.R *= 1e-4
    kf.Q[:] = 1e-4  # q Δt² at 100 Hz, q = 1
    start = time.perf_counter()
    for v in y:
        kf.predict()
        kf.update(v)
    return (time.perf_counter() - start) / steps


def ours_filter_seconds(rows: int, seed: int = 2) -> float:
    """Our FilterBank alone (default filters, 2 axes) on ``rows`` samples, in 65536 chunks."""
    from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec

    rng = np.random.default_rng(seed)
    bank = FilterBank(
        ModelSpec(name="velocity", n_axes=2), FilterConfig.parse_list("kf,afkf1,afkf2")
    )
    dt = np.full(65536, 0.01)
    y = np.cumsum(rng.normal(0, 0.01, (65536, 2)), axis=0)
    bank.process(dt[:100], y[:100])  # compile / warm up
    bank.reset()
    start = time.perf_counter()
    done = 0
    while done < rows:
        n = min(65536, rows - done)
        bank.process(dt[:n], y[:n])
        done += n
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[1_000_000, 4_000_000])
    ap.add_argument("--dir", type=Path, default=None, help="where to put the recordings")
    ap.add_argument("--keep", action="store_true", help="keep the generated files")
    ap.add_argument(
        "--repeat", type=int, default=1, help="runs of each timing; the fastest is shown"
    )
    opts = ap.parse_args()
    workdir = opts.dir or Path(tempfile.mkdtemp(prefix="imu-bench-"))
    workdir.mkdir(parents=True, exist_ok=True)
    per_step_fp = filterpy_seconds_per_step()
    print(f"FilterPy KalmanFilter: {per_step_fp * 1e6:.1f} µs per predict+update")
    rss = {}
    for rows in opts.rows:
        path = workdir / f"rec_{rows}.csv"
        if not path.exists():
            t0 = time.perf_counter()
            generate(path, rows)
            print(
                f"generated {path} ({path.stat().st_size / 1e6:.0f} MB) in "
                f"{time.perf_counter() - t0:.1f} s"
            )
        print(f"\n== {rows:,} rows ==")
        reps = range(max(1, opts.repeat))
        t_load = min(time_loadtxt(path) for _ in reps)
        t_reader = min(time_reader(path) for _ in reps)
        wall, peak, rc = min(run_child(["--batch", str(path), "-q"]) for _ in reps)
        out = workdir / f"est_{rows}.csv"
        wall_out, peak_out, rc_out = run_child(["--batch", str(path), "-q", "--out", str(out)])
        t_filter = ours_filter_seconds(rows)
        t_fp = per_step_fp * rows * 6  # 3 filters × 2 axes
        rss[rows] = peak
        print(f"numpy.loadtxt (read only)      {t_load:8.2f} s")
        print(
            f"table reader alone             {t_reader:8.2f} s  = "
            f"{t_reader / t_load:5.2f} × loadtxt"
        )
        print(
            f"imu-tui --batch                {wall:8.2f} s  = {wall / t_load:5.2f} × loadtxt "
            f"(target ≤ 2)  peak RSS {peak:6.0f} MB  rc={rc}"
        )
        print(
            f"imu-tui --batch --out          {wall_out:8.2f} s  = {wall_out / t_load:5.2f} × "
            f"loadtxt  peak RSS {peak_out:6.0f} MB  rc={rc_out}"
        )
        print(f"our FilterBank alone (3 × 2)   {t_filter:8.2f} s")
        print(
            f"FilterPy same filtering (est.) {t_fp:8.2f} s  = {t_fp / wall:6.1f} × our --batch "
            f"(target ≥ 30), {t_fp / t_filter:7.1f} × our FilterBank"
        )
        if not opts.keep:
            out.unlink(missing_ok=True)
    if len(rss) >= 2:
        small, big = min(rss), max(rss)
        print(
            f"\npeak RSS {big:,} rows / {small:,} rows = {rss[big] / rss[small]:.2f} "
            f"(target ≤ 1.2), {rss[big]:.0f} MB (target < 300 MB)"
        )
    if not opts.keep and opts.dir is None:
        for p in workdir.iterdir():
            p.unlink()
        workdir.rmdir()
    return 0


if __name__ == "__main__":
    sys.exit(main())
