"""``imu-tui --emulate (--listen HOST:PORT | --pty)``: the simulated board as a device.

The face of ``imu_tui.io.emulator`` on the command line: the options checked, the
seeded simulator as the sample source (``simulated_emulator``), served on a pty or
a TCP socket until ``--duration``, a signal or Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import tty

from imu_tui.errors import UsageError
from imu_tui.io.emulator import (
    DEFAULT_RATE_HZ,
    FORMAT_PROFILE,
    MAX_RATE_HZ,
    Emulator,
    Link,
    listen_socket,
    serve_tcp,
)
from imu_tui.units import STANDARD_GRAVITY


def simulated_emulator(
    fmt: str = "lsm6",
    rate_hz: float = DEFAULT_RATE_HZ,
    scenario: str = "bench",
    seed: int = 0,
    sensor: str | None = None,
    garbage: float = 0.0,
    gravity: float = STANDARD_GRAVITY,
) -> Emulator:
    """An emulator printing the seeded simulator's ``scenario`` as ``fmt`` lines at
    ``rate_hz`` Hz (the sensor profile: ``sensor``, else the format's board)."""
    from imu_tui.simulation import SensorModel, Simulator

    if not 0 < rate_hz <= MAX_RATE_HZ:  # before the simulator is built
        raise ValueError(f"rate_hz must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz}")
    profile = sensor or FORMAT_PROFILE[fmt]
    sim = Simulator(scenario, rate_hz, seed, sensor=SensorModel(profile=profile), gravity=gravity)
    return Emulator(sim, fmt, rate_hz, seed, garbage=garbage)


def _parse_listen(spec: str) -> tuple[str, int]:
    host, sep, port = spec.rpartition(":")
    if not sep or not port.isdigit() or int(port) > 65535:
        raise UsageError(f"--listen must be HOST:PORT (port 0-65535), got {spec!r}")
    return host or "127.0.0.1", int(port)


def _say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(f"imu-tui emulate: {text}", file=sys.stderr, flush=True)


def _serve_pty(emu: Emulator, args: argparse.Namespace, deadline: float | None) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no CR/LF translation: bytes as a USB CDC device sends them
    path = os.ttyname(slave)
    print(path, flush=True)
    _say(args, f"{emu.fmt} at {emu.rate_hz:g} Hz on {path} (connect with --port {path})")
    link = Link(master)
    emu.stats.clients = 1
    until = deadline
    if args.drop_after is not None:
        drop_at = time.monotonic() + args.drop_after
        until = drop_at if until is None else min(until, drop_at)
    try:
        emu.serve(link, until)
    finally:
        os.close(master)  # the client sees what an unplugged board gives: EIO
        os.close(slave)


def _serve_tcp(emu: Emulator, args: argparse.Namespace, deadline: float | None) -> None:
    host, port = _parse_listen(args.listen)
    try:
        server, url = listen_socket(host, port)
    except OSError as exc:
        raise OSError(f"--listen {args.listen}: {exc}") from None
    print(url, flush=True)
    _say(args, f"{emu.fmt} at {emu.rate_hz:g} Hz on {url} (connect with --port {url})")
    serve_tcp(emu, server, deadline, args.drop_after, say=lambda text: _say(args, text))


def run(args: argparse.Namespace) -> int:
    """``imu-tui --emulate (--listen HOST:PORT | --pty) [--format F] [--rate HZ]
    [--scenario S] [--seed N] [--sensor P] [--garbage RATE] [--drop-after S] [--duration S]``."""
    rate = DEFAULT_RATE_HZ if args.rate is None else float(args.rate)
    if not 0 < rate <= MAX_RATE_HZ:
        raise UsageError(f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz for --emulate, got {rate:g}")
    if not 0 <= args.garbage <= 1:
        raise UsageError(f"--garbage must be a fraction in [0, 1], got {args.garbage:g}")
    if args.drop_after is not None and not args.drop_after > 0:
        raise UsageError(f"--drop-after must be > 0 s, got {args.drop_after:g}")
    from imu_tui.simulation import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise UsageError(f"--scenario must be one of {', '.join(SCENARIOS)}, got {args.scenario!r}")
    try:
        emu = simulated_emulator(
            args.format,
            rate,
            args.scenario,
            args.seed,
            sensor=args.sensor,
            garbage=args.garbage,
            gravity=args.gravity,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None

    def _stop(signum, frame):  # noqa: ARG001
        emu.stopping = True

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop)
    deadline = None if args.duration is None else time.monotonic() + args.duration
    try:
        if args.pty:
            _serve_pty(emu, args, deadline)
        else:
            _serve_tcp(emu, args, deadline)
    except KeyboardInterrupt:
        pass
    st = emu.stats
    _say(
        args,
        f"sent {st.sent} lines to {st.clients} client(s); {st.corrupted} corrupted "
        f"(--garbage), {st.dropped} dropped (reader too slow or absent)",
    )
    return 0
