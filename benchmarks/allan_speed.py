"""Allan deviation speed and memory: ``imu-tui --allan`` beside loadtxt + allantools.

Two measurements, figures only (nothing is asserted):

1. **Whole process.** A 7-column static recording shaped like a real one
   (``t_s`` from a host clock with jittered Δt, ``ax..az_mps2``, ``gx..gz_radps``;
   seeded white noise plus a bias random walk; default 2,000,000 rows at 100 Hz)
   is written once. Then, in turn (ours, then the peer, ``--runs`` times each):

   - ours: ``python -m imu_tui --allan FILE --json`` (read, still test, six
     channels' overlapping ADEV, noise fit, JSON);
   - the peer: ``python -c`` ``numpy.loadtxt`` of the file and allantools'
     ``oadev(y, rate, data_type="freq", taus="octave")`` of the same six columns.

   Printed: the median wall time of each, their ratio (target <= 1.2), and each
   process's peak RSS (``os.wait4``) beside the size of the data itself
   (rows × 7 columns × 8 bytes; target <= 2×). Also ``--calibrate FILE --out``
   on the same file (one pose: read, still test, bias-only fit) beside
   ``numpy.loadtxt`` alone, the same way.

2. **The maths alone**, in this process: our ``allan_deviation`` of one axis and
   of three beside allantools' ``oadev`` (median of ``--runs``), and the largest
   relative difference of the two results.

    python benchmarks/allan_speed.py [--rows 2000000] [--rate 100] [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import allantools
import numpy as np

from imu_tui.calibration.allan import allan_deviation

G0 = 9.80665
LOADTXT = """
import sys, numpy as np
np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
"""
PEER = """
import sys, numpy as np, allantools
d = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
rate = 1.0 / float(np.median(np.diff(d[:, 0])))
for k in range(1, 7):
    allantools.oadev(d[:, k], rate=rate, data_type="freq", taus="octave")
"""


def simulate(rows: int, rate: float) -> np.ndarray:
    """(rows, 7): host-clock time, accelerometer (m/s^2) and gyro (rad/s) at rest."""
    rng = np.random.default_rng(0)
    dt = 1.0 / rate
    t = np.arange(rows) * dt + rng.normal(0.0, 0.05 * dt, rows)  # host jitter
    t = np.maximum.accumulate(t - t[0])
    white = rng.normal(0.0, 90e-6 * G0 / np.sqrt(dt), (rows, 3))
    walk = np.cumsum(rng.normal(0.0, 5e-5 * np.sqrt(dt), (rows, 3)), axis=0)
    accel = np.array([0.02, -0.03, G0]) + white + walk
    gyro = np.array([1e-3, -2e-3, 5e-4]) + rng.normal(0.0, 1e-4 / np.sqrt(dt), (rows, 3))
    return np.column_stack([t, accel, gyro])


def write_csv(path: Path, data: np.ndarray) -> None:
    header = "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps"
    np.savetxt(path, data, fmt=["%.6f"] + ["%.7g"] * 6, delimiter=",", header=header, comments="")


# Each child reports its own peak RSS (VmHWM of /proc/self/status, which exec resets;
# getrusage's ru_maxrss would include the forked copy of this process) at exit.
HWM = """
import atexit, os, runpy, sys
def _hwm():
    with open("/proc/self/status") as f:
        kib = next(line.split()[1] for line in f if line.startswith("VmHWM"))
    os.write(2, f"\\nVmHWM {kib}\\n".encode())
atexit.register(_hwm)
what, sys.argv = sys.argv[1], sys.argv[1:]
if what == "-m":
    sys.argv = sys.argv[1:]
    runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
else:
    exec(compile(what, "<peer>", "exec"))
