"""Throughput and memory of ``imu-tui --batch`` beside ``numpy.loadtxt`` and FilterPy.

On recordings shaped like real ones (``shapes.py``: 7 columns ``t_s``, accel,
gyro, 100 Hz with host-clock Δt jitter; 1M and 4M rows by default), prints for
both installs -- numba (the default install) and ``IMU_TUI_NO_NUMBA=1`` (the
uncompiled loops, what a platform without numba wheels runs) -- measured in one
run:

- ``numpy.loadtxt`` of the file (the I/O floor) and ``imu-tui --batch FILE -q``
  (default filters kf,afkf1,afkf2 on x,y) as subprocesses, wall time and the
  child's peak RSS (VmHWM), as the ratio ours / loadtxt;
- the same with ``--out`` (estimates CSV written) as the ratio to the run without;
- FilterPy's ``KalmanFilter`` (one predict + update per sample per filter-axis,
  timed on a subset and scaled to 6 filter-axes × rows) beside our FilterBank
  doing the same and beside the whole ``--batch``;
- the estimates formatter (``numfmt``, compiled) against Python's ``%`` (what it
  must equal byte for byte), ns per value, on the estimates ``--out`` writes for a
  100k-row recording.

Every figure is the median of ``--repeat`` alternating runs (ours, then the peer,
in turn), so a load change on a shared machine hits both. The uncompiled install
is timed on files up to ``--plain-rows`` rows (it runs about 1 µs per filter
step). Figures only: nothing is asserted.

    python benchmarks/batch_throughput.py [--rows 1000000 4000000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from shapes import write_recording  # noqa: E402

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
_LOADTXT = (
    "import sys, numpy as np\n"
    "np.loadtxt(sys.argv[1], delimiter=',', skiprows=1)\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]\n"
    "sys.stderr.write(f'VmHWM {hwm}\\n')\n"
)
INSTALLS = {"numba": {}, "plain": {"IMU_TUI_NO_NUMBA": "1"}}


def child(code: str, args: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, peak RSS MB) of ``python -c code ARGS`` in a fresh interpreter."""
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", code, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, **env},
    )
    wall = time.perf_counter() - start
    err = proc.stderr.decode()
    if proc.returncode != 0:
        raise SystemExit(f"failed ({proc.returncode}): {' '.join(args)}\n{err}")
    hwm = [x for x in err.splitlines() if x.startswith("VmHWM")]
    return wall, float(hwm[-1].split()[1]) / 1024.0


def filterpy_step_seconds(steps: int, seed: int = 1) -> float:
    """FilterPy KalmanFilter predict+update on one axis: seconds per step."""
    from filterpy.kalman import KalmanFilter

    y = np.cumsum(np.random.default_rng(seed).normal(0, 0.01, steps))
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


