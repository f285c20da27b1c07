"""Serial throughput: ``--emulate`` at 1666 Hz -> ``--record`` for 30 s.

Prints lines sent vs recorded (target: zero lost), whether the recorded counts
are exactly the simulator's stream, and the recorder's CPU use (target: under
15 % of one core), beside a peer figure: a plain pyserial ``readline()`` loop
that writes the raw lines to a file (no parsing, no SI, no CSV), on the same
emulated stream. Usage::

    python benchmarks/serial_throughput.py [--duration 30] [--rate 1666] [--format lsm6]
"""

from __future__ import annotations

import argparse
import os
import re
import select
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

CMD = [sys.executable, "-m", "imu_tui"]

PEER = textwrap.dedent(
    """
    import sys, time, serial
    url, out, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
    ser = serial.serial_for_url(url, timeout=0.05)
    n = 0
    t_end = time.monotonic() + duration
    with open(out, "wb") as f:
        while time.monotonic() < t_end:
            line = ser.readline()
            if line.endswith(b"\\n"):
                f.write(b"%.6f," % time.monotonic() + line)
                n += 1
    print(n)
    """
)


def start_emulator(rate: float, fmt: str, seed: int) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [*CMD, "--emulate", "--listen", "127.0.0.1:0", "--rate", str(rate), "--format", fmt]
        + ["--seed", str(seed)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ready, _, _ = select.select([proc.stdout], [], [], 30)
    if not ready:
        proc.kill()
        raise SystemExit("emulator did not start")
    return proc, proc.stdout.readline().strip()


def stop_emulator(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    m = re.search(r"sent (\d+) lines", err)
    return int(m.group(1)) if m else -1


def _proc_cpu_s(pid: int) -> float:
    """CPU seconds (user + sys) a live process has used so far, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_child(
    args: list[str], settle_s: float = 2.0
) -> tuple[subprocess.CompletedProcess, float, float, float | None]:
    """Run a child; return (result, wall s, CPU s user+sys from wait4, steady-state
    CPU fraction measured from ``settle_s`` after the start to just before the end).
    The child writes little (stdout/stderr are read after it ends)."""
    t0 = time.monotonic()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(settle_s)
    c0, w0 = _proc_cpu_s(proc.pid), time.monotonic()
    c1, w1 = c0, w0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        c1, w1 = _proc_cpu_s(proc.pid), time.monotonic()
        time.sleep(0.1)
    wall = time.monotonic() - t0
    steady = (c1 - c0) / (w1 - w0) if w1 - w0 > 1.0 else None
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code
    result = subprocess.CompletedProcess(args, code, proc.stdout.read(), proc.stderr.read())
    return result, wall, usage.ru_utime + usage.ru_stime, steady


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0, help="seconds per run (default 30)")
    p.add_argument("--rate", type=float, default=1666.0, help="emulator line rate, Hz")
    p.add_argument("--format", default="lsm6", help="line format (default lsm6)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()

    from imu_tui.io.table import open_table
    from imu_tui.simulation import SensorModel, Simulator

    tmp = Path(tempfile.mkdtemp(prefix="imu-bench-"))
    out = tmp / "bench.csv"

    emu, url = start_emulator(a.rate, a.format, a.seed)
    rec, wall, cpu, steady = run_child(
        [*CMD, "--record", str(out), "--port", url, "--duration", str(a.duration), "-q"]
    )
    sent = stop_emulator(emu)
    if rec.returncode != 0:
        print(rec.stderr, file=sys.stderr)
        return 1
    chunks = list(open_table(str(out), extras=True))
    raw = np.concatenate([c.accel_raw for c in chunks])
    t = np.concatenate([c.t_s for c in chunks])
    meta_rows = len(raw)
    seq = np.loadtxt(out, delimiter=",", skiprows=1, usecols=1, dtype=np.int64)
    gaps = int(np.sum(np.diff(seq) - 1))
    profile = {"lsm6": "minimu9v5", "lsm303": "minimu9v2", "ahrs": "minimu9-ahrs"}.get(
        a.format, "si"
    )
    ref = Simulator("bench", a.rate, a.seed, sensor=SensorModel(profile=profile)).next(meta_rows)
    exact = bool(np.array_equal(raw, ref.accel_raw)) if a.format != "csv" else None
    dt = np.diff(t)

    emu, url = start_emulator(a.rate, a.format, a.seed)
    peer, peer_wall, peer_cpu, peer_steady = run_child(
        [sys.executable, "-c", PEER, url, str(tmp / "peer.txt"), str(a.duration)]
    )
    peer_sent = stop_emulator(emu)
    peer_lines = int(peer.stdout.strip() or 0)

    ours_pct = 100 * cpu / wall
    peer_pct = 100 * peer_cpu / peer_wall
    print(
        f"serial throughput: --emulate {a.format} at {a.rate:g} Hz over socket://, {a.duration:g} s"
    )
    print(f"  emulator lines sent        {sent}")
    print(f"  --record rows written      {meta_rows}  (seq gaps {gaps}; sent - recorded =")
    print(f"                             {sent - meta_rows} in flight at the stop)")
    print(f"  rows equal to the simulator stream: {exact}")
    print(
        f"  recorded rate              {meta_rows / (t[-1] - t[0]):.1f} Hz; t_s step median "
        f"{1e3 * np.median(dt):.3f} ms, min {1e3 * dt.min():.3f} ms, max {1e3 * dt.max():.1f} ms"
    )
    print(
        f"  recorder CPU               {cpu:.2f} s in {wall:.1f} s = {ours_pct:.1f} % of one core"
        f" (target < 15 %)"
    )
    print(
        f"  peer: pyserial readline()  {peer_lines} of {peer_sent} lines, raw text only: "
        f"{peer_cpu:.2f} s = {peer_pct:.1f} % of one core"
    )
    if steady is not None and peer_steady is not None:
        print(
            f"  steady state (after 2 s)   ours {100 * steady:.1f} %, peer "
            f"{100 * peer_steady:.1f} % of one core; ratio {steady / peer_steady:.2f}"
        )
    print(f"  CPU ratio ours / peer      {ours_pct / peer_pct:.2f} (whole runs, with start-up)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
