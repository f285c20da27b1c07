"""TUI under load: the emulator at 1000 Hz into the real TUI for 60 s.

    python benchmarks/tui_load.py [--seconds 60] [--rate 1000] [--headless] [--raw] [--window 120]

Starts ``imu-tui --emulate --listen 127.0.0.1:0 --rate 1000``, then the TUI
(``ImuApp`` on ``--port socket://...``) in a 120x40 tmux terminal (or headless
with ``--headless`` or without tmux), in the estimate view or (``--raw``) the raw
view, with a plot window of ``--window`` s (10), and prints:

- CPU of the TUI process over the run (all its threads: serial reader,
  pipeline thread, UI), % of one core (target < 30 %);
- plot frames drawn per second (each of the two plots) and redraw ticks;
- samples sent by the emulator vs received by the serial source vs shown by the
  UI (target: none lost; the emulator's own "dropped: reader too slow" too);
- RSS of the TUI process at 10 s and at the end (target: flat).

No peer library draws a TUI, so the comparison printed beside ours is the
redraw the ring buffer + decimation avoids: one plotext build of a 10 s window
at 1000 Hz (4 series) decimated to the plot width vs all the points.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def rss_mb() -> float:
    """Resident set size of this process, MB (from /proc/self/status)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def child(
    url: str,
    seconds: float,
    out: Path,
    headless: bool,
    redraw_hz: float,
    raw: bool = False,
    window_s: float = 10.0,
) -> None:
    """Run the TUI on ``url``; write phase1 (the measured run) and final (drained) JSON."""
    from imu_tui.cli import build_parser
    from imu_tui.tui.app import ImuApp
    from imu_tui.tui.widgets.plots import CountingPlot

    args = build_parser().parse_args(["--port", url] + (["--raw"] if raw else []))
    app = ImuApp(args, recordings=out.parent, redraw_hz=redraw_hz)
    app.window_s = window_s
    marks: dict = {}

    def poll() -> None:
        now = time.monotonic()
        if "t0" not in marks:
            if app.samples_seen == 0:
                return
            marks.update(
                t0=now,
                cpu0=cpu_s(),
                frames0=CountingPlot.frames,
                redraws0=app.redraws,
                samples0=app.samples_seen,
            )
            return
        el = now - marks["t0"]
        if "rss10" not in marks and el >= 10.0:
            marks["rss10"] = rss_mb()
        if el >= 10.0 * (len(marks.setdefault("rss_series", [])) + 1):
            marks["rss_series"].append(round(rss_mb(), 1))  # every 10 s
        if "phase1" not in marks and el >= seconds:
            marks["phase1"] = dict(
                seconds=el,
                cpu_s=cpu_s() - marks["cpu0"],
                frames=CountingPlot.frames - marks["frames0"],
                redraws=app.redraws - marks["redraws0"],
                rss10_mb=marks.get("rss10"),
                rss_end_mb=rss_mb(),
                rss_series_mb=list(marks.get("rss_series", [])),
                shown=app.samples_seen,
                batches=app.batches_seen,
            )
            out.with_suffix(".phase1.json").write_text(json.dumps(marks["phase1"]))
        if "phase1" in marks:  # the parent stops the emulator: drain, then report
            st = app.stats
            if st is not None and st.state in ("lost", "closed") and app.feeder is not None:
                src = app.feeder.source
                if (
                    app.samples_seen == src.stats.samples
                    and app.feeder.batches_posted == app.batches_seen
                ):
                    final = dict(
                        marks["phase1"],
                        shown_total=app.samples_seen,
                        received=src.stats.samples,
                        source_dropped=src.stats.dropped,
                        parse_errors=src.stats.parse_errors,
                        buffer_rows=app.buffer_rows,
                        buffer_mb=(app.table.nbytes + app.raw.nbytes) / 1e6,
                        history_rows=app.engine.history_len,
                    )
                    out.write_text(json.dumps(final))
                    app.exit(0)

    app.call_later(lambda: app.set_interval(0.1, poll))
    app.run(headless=headless)


