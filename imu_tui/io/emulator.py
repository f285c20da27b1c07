"""``imu-tui --emulate``: the simulated IMU served as a device.

The seeded ``Simulator`` stream is printed as the exact lines of the Pololu
example sketches (``--format``), with their CRLF endings, paced in real time
at ``--rate`` Hz (up to 1666, the LSM6's fastest useful output rate):

- ``lsm6``:   ``A: %6d %6d %6d    G: %6d %6d %6d``   (profile minimu9v5)
- ``lsm303``: ``A: %6d %6d %6d    M: %6d %6d %6d``   (minimu9v2; accelerometer
  left-aligned 12-bit as the registers read, a constant earth field + noise on M)
- ``l3g``:    ``G X: %d Y: %d Z: %d``                (minimu9v2 gyro)
- ``ahrs``:   ``!ANG:%.2f,%.2f,%.2f,AN:g0,g1,g2,a0,a1,a2,m0,m1,m2`` (minimu9-ahrs;
  roll/pitch from the accelerometer, yaw from the integrated z gyro, degrees;
  after the sketch's banner ``Pololu MinIMU-9 + Arduino AHRS``)
- ``csv``:    ``ax,ay,az,gx,gy,gz`` in m/s^2 and rad/s (profile si)

Links: ``--pty`` makes a pseudo-terminal and prints its slave path as the first
stdout line; ``--listen HOST:PORT`` serves one TCP client at a time (port 0
picks a free one) and prints ``socket://HOST:PORT``; either way the first line
is what to pass to ``--port``. The stream continues where it left off when the
next client connects (the simulator advances only while a client is served
over TCP). Writes never block the pacing: bytes a slow or absent reader does
not take wait in a bounded buffer; beyond it whole lines are dropped and
counted. Fault injection: ``--garbage RATE`` replaces that fraction of lines
with random bytes, a cut line or a flipped bit; ``--drop-after S`` drops the
link once, S seconds after the first client connected (pty: closes it and
exits). The summary on stderr at the end gives lines sent, corrupted, dropped.
"""

from __future__ import annotations

import os
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_RATE_HZ = 1666.0
DEFAULT_RATE_HZ = 100.0
TICK_S = 0.005  # pacing: lines due are written at least every 5 ms ...
MIN_SLEEP_S = 0.002  # ... and at most every 2 ms (a USB serial bridge sends in frames)
MAX_PENDING = 256 * 1024  # bytes waiting for a slow reader before lines are dropped
BOOT_S = 0.1  # TCP: delay between a client's connect and the first line, s
AHRS_BANNER = b"Pololu MinIMU-9 + Arduino AHRS\r\n"

FORMAT_PROFILE = {
    "lsm6": "minimu9v5",
    "lsm303": "minimu9v2",
    "l3g": "minimu9v2",
    "ahrs": "minimu9-ahrs",
    "csv": "si",
}
_TEMPLATE = {
    "lsm6": "A: %6d %6d %6d    G: %6d %6d %6d\r\n",
    "lsm303": "A: %6d %6d %6d    M: %6d %6d %6d\r\n",
    "l3g": "G X: %d Y: %d Z: %d\r\n",
    "ahrs": "!ANG:%.2f,%.2f,%.2f,AN:%d,%d,%d,%d,%d,%d,%d,%d,%d\r\n",
    "csv": "%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\r\n",
}
# earth field as an LSM303DLHC prints it at ±1.3 gauss (1100 LSB/gauss xy, 980 z):
# about 0.2 gauss north and 0.45 gauss down, board flat
_MAG_COUNTS = np.array([220.0, 15.0, -441.0])


