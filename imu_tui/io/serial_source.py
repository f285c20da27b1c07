"""Serial source: a device (or any pyserial URL) read in a background thread.

``SerialSource(url)`` opens ``serial.serial_for_url(url)`` -- a device path
(``/dev/ttyACM0``), ``socket://host:port``, ``rfc2217://host:port`` or
``loop://`` -- and a reader thread turns the byte stream into lines
(``LineFramer``), lines into samples (``LineParser``), and samples into a
bounded queue that ``read_batch`` drains. Nothing is dropped silently: a full
queue counts ``stats.dropped``; overlong, garbled or cut lines count
``stats.parse_errors``.

Time stamps: ``t_s`` is host monotonic time since ``start()`` at which the line
was received (``ReceiveClock``): the samples completed by one read are spaced
back from the read's clock reading evenly over the interval since the previous
sample (at most twice the recent line interval), at least ``MIN_STEP_S`` apart
and never later than the clock; samples of a flood that do not fit yet wait
for a later reading. So ``t_s`` is strictly increasing and never ahead of the
clock, through pauses (SIGSTOP), floods and bursts. ``seq`` counts every line
received (data, messages and errors), so a gap in the samples' ``seq`` shows
a line that was not a sample.

Connect: pyserial's ``open()`` flushes the input; ``SerialSource`` opens
without that flush (``_open_keeping_input``), so the first line a device sends
after the connect (a banner, the first data line) is kept, at the first open
and at every reconnect.

Loss: any ``OSError`` (pyserial's ``SerialException`` is one; a plain
``OSError`` can come from ``in_waiting`` on unplug) sets ``stats.state`` to
``"lost"``; the thread retries with backoff (0.1 s doubling to 2 s) and goes
on streaming when the device returns. Samples already received stay queued.
``SampleBatch.breaks`` names the rows that are the first sample after a
reconnect (a recorder marks the gap there: ``RecordingWriter.write(breaks=...)``).
"""

from __future__ import annotations

import collections
import errno
import glob
import os
import select
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np
import serial
import serial.tools.list_ports

from imu_tui.errors import DataError
from imu_tui.io.framing import LineFramer
from imu_tui.io.parsers import LineParser
from imu_tui.io.profiles import SensorProfile, get_profile
from imu_tui.io.stamps import MIN_STEP_S, ReceiveClock

READ_SIZE = 65536  # bytes per read at most
SILENT_AFTER_S = 3.0  # say so when a streaming device printed nothing this long
BACKOFF_MIN_S, BACKOFF_MAX_S = 0.1, 2.0
KEEP_TEXT = 20  # messages / errors / raw lines kept between two batches
DIALOUT_HINT = (
    "add yourself to the dialout group: sudo usermod -aG dialout $USER (then log in again)"
)


@dataclass
class SourceStats:
    """A snapshot of the source's state and counters (all counts since ``start()``).

    Attributes:
        state: ``"connecting"`` (before the first open), ``"streaming"``, ``"lost"``
            (retrying) or ``"closed"``.
        retry_in_s: seconds to the next reconnect attempt while lost, else None.
        lines: lines framed. samples: data lines queued as samples.
        parse_errors: garbled, cut, overlong or partial lines.
        device_messages: banners and "Failed to ..." lines.
        bytes: bytes read. line_rate_hz: recent lines per second.
        last_error: last problem in words (open/read failure, parse error), or None.
        dropped: samples lost because the queue was full (consumer too slow).
        reconnects: successful re-opens after a loss.
        silent_s: seconds since the last byte arrived.
        warning: advice when the device is silent or prints no data lines, else None.
        fmt: detected line format. sensor: profile name in use (None until known).
    """

    state: str = "connecting"
    retry_in_s: float | None = None
    lines: int = 0
    samples: int = 0
    parse_errors: int = 0
    device_messages: int = 0
    bytes: int = 0
    line_rate_hz: float = 0.0
    last_error: str | None = None
    dropped: int = 0
    reconnects: int = 0
    silent_s: float = 0.0
    warning: str | None = None
    fmt: str | None = None
    sensor: str | None = None