def plot_build_ms(
    points: int, decimate_to: int | None = None, width: int = 110, height: int = 20, repeat: int = 5
) -> tuple[float, int]:
    """Median ms of one plotext build of 4 series of ``points`` samples, drawn
    whole or (``decimate_to`` columns) through the TUI's own ``decimate``;
    returns (ms, points drawn per series)."""
    from textual_plotext.plot import Plot

    from imu_tui.tui.buffers import decimate

    rng = np.random.default_rng(0)
    t = np.arange(points) / 1000.0
    ys = [np.cumsum(rng.standard_normal(points)) * 1e-2 for _ in range(4)]
    times, drawn = [], points
    for _ in range(repeat):
        p = Plot()
        p.plotsize(width, height)
        t0 = time.perf_counter()
        for y in ys:
            tx, yy = (t, y) if decimate_to is None else decimate(t, y, decimate_to)
            drawn = len(tx)
            p.plot(tx.tolist(), yy.tolist(), marker="braille")
        p.build()
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times)), drawn


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--headless", action="store_true", help="no tmux terminal")
    ap.add_argument("--redraw-hz", type=float, default=3.0, help="plot redraw rate (default 3)")
    ap.add_argument("--raw", action="store_true", help="the raw view (default: estimates)")
    ap.add_argument("--window", type=float, default=10.0, help="plot window, s (10, 30, 120)")
    ap.add_argument("--child", metavar="URL", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.child, a.seconds, Path(a.out), a.headless, a.redraw_hz, a.raw, a.window)
        return 0

    tmux = shutil.which("tmux")
    headless = a.headless or tmux is None
    work = Path(tempfile.mkdtemp(prefix="tui-load-"))
    out = work / "result.json"
    emu = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "imu_tui",
            "--emulate",
            "--listen",
            "127.0.0.1:0",
            "--rate",
            f"{a.rate:g}",
            "--seed",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = emu.stdout.readline().strip()
    cmd = (
        [
            sys.executable,
            os.path.abspath(__file__),
            "--child",
            url,
            "--seconds",
            f"{a.seconds:g}",
            "--out",
            str(out),
            "--redraw-hz",
            f"{a.redraw_hz:g}",
            "--window",
            f"{a.window:g}",
        ]
        + (["--headless"] if headless else [])
        + (["--raw"] if a.raw else [])
    )
    sock = f"tui-load-{os.getpid()}"
    try:
        if headless:
            subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        else:
            subprocess.run(
                [tmux, "-L", sock, "new-session", "-d", "-x", "120", "-y", "40", " ".join(cmd)],
                check=True,
            )
        deadline = time.monotonic() + a.seconds + 60
        phase1 = out.with_suffix(".phase1.json")
        while not phase1.exists():
            if time.monotonic() > deadline:
                raise SystemExit("the TUI did not report (is the emulator up?)")
            time.sleep(0.2)
        emu.send_signal(signal.SIGTERM)  # end of the stream: the TUI drains and reports
        _, err = emu.communicate(timeout=30)
        while not out.exists():
            if time.monotonic() > deadline:
                raise SystemExit("the TUI did not drain")
            time.sleep(0.2)
    finally:
        if emu.poll() is None:
            emu.kill()
        if not headless:
            subprocess.run([tmux, "-L", sock, "kill-server"], capture_output=True)
    r = json.loads(out.read_text())
    sent = dropped_emu = None
    for line in err.splitlines():
        if "sent " in line and " lines" in line:
            words = line.split()
            sent = int(words[words.index("sent") + 1])
            dropped_emu = int(words[words.index("dropped") - 1])
    secs = r["seconds"]
    print(
        f"TUI load: emulator {a.rate:g} Hz -> imu-tui --port {url} "
        f"({'headless' if headless else 'tmux 120x40'}, {'raw' if a.raw else 'estimate'} view, "
        f"{a.window:g} s window, plots at {a.redraw_hz:g} Hz), "
        f"{secs:.1f} s measured; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )
    print(f"  CPU of the TUI process: {100 * r['cpu_s'] / secs:.1f} % of one core (target < 30 %)")
    print(
        f"  plot frames: {r['frames'] / secs / 2:.1f} per second per plot; "
        f"redraw ticks {r['redraws'] / secs:.1f}/s; {r['batches'] / secs:.1f} batches/s"
    )
    print(
        f"  samples: sent {sent}, received {r['received']}, shown {r['shown_total']}, "
        f"lost {None if sent is None else sent - r['shown_total']} "
        f"(emulator dropped for a slow reader: {dropped_emu}; source queue dropped: "
        f"{r['source_dropped']}; parse errors: {r['parse_errors']})"
    )
    print(f"  RSS: {r['rss10_mb']:.1f} MB at 10 s, {r['rss_end_mb']:.1f} MB at {secs:.0f} s")
    print(f"  RSS every 10 s (MB): {r['rss_series_mb']}")
    print(
        f"  plot buffers: {r['buffer_rows']} rows ({r['buffer_mb']:.1f} MB, estimates + raw); "
        f"what-if input: {r['history_rows']} rows"
    )
    n = int(10 * a.rate)
    dec, k = plot_build_ms(n, decimate_to=(110 - 10) // 2)
    raw, _ = plot_build_ms(n)
    print(
        f"  one plot build, 4 series of a 10 s window at {a.rate:g} Hz: decimated "
        f"({k} points each) {dec:.1f} ms vs all {n} points {raw:.1f} ms (ratio {dec / raw:.3f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