class LineFormatter:
    """SimChunk -> the bytes a board running the sketch of ``fmt`` prints.

    Keeps the little state a sketch has (the AHRS yaw integral, the magnetometer
    noise generator), so consecutive chunks continue each other.
    """

    def __init__(self, fmt: str, rate_hz: float, seed: int = 0) -> None:
        if fmt not in _TEMPLATE:
            raise ValueError(f"fmt must be one of {', '.join(_TEMPLATE)}, got {fmt!r}")
        self.fmt = fmt
        self.dt = 1.0 / rate_hz
        self.yaw_deg = 0.0
        self._rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(7)[6])

    def _mag(self, n: int) -> np.ndarray:
        return np.rint(_MAG_COUNTS + 3.0 * self._rng.standard_normal((n, 3)))

    def lines(self, chunk) -> list[bytes]:
        """One CRLF-terminated line per sample of ``chunk`` (a SimChunk)."""
        n = len(chunk)
        if n == 0:
            return []
        a_raw = np.asarray(chunk.accel_raw)
        g_raw = np.asarray(chunk.gyro_raw)
        if self.fmt == "lsm6":
            cols = np.hstack([a_raw, g_raw])
        elif self.fmt == "lsm303":
            cols = np.hstack([a_raw, self._mag(n)])
        elif self.fmt == "l3g":
            cols = g_raw
        elif self.fmt == "ahrs":
            a = chunk.accel_mps2
            roll = np.degrees(np.arctan2(a[:, 1], a[:, 2]))
            pitch = np.degrees(np.arctan2(-a[:, 0], np.hypot(a[:, 1], a[:, 2])))
            yaw = self.yaw_deg + np.cumsum(np.degrees(chunk.gyro_radps[:, 2]) * self.dt)
            self.yaw_deg = float(yaw[-1])
            yaw = (yaw + 180.0) % 360.0 - 180.0
            cols = np.hstack([roll[:, None], pitch[:, None], yaw[:, None], g_raw, a_raw])
            cols = np.hstack([cols, self._mag(n)])
        else:  # csv: SI values
            cols = np.hstack([chunk.accel_mps2, chunk.gyro_radps])
        template = _TEMPLATE[self.fmt]
        values = cols.astype(float).tolist()
        if self.fmt != "csv" and self.fmt != "ahrs":
            values = [[int(v) for v in row] for row in values]
        elif self.fmt == "ahrs":
            values = [row[:3] + [int(v) for v in row[3:]] for row in values]
        return [(template % tuple(row)).encode("ascii") for row in values]


def corrupt(lines: list[bytes], rate: float, rng: np.random.Generator) -> tuple[list[bytes], int]:
    """Replace a fraction ``rate`` of lines by garbage; returns (lines, count corrupted).

    Three kinds, equally likely: random bytes (NUL and non-UTF-8 included, no
    newline), the line cut short (a lost byte run), one bit of the line flipped.
    """
    if rate <= 0 or not lines:
        return lines, 0
    hit = np.flatnonzero(rng.random(len(lines)) < rate)
    out = list(lines)
    for i in hit:
        kind = rng.integers(3)
        line = out[i]
        if kind == 0:
            junk = bytes(rng.integers(0, 256, int(rng.integers(1, 60)), dtype=np.uint8))
            out[i] = junk.replace(b"\n", b"") + b"\r\n"
        elif kind == 1:
            out[i] = line[: int(rng.integers(0, max(1, len(line) - 2)))] + b"\r\n"
        else:
            body = bytearray(line[:-2])
            if body:
                j = int(rng.integers(len(body)))
                body[j] ^= 1 << int(rng.integers(7))
            out[i] = bytes(body) + b"\r\n"
    return out, len(hit)


@dataclass
class EmulatorStats:
    """Counters of one emulator run (lines are whole CRLF lines)."""

    produced: int = 0  # lines formatted (samples taken from the simulator)
    sent: int = 0  # lines handed completely to the link
    corrupted: int = 0  # of the produced lines, replaced by garbage
    dropped: int = 0  # lines discarded because the reader did not keep up
    clients: int = 0