@dataclass
class SampleBatch:
    """Samples received since the last ``read_batch`` (n rows, maybe 0).

    Attributes:
        t_s: (n,) host receive time, s since ``start()``. seq: (n,) line counter.
        accel_raw, gyro_raw: (n, 3) values as the device printed them (NaN where the
            format has none, e.g. gyro on ``lsm303``).
        accel_mps2: (n, 3) m/s^2 and gyro_radps: (n, 3) rad/s after the sensor profile.
        messages: device messages (banners, "Failed to ...") in this interval.
        raw_lines: the last few lines received in this interval, as text.
        errors: the last few parse errors in this interval, in words.
        sensor: profile name used for the SI columns (None when unknown yet).
        breaks: indices of the rows that are the first sample after a reconnect
            (the link was lost between the row before and this one), maybe none.
    """

    t_s: np.ndarray
    seq: np.ndarray
    accel_raw: np.ndarray
    gyro_raw: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    messages: list[str] = field(default_factory=list)
    raw_lines: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    sensor: str | None = None
    breaks: list[int] = field(default_factory=list)

    @classmethod
    def empty(cls) -> SampleBatch:
        """A batch of no samples (the arrays have 0 rows)."""
        z3 = np.zeros((0, 3))
        return cls(np.zeros(0), np.zeros(0, dtype=np.int64), z3, z3, z3, z3)

    def __len__(self) -> int:
        return len(self.t_s)


def describe_open_error(url: str, exc: BaseException) -> str:
    """One line a user can act on, for a port that would not open."""
    text = str(exc)
    code = getattr(exc, "errno", None)
    low = text.lower()
    if code == errno.ENOENT or "no such file" in low:
        return f"{url}: no such port (is the board plugged in? `imu-tui --list-ports` lists them)"
    if code == errno.EACCES or "permission denied" in low:
        return f"{url}: permission denied; {DIALOUT_HINT}"
    if code in (errno.EBUSY, errno.EAGAIN) or "exclusively lock" in low or "busy" in low:
        return (
            f"{url}: port busy (another program has it open: a serial monitor, screen, "
            "minicom, ModemManager or a second imu-tui)"
        )
    if "connection refused" in low or code == errno.ECONNREFUSED:
        return f"{url}: connection refused (is the server or `imu-tui --emulate` running?)"
    return f"{url}: cannot open: {text}"


def _open_keeping_input(ser: serial.SerialBase) -> None:
    """``ser.open()`` without the input flush pyserial does at the end of it.

    pyserial's ``open`` empties the input (``reset_input_buffer`` for socket://,
    ``tcflush`` for a tty): a board that prints the moment it is connected (a TCP
    bridge, a board that boots on the port's open) loses its banner and first
    data lines to it. Whatever arrives after the connect is the device's and is
    kept; the first line may still be cut when the connect fell mid-line (the
    parser counts it as an error, the next line is whole).
    """
    keep = lambda *args: None  # noqa: E731
    names = ("reset_input_buffer", "_reset_input_buffer")
    for name in names:
        setattr(ser, name, keep)  # this instance only, during open
    try:
        ser.open()
    finally:
        for name in names:
            ser.__dict__.pop(name, None)