def bank_step_seconds(steps: int, seed: int = 2) -> float:
    """Our FilterBank (velocity, 2 axes, kf,afkf1,afkf2, host-clock Δt) per filter
    step, in 65536-row chunks as --batch feeds it."""
    from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec

    rng = np.random.default_rng(seed)
    bank = FilterBank(ModelSpec("velocity", n_axes=2), FilterConfig.parse_list("kf,afkf1,afkf2"))
    dt = 0.01 + np.abs(rng.normal(0, 3e-4, 65536))
    y = np.cumsum(rng.normal(0, 0.01, (65536, 2)), axis=0)
    bank.process(dt[:100], y[:100])  # compile / warm up
    bank.reset()
    rows = max(1, steps // 6)
    start = time.perf_counter()
    for lo in range(0, rows, 65536):
        n = min(65536, rows - lo)
        bank.process(dt[:n], y[:n])
    return (time.perf_counter() - start) / (rows * 6)


def formatter_ns(workdir: Path, reps: int, rows: int = 100_000) -> tuple[float, float, int]:
    """(ns per value of numfmt's compiled formatter, of Python's %, columns) on the
    estimates CSV of a ``rows``-row recording (default filters); alternating runs."""
    from imu_tui.numfmt import ColumnFormatter

    rec, est = workdir / f"fmt_{rows}.csv", workdir / f"fmt_{rows}_est.csv"
    write_recording(rec, rows, seed=3)
    child(_CHILD, ["--batch", str(rec), "-q", "--out", str(est)], {})
    with open(est) as fh:
        header = fh.readline().strip().split(",")
    table = np.loadtxt(est, delimiter=",", skiprows=1, ndmin=2)
    rec.unlink()
    est.unlink()
    precisions = [15 if name == "t_s" else 10 for name in header]  # estimate_columns'
    cols = np.ascontiguousarray(table.T)
    formatter = ColumnFormatter(precisions)
    formatter.write(cols[:, :100], lambda piece: None)  # compiled code loaded
    row = ",".join(f"%.{p}g" for p in precisions) + "\n"
    ours, pct = [], []
    for _ in range(reps):
        start = time.perf_counter()
        formatter.write(cols, lambda piece: None)
        ours.append(time.perf_counter() - start)
        start = time.perf_counter()
        for lo in range(0, table.shape[0], 4096):  # as the uncompiled writer does
            block = table[lo : lo + 4096]
            (row * block.shape[0]) % tuple(block.ravel().tolist())
        pct.append(time.perf_counter() - start)
    return median(ours) / table.size * 1e9, median(pct) / table.size * 1e9, table.shape[1]


def median(values: list[float]) -> float:
    return statistics.median(values)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[1_000_000, 4_000_000])
    ap.add_argument("--repeat", type=int, default=3, help="alternating runs; medians shown")
    ap.add_argument("--plain-rows", type=int, default=1_000_000, help="largest file timed plain")
    ap.add_argument("--dir", type=Path, default=None, help="where to put the recordings")
    opts = ap.parse_args()
    workdir = opts.dir or Path(tempfile.mkdtemp(prefix="imu-bench-"))
    workdir.mkdir(parents=True, exist_ok=True)
    reps = max(1, opts.repeat)
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} cores")
    fp, ours = [], []
    for _ in range(reps):  # alternating: ours, then FilterPy
        ours.append(bank_step_seconds(600_000))
        fp.append(filterpy_step_seconds(20_000))
    t_fp, t_bank = median(fp), median(ours)
    print(
        f"filter step (velocity, kf/afkf1/afkf2, numba): ours {t_bank * 1e9:.0f} ns, FilterPy "
        f"KalmanFilter {t_fp * 1e6:.1f} µs = {t_fp / t_bank:.0f}× ours"
    )
    f_ours, f_pct, n_cols = formatter_ns(workdir, reps)
    print(
        f"estimates formatter ({n_cols} columns, numba): ours {f_ours:.1f} ns/value, "
        f"Python's % {f_pct:.0f} ns/value = {f_pct / f_ours:.0f}× ours"
    )
    for rows in opts.rows:
        path = workdir / f"rec7_{rows}.csv"
        if not path.exists():
            write_recording(path, rows)
        out = workdir / f"est_{rows}.csv"
        size = path.stat().st_size / 1e6
        print(f"\n== {rows:,} rows ({size:.0f} MB, 7 columns, host-clock Δt), medians of {reps} ==")
        installs = [k for k in INSTALLS if k == "numba" or rows <= opts.plain_rows]
        times: dict[str, list[tuple[float, float]]] = {"loadtxt": []}
        for _ in range(reps):
            for name in installs:  # ours, then the peer, in turn
                env = INSTALLS[name]
                times.setdefault(name, []).append(child(_CHILD, ["--batch", str(path), "-q"], env))
                times["loadtxt"].append(child(_LOADTXT, [str(path)], {}))
                args = ["--batch", str(path), "-q", "--out", str(out)]
                times.setdefault(name + " --out", []).append(child(_CHILD, args, env))
                out.unlink(missing_ok=True)
        wall = {k: median([w for w, _ in v]) for k, v in times.items()}
        rss = {k: median([r for _, r in v]) for k, v in times.items()}
        load = wall["loadtxt"]
        print(f"numpy.loadtxt (read only)          {load:7.2f} s  RSS {rss['loadtxt']:5.0f} MB")
        for name in installs:
            w, wo = wall[name], wall[name + " --out"]
            fp_total = t_fp * rows * 6
            print(
                f"imu-tui --batch ({name:5})          {w:7.2f} s = {w / load:5.2f}× loadtxt  "
                f"RSS {rss[name]:5.0f} MB; FilterPy's filtering alone {fp_total:.0f} s = "
                f"{fp_total / w:.1f}× ours"
            )
            print(
                f"imu-tui --batch --out ({name:5})    {wo:7.2f} s = {wo / w:5.2f}× without --out "
                f"({wo / load:.2f}× loadtxt)  RSS {rss[name + ' --out']:5.0f} MB"
            )
    if opts.dir is None:
        for p in workdir.iterdir():
            p.unlink()
        workdir.rmdir()
    return 0


if __name__ == "__main__":
    sys.exit(main())