class Link:
    """A non-blocking byte sink (pty master or TCP socket) with a bounded buffer."""

    def __init__(self, fd: int, sock: socket.socket | None = None) -> None:
        self.fd = fd
        self.sock = sock
        self.pending = bytearray()
        self.pending_lines = 0
        os.set_blocking(fd, False)

    def queue(self, lines: list[bytes], stats: EmulatorStats) -> None:
        for line in lines:
            if len(self.pending) + len(line) > MAX_PENDING:
                stats.dropped += 1
                continue
            self.pending += line
            self.pending_lines += 1

    def pump(self, stats: EmulatorStats) -> None:
        """Write what the link takes now; raises OSError when the peer is gone."""
        while self.pending:
            try:
                if self.sock is not None:
                    n = self.sock.send(self.pending)
                else:
                    n = os.write(self.fd, self.pending)
            except BlockingIOError:
                return
            done = self.pending[:n].count(b"\n")
            stats.sent += done
            self.pending_lines -= done
            del self.pending[:n]
            if n == 0:
                return

    def peer_closed(self) -> bool:
        """TCP: the client hung up (EOF or reset). A pty never reports this."""
        if self.sock is None:
            return False
        ready, _, _ = select.select([self.sock], [], [], 0)
        if not ready:
            return False
        try:
            data = self.sock.recv(4096)
        except BlockingIOError:
            return False
        except OSError:
            return True
        return data == b""  # anything the client sends is ignored


class Emulator:
    """The simulated board: formats, paces and writes lines to a link."""

    def __init__(
        self,
        source: Any,
        fmt: str = "lsm6",
        rate_hz: float = DEFAULT_RATE_HZ,
        seed: int = 0,
        garbage: float = 0.0,
    ) -> None:
        """``source``: any sample source with ``next(n)`` returning n samples with
        ``accel_raw`` and ``gyro_raw`` (n, 3) counts (``imu_tui.simulation.Simulator``,
        or recorded counts); ``fmt`` the sketch's line format, ``rate_hz`` the pace,
        ``seed`` the line formatter's and ``garbage`` the corruption's randomness."""
        if not 0 < rate_hz <= MAX_RATE_HZ:
            raise ValueError(f"rate_hz must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz}")
        if not 0 <= garbage <= 1:
            raise ValueError(f"garbage must be a fraction in [0, 1], got {garbage}")
        self.fmt = fmt
        self.rate_hz = rate_hz
        self.garbage = garbage
        self.sim = source
        self.formatter = LineFormatter(fmt, rate_hz, seed)
        self._rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(8)[7])
        self.stats = EmulatorStats()
        self.stopping = False

    def banner(self) -> list[bytes]:
        """Lines the sketch prints at power-up (only the AHRS sketch prints one)."""
        return [AHRS_BANNER] if self.fmt == "ahrs" else []

    def serve(self, link: Link, until: float | None, boot_s: float = 0.0) -> str:
        """Stream to one link until ``until`` (monotonic s), a stop, or the peer leaves;
        the first line comes ``boot_s`` s after the call.

        Returns why it ended: ``"until"``, ``"stop"`` or ``"peer"``.
        """
        if boot_s > 0:  # a board resets when the port opens and prints after booting
            time.sleep(boot_s)
        t0 = time.monotonic()
        done = 0
        link.queue(self.banner(), self.stats)
        while True:
            now = time.monotonic()
            if self.stopping:
                return "stop"
            if until is not None and now >= until:
                return "until"
            due = int((now - t0) * self.rate_hz) + 1 - done
            if due > 0:
                lines = self.formatter.lines(self.sim.next(due))
                lines, bad = corrupt(lines, self.garbage, self._rng)
                self.stats.produced += due
                self.stats.corrupted += bad
                done += due
                link.queue(lines, self.stats)
            try:
                link.pump(self.stats)
            except OSError:
                return "peer"
            if link.peer_closed():
                return "peer"
            next_t = t0 + done / self.rate_hz
            time.sleep(max(MIN_SLEEP_S, min(TICK_S, next_t - time.monotonic())))


def listen_socket(host: str = "127.0.0.1", port: int = 0) -> tuple[socket.socket, str]:
    """A listening TCP socket and the ``socket://HOST:PORT`` URL to reach it."""
    server = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        server.bind((host, port))
    except OSError as exc:
        server.close()
        raise OSError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    server.listen(1)
    host, port = server.getsockname()[:2]
    return server, f"socket://{host}:{port}"