"""


def run(args: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of one child ``python`` with ``args`` (``["-m", module,
    ...]`` or ``[code, ...]``), its stdout discarded."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", HWM, *args], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{args[:3]} failed ({proc.returncode}): {proc.stderr[-500:]}")
    kib = [line.split()[1] for line in proc.stderr.splitlines() if line.startswith("VmHWM")]
    return wall, float(kib[-1]) / 1024.0


def summary(runs: list[tuple[float, float]]) -> tuple[float, float]:
    """(median wall s, largest peak RSS MiB) of a list of runs."""
    return statistics.median(w for w, _ in runs), max(r for _, r in runs)


def median_time(runs: int, fn) -> tuple[float, object]:
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def whole_process(rows: int, rate: float, runs: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "static.csv"
        write_csv(path, simulate(rows, rate))
        size = path.stat().st_size / 2**20
        data_mib = rows * 7 * 8 / 2**20
        ours_cmd = ["-m", "imu_tui", "--allan", str(path), "--json", "--quiet"]
        peer_cmd = [PEER, str(path)]
        cal_cmd = ["-m", "imu_tui", "--calibrate", str(path), "--quiet",
                   "--out", str(Path(tmp) / "cal.json")]  # fmt: skip
        load_cmd = [LOADTXT, str(path)]
        ours, peer, cal, load = [], [], [], []
        for _ in range(runs):  # alternating: ours, then the peer, in turn
            ours.append(run(ours_cmd))
            peer.append(run(peer_cmd))
            cal.append(run(cal_cmd))
            load.append(run(load_cmd))
    t_ours, rss_ours = summary(ours)
    t_peer, rss_peer = summary(peer)
    t_cal, rss_cal = summary(cal)
    t_load, rss_load = summary(load)
    print(f"whole process, {rows:,} rows x 7 columns at {rate:g} Hz, median of {runs} alternating")
    print(f"  data itself: {data_mib:.0f} MiB as float64 ({size:.0f} MiB of text)")
    print(f"{'':40} {'wall s':>8} {'peak RSS MiB':>13} {'RSS / data':>11}")
    print(f"{'imu-tui --allan FILE --json':40} {t_ours:8.2f} {rss_ours:13.0f} "
          f"{rss_ours / data_mib:11.2f}")  # fmt: skip
    print(f"{'loadtxt + allantools oadev x 6':40} {t_peer:8.2f} {rss_peer:13.0f} "
          f"{rss_peer / data_mib:11.2f}")  # fmt: skip
    print(f"{'imu-tui --calibrate FILE --out CAL.json':40} {t_cal:8.2f} {rss_cal:13.0f} "
          f"{rss_cal / data_mib:11.2f}")  # fmt: skip
    print(f"{'numpy.loadtxt':40} {t_load:8.2f} {rss_load:13.0f} {rss_load / data_mib:11.2f}")
    print(f"  --allan / (loadtxt + allantools): {t_ours / t_peer:.2f} (target <= 1.2)")
    print(f"  --calibrate / loadtxt: {t_cal / t_load:.2f}")


def maths_only(rows: int, rate: float, runs: int) -> None:
    y = simulate(rows, rate)[:, 1:4]
    x_axis = np.ascontiguousarray(y[:, 0])
    t_ours1, ours1 = median_time(runs, lambda: allan_deviation(x_axis, rate))
    t_ours3, _ = median_time(runs, lambda: allan_deviation(y, rate))
    t_at, ref = median_time(
        runs, lambda: allantools.oadev(x_axis, rate=rate, data_type="freq", taus="octave")
    )
    taus, dev, _, _ = ref  # type: ignore[misc]
    assert np.allclose(ours1.tau_s, taus)  # type: ignore[attr-defined]
    rel = float(np.max(np.abs(ours1.adev[:, 0] / dev - 1)))  # type: ignore[attr-defined]
    print(f"maths only, {rows:,} samples per axis, octave tau, median of {runs}")
    print(f"{'':40} {'seconds':>8} {'allantools/ours':>16}")
    print(f"{'ours, 1 axis':40} {t_ours1:8.3f} {t_at / t_ours1:16.2f}")
    print(f"{'allantools oadev, 1 axis':40} {t_at:8.3f} {1.0:16.2f}")
    print(f"{'ours, 3 axes':40} {t_ours3:8.3f} {3 * t_at / t_ours3:16.2f}")
    print(f"  tau points: {len(taus)}; largest relative difference from allantools: {rel:.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2_000_000)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-process", action="store_true", help="skip the whole-process runs")
    ns = ap.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"allantools {allantools.__version__}, {os.cpu_count()} CPUs"
    )
    if not ns.no_process:
        whole_process(ns.rows, ns.rate, ns.runs)
    maths_only(ns.rows, ns.rate, ns.runs)


if __name__ == "__main__":
    main()