class SerialSource:
    """Background reader of one serial device (see the module docstring).

    Args:
        url: device path or pyserial URL.
        baud: baud rate (bit/s; ignored by socket:// and loop://).
        sensor: profile spec for counts -> SI; None picks the detected format's default.
        max_queue: samples held before ``stats.dropped`` starts counting.
        max_line: longest line accepted, bytes.
        silent_after_s: after this many seconds without bytes (or without data lines)
            ``stats.warning`` says so.
    """

    def __init__(
        self,
        url: str,
        baud: int = 115200,
        sensor: str | None = None,
        max_queue: int = 200_000,
        max_line: int = 4096,
        silent_after_s: float = SILENT_AFTER_S,
    ) -> None:
        if baud <= 0:
            raise ValueError(f"baud must be > 0, got {baud}")
        if max_queue < 1:
            raise ValueError(f"max_queue must be >= 1, got {max_queue}")
        self.url = url
        self.baud = baud
        self.profile: SensorProfile | None = get_profile(sensor) if sensor else None
        self.max_queue = max_queue
        self.silent_after_s = silent_after_s
        self._fd: int | None = None
        self._opened_once = False
        self._framer = LineFramer(max_line)
        self._parser = LineParser()
        self._lock = threading.Lock()
        self._ready = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ser: serial.SerialBase | None = None
        self._queue: collections.deque[tuple] = collections.deque()
        self._messages: collections.deque[str] = collections.deque(maxlen=KEEP_TEXT)
        self._errors: collections.deque[str] = collections.deque(maxlen=KEEP_TEXT)
        self._raw: collections.deque[str] = collections.deque(maxlen=KEEP_TEXT)
        self._stats = SourceStats(sensor=self.profile.name if self.profile else None)
        self._t0 = 0.0
        self._clock = ReceiveClock(MIN_STEP_S)
        self._held: collections.deque[tuple] = collections.deque()  # samples not yet stamped
        self._seq = 0
        self._link = 0  # connections made since start(): a sample carries its link's number
        self._link_read = 1  # the link of the last sample read_batch handed out
        self._last_byte = 0.0
        self._last_data = 0.0
        self._rate_mark = (0.0, 0)

    # ---- public API -------------------------------------------------------------
    def start(self, retry: bool = False) -> None:
        """Open the port and start the reader thread.

        Raises DataError with advice when the port cannot be opened, unless
        ``retry`` is True: then the thread keeps trying (state ``"connecting"``).
        """
        if self._thread is not None:
            raise RuntimeError("SerialSource already started")
        self._t0 = time.monotonic()
        self._last_byte = self._last_data = self._t0
        self._rate_mark = (self._t0, 0)
        try:
            self._open()
        except (OSError, ValueError) as exc:  # ValueError: a URL pyserial does not know
            if not retry:
                with self._lock:
                    self._stats.state = "closed"
                raise DataError(describe_open_error(self.url, exc)) from None
            self._note_loss(exc, first=True)
        self._thread = threading.Thread(target=self._run, name=f"serial:{self.url}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the port (queued samples stay readable)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._close()
        with self._ready:
            self._stats.state = "closed"
            self._stats.retry_in_s = None
            self._ready.notify_all()

    def write(self, data: bytes) -> int:
        """Send bytes to the device (e.g. a command); returns the count written."""
        ser = self._ser
        if ser is None:
            raise OSError(f"{self.url}: not connected")
        return ser.write(data) or 0

    def __enter__(self) -> SerialSource:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def stats(self) -> SourceStats:
        """A copy of the current statistics."""
        with self._lock:
            now = time.monotonic()
            self._stats.silent_s = now - self._last_byte if self._thread else 0.0
            self._update_warning(now)
            return replace(self._stats)

    @property
    def t0(self) -> float:
        """``time.monotonic()`` at ``start()``: t_s = 0."""
        return self._t0

    def read_batch(self, timeout: float = 0.05, max_samples: int | None = None) -> SampleBatch:
        """Samples received so far (waits up to ``timeout`` s for the first one)."""
        with self._ready:
            if not self._queue and not self._stop.is_set():
                self._ready.wait(timeout)
            n = len(self._queue) if max_samples is None else min(max_samples, len(self._queue))
            rows = [self._queue.popleft() for _ in range(n)]
            breaks = []
            for i, row in enumerate(rows):  # a new link number: a reconnect before this row
                if row[4] != self._link_read:
                    breaks.append(i)
                    self._link_read = row[4]
            messages, errors, raw = list(self._messages), list(self._errors), list(self._raw)
            self._messages.clear()
            self._errors.clear()
            self._raw.clear()
            profile = self.profile
        batch = self._make_batch(rows, messages, errors, raw, profile)
        batch.breaks = breaks
        return batch

    # ---- reader thread ----------------------------------------------------------
    def _open(self) -> None:
        ser = serial.serial_for_url(self.url, baudrate=self.baud, timeout=0, do_not_open=True)
        if isinstance(ser, serial.Serial):  # a local device: keep other programs out
            ser.exclusive = True
        _open_keeping_input(ser)
        try:
            fd: int | None = ser.fileno()
        except (AttributeError, OSError, NotImplementedError):
            fd = None
        if fd is None:  # loop://, rfc2217://: no descriptor to wait on, block in read
            ser.timeout = 0.05
        self._fd = fd
        with self._lock:
            self._ser = ser
            if self._opened_once:
                self._stats.reconnects += 1
            self._opened_once = True
            self._link += 1
            self._stats.state = "streaming"
            self._stats.retry_in_s = None
            # a new link starts both silence clocks: "no data lines for N s" counts
            # from the connect, not from the start (a slow open read as garbage)
            self._last_byte = self._last_data = time.monotonic()

    def _close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except OSError:
                pass

    def _note_loss(self, exc: BaseException, first: bool = False) -> None:
        with self._lock:
            self._stats.state = "connecting" if first else "lost"
            self._stats.last_error = (
                describe_open_error(self.url, exc) if first else f"{self.url}: link lost: {exc}"
            )

    def _read(self) -> bytes:
        ser = self._ser
        assert ser is not None
        if self._fd is not None:
            ready, _, _ = select.select([self._fd], [], [], 0.05)
            if not ready:
                return b""
            return ser.read(READ_SIZE)
        data = ser.read(1)
        if data:
            n = ser.in_waiting
            if n:
                data += ser.read(min(n, READ_SIZE))
        return data

    def _run(self) -> None:
        backoff = BACKOFF_MIN_S
        while not self._stop.is_set():
            if self._ser is None:
                with self._lock:
                    self._stats.retry_in_s = backoff
                if self._stop.wait(backoff):
                    break
                try:
                    self._open()
                except (OSError, ValueError) as exc:
                    with self._lock:
                        self._stats.last_error = describe_open_error(self.url, exc)
                    backoff = min(backoff * 2, BACKOFF_MAX_S)
                    continue
                backoff = BACKOFF_MIN_S
            try:
                data = self._read()
            except (OSError, ValueError, TypeError) as exc:
                # OSError covers SerialException and a bare OSError from in_waiting on
                # unplug; a port closed under us can raise TypeError/ValueError in pyserial
                self._close()
                partial = self._framer.reset()
                with self._lock:
                    if partial:
                        self._stats.parse_errors += 1
                        self._errors.append(f"partial line of {partial} bytes lost with the link")
                self._note_loss(exc)
                continue
            if data or self._held:
                self._ingest(data, time.monotonic())
        while self._held:  # stopping: stamp what waited for the clock
            time.sleep(MIN_STEP_S)
            self._ingest(b"", time.monotonic())

    def _ingest(self, data: bytes, now: float) -> None:
        """Frame, parse and queue what one read returned (received at ``now``,
        ``time.monotonic()``), with the samples held from earlier reads."""
        cut_before = self._framer.errors
        lines = self._framer.feed(data)
        cut = self._framer.errors - cut_before
        k = len(lines)
        messages: list[str] = []
        errors: list[str] = []
        seq0 = self._seq
        nan3 = (np.nan, np.nan, np.nan)
        parse = self._parser.parse
        held = self._held
        dropped = 0
        first_data: int | None = None  # where in held the stream's first sample went
        unlocked = self._parser.relocked is None and self._parser.counts["data"] == 0
        for i, line in enumerate(lines):
            p = parse(line)
            if p.kind == "data":
                if p.accel is None and p.gyro is None:
                    continue  # "!ANG:" without AN: angles only, no sensor values
                if len(held) >= self.max_queue:
                    dropped += 1
                    continue
                if unlocked and first_data is None:
                    first_data = len(held)
                held.append((seq0 + i, p.accel or nan3, p.gyro or nan3, self._link))
            elif p.kind == "message":
                messages.append(p.text)
            else:
                errors.append(p.text)
        relocked = self._parser.relocked
        if first_data is not None and relocked is not None:
            # the first line was cut (the connect fell inside a line): not a sample
            del held[first_data]
            errors.append(
                f"first line cut at the connect ({relocked[0]} numbers, the stream has "
                f"{relocked[1]}): dropped"
            )
        self._seq += k
        stamps = self._clock.stamp(len(held), now - self._t0)
        rows = [(float(t), *held.popleft()) for t in stamps]
        raw = [line[:200].decode("utf-8", errors="replace") for line in lines[-KEEP_TEXT:]]
        with self._ready:
            st = self._stats
            st.bytes += len(data)
            st.lines += k
            st.device_messages += len(messages)
            st.parse_errors += len(errors) + cut
            if cut:
                errors.append(f"{cut} overlong line(s) cut (> {self._framer.max_line} bytes)")
            if errors:
                st.last_error = errors[-1]
            self._messages.extend(messages)
            self._errors.extend(errors)
            self._raw.extend(raw)
            room = self.max_queue - len(self._queue)
            if len(rows) > room:
                dropped += len(rows) - max(room, 0)
                rows = rows[: max(room, 0)]
            if dropped:
                st.dropped += dropped
                st.last_error = f"queue full: {st.dropped} samples dropped (reader too slow)"
            self._queue.extend(rows)
            st.samples += len(rows)
            if st.fmt is None and self._parser.fmt is not None:
                st.fmt = self._parser.fmt
                if self.profile is None and self._parser.default_profile:
                    self.profile = get_profile(self._parser.default_profile)
                    st.sensor = self.profile.name
            self._last_byte = now
            if rows:
                self._last_data = now
            mark_t, mark_n = self._rate_mark
            if now - mark_t >= 0.5:
                st.line_rate_hz = (st.lines - mark_n) / (now - mark_t)
                self._rate_mark = (now, st.lines)
            if rows or messages:
                self._ready.notify_all()

    def _update_warning(self, now: float) -> None:
        st = self._stats
        st.warning = None
        if st.state != "streaming":
            return
        if now - self._last_byte >= self.silent_after_s:
            st.warning = (
                f"the device printed nothing for {now - self._last_byte:.0f} s "
                "(is a sketch running and printing? right port?)"
            )
            st.line_rate_hz = 0.0
        elif now - self._last_data >= self.silent_after_s:
            st.warning = (
                f"no data lines for {now - self._last_data:.0f} s, only "
                f"{st.parse_errors} unreadable line(s) (wrong --baud? unknown format?)"
            )

    @staticmethod
    def _make_batch(
        rows: list[tuple],
        messages: list[str],
        errors: list[str],
        raw: list[str],
        profile: SensorProfile | None,
    ) -> SampleBatch:
        n = len(rows)
        t_s = np.fromiter((r[0] for r in rows), dtype=float, count=n)
        seq = np.fromiter((r[1] for r in rows), dtype=np.int64, count=n)
        accel = np.array([r[2] for r in rows], dtype=float).reshape(n, 3)
        gyro = np.array([r[3] for r in rows], dtype=float).reshape(n, 3)
        if profile is not None:
            accel_si, gyro_si = profile.accel_to_si(accel), profile.gyro_to_si(gyro)
        else:
            accel_si, gyro_si = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        return SampleBatch(
            t_s=t_s,
            seq=seq,
            accel_raw=accel,
            gyro_raw=gyro,
            accel_mps2=np.asarray(accel_si, dtype=float),
            gyro_radps=np.asarray(gyro_si, dtype=float),
            messages=messages,
            raw_lines=raw,
            errors=errors,
            sensor=profile.name if profile else None,
        )


# ---- port discovery -------------------------------------------------------------
@dataclass(frozen=True)
class PortInfo:
    """One serial port found on this machine.

    Attributes:
        device: path to open (``/dev/ttyACM0``). by_id: stable ``/dev/serial/by-id/...``
        link to it, or None. vid_pid: ``"2341:0043"`` for USB devices, or None.
        description: what the system calls it. manufacturer, serial_number: USB strings.
    """

    device: str
    by_id: str | None = None
    vid_pid: str | None = None
    description: str = ""
    manufacturer: str | None = None
    serial_number: str | None = None


def _by_id_links(by_id_dir: str = "/dev/serial/by-id") -> dict[str, str]:
    links: dict[str, str] = {}
    for path in sorted(glob.glob(os.path.join(by_id_dir, "*"))):
        links.setdefault(os.path.realpath(path), path)
    return links


def list_ports() -> list[PortInfo]:
    """Serial ports via ``serial.tools.list_ports``, with by-id links and VID:PID."""
    links = _by_id_links()
    out = []
    for p in sorted(serial.tools.list_ports.comports(), key=lambda p: p.device):
        vid_pid = f"{p.vid:04x}:{p.pid:04x}" if p.vid is not None and p.pid is not None else None
        out.append(
            PortInfo(
                device=p.device,
                by_id=links.get(os.path.realpath(p.device)),
                vid_pid=vid_pid,
                description=p.description if p.description not in (None, "n/a") else "",
                manufacturer=p.manufacturer,
                serial_number=p.serial_number,
            )
        )
    return out