def serve_client(
    emu: Emulator, client: socket.socket, until: float | None = None, boot_s: float = BOOT_S
) -> str:
    """Stream ``emu`` to one connected stream socket (TCP, or a socketpair), then close it.

    The first line comes ``boot_s`` s after the call (a board resets when its
    port opens and prints after booting; ``SerialSource`` keeps what arrives
    at once too, see ``tests/test_first_line.py``); lines still queued when it
    ends count as dropped.

    Args:
        emu: the emulator (its stream continues where the last client left it).
        client: a connected stream socket (e.g. from ``accept``); closed on return.
        until: monotonic time to stop at, s, or None for no limit.
        boot_s: delay before the first line, s.

    Returns:
        Why it ended: ``"until"``, ``"stop"`` (``emu.stopping``) or ``"peer"``
        (the client hung up or the link failed).
    """
    if client.family in (socket.AF_INET, socket.AF_INET6):
        try:
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:  # reset already: serve finds out at the first write
            pass
    link = Link(client.fileno(), client)
    try:
        return emu.serve(link, until, boot_s=boot_s)
    except OSError:
        return "peer"
    finally:
        emu.stats.dropped += link.pending_lines  # never reached that client
        client.close()


def serve_tcp(
    emu: Emulator,
    server: socket.socket,
    deadline: float | None = None,
    drop_after: float | None = None,
    say=lambda text: None,
) -> None:
    """Serve one client at a time on ``server`` until ``emu.stopping`` or ``deadline``
    (monotonic s); ``drop_after`` s after the first client connected, drop it once."""
    drop_at: float | None = None
    try:
        while not emu.stopping and (deadline is None or time.monotonic() < deadline):
            ready, _, _ = select.select([server], [], [], 0.05)
            if not ready:
                continue
            try:
                client, peer = server.accept()
            except OSError:  # the client gave up between select and accept
                continue
            emu.stats.clients += 1
            say(f"client {peer[0]}:{peer[1]} connected")
            if drop_after is not None and emu.stats.clients == 1:
                drop_at = time.monotonic() + drop_after
            until = deadline
            if drop_at is not None and (until is None or drop_at < until):
                until = drop_at
            why = serve_client(emu, client, until)
            if why == "until" and drop_at is not None and time.monotonic() >= drop_at:
                say(f"dropping the link after {drop_after:g} s (--drop-after)")
                drop_at = None
            elif why == "peer":
                say(f"client {peer[0]}:{peer[1]} left")
    finally:
        server.close()


class BackgroundEmulator:
    """An emulator on a local TCP port, served by a thread of this process
    (for the TUI's ``--demo`` and the tests: the simulated board read through the
    real serial path, one client at a time).

    ``url = BackgroundEmulator(Emulator(...)).start()``; ``stop()`` is an unplug
    (the client and the listener close); ``start()`` again listens on the same
    port (a re-plug) and the stream continues where it left off.

    Args:
        emu: the emulator to serve.
        host: address to listen on.
        port: TCP port (0: a free one, kept for every later ``start``).

    Raises:
        OSError: the port cannot be listened on (the message names it).
    """

    def __init__(self, emu: Emulator, host: str = "127.0.0.1", port: int = 0) -> None:
        self.emu = emu
        self.host = host
        self._server: socket.socket | None
        self._server, self.url = listen_socket(host, port)
        self.port: int = self._server.getsockname()[1]
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        """The serving thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> str:
        """Start serving (listen again on the same port after a stop); returns the URL."""
        if self.running:
            return self.url
        if self._server is None:
            self._server, self.url = listen_socket(self.host, self.port)
        self.emu.stopping = False
        server, self._server = self._server, None  # serve_tcp closes it when it ends
        self._thread = threading.Thread(
            target=serve_tcp, args=(self.emu, server), name="emulator", daemon=True
        )
        self._thread.start()
        return self.url

    def stop(self) -> None:
        """Stop serving and close the client and the port (an unplug)."""
        self.emu.stopping = True
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._server is not None:  # listening but never started
            self._server.close()
            self._server = None


__all__ = [
    "MAX_RATE_HZ",
    "BackgroundEmulator",
    "Emulator",
    "LineFormatter",
    "corrupt",
    "listen_socket",
    "serve_client",
    "serve_tcp",
]
