"""Where the TUI's samples come from: one small interface, three kinds.

Every source has ``start()``, ``read_batch(timeout) -> batch`` (the samples that
arrived within ``timeout`` seconds, maybe none), ``stats`` and ``stop()``, the
interface of :class:`imu_tui.io.serial_source.SerialSource`:

- a serial port or any pyserial URL: ``SerialSource`` itself;
- the demo: the simulator's ``bench`` scenario served by the emulator on a local
  TCP socket in this process, read through a ``SerialSource`` on
  ``socket://127.0.0.1:PORT`` (the same serial path as a board);
- a replay: a recording read with ``open_table`` and released in (scaled) real
  time, with pause/resume.

A batch has the fields of a SampleBatch: ``t_s`` (n,) s, ``seq`` (n,),
``accel_raw`` / ``gyro_raw`` (n, 3) counts, ``accel_mps2`` (n, 3) m/s^2,
``gyro_radps`` (n, 3) rad/s, ``messages`` and ``raw_lines`` (lists of str).
"""

from __future__ import annotations

import argparse
import functools
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from imu_tui.errors import DataError
from imu_tui.io.serial_source import SampleBatch as Batch  # one batch shape for every source
from imu_tui.io.serial_source import SourceStats as Stats


class Source(Protocol):
    """What the reader thread needs from a source."""

    label: str
    can_pause: bool

    def start(self) -> None: ...
    def read_batch(self, timeout: float = 0.05) -> Any: ...
    def stop(self) -> None: ...
    @property
    def stats(self) -> Any: ...


REPLAY_CHUNK_ROWS = 256  # a bad line loses at most the rows of its chunk before it
REPLAY_GAP_HOLD_S = 1.0  # a gap the recording marks is replayed as this many file seconds


class ReplaySource:
    """A recording released in (scaled) real time.

    Sample i is released when ``(t_s[i] − t_s[0]) / speed`` seconds of
    un-paused wall time have passed. A malformed file releases every row
    before the bad line (``open_table`` delivers them before it raises), then sets
    ``stats.state = "error"`` and ``stats.last_error`` to ``file:line: what``;
    the end of the file sets ``state = "finished"``.

    Gaps the recording's sidecar marks (``gaps``: a reconnect, lost lines; see
    ``imu_tui.io.recording``) are not waited out: the replay clock holds for
    ``REPLAY_GAP_HOLD_S`` file seconds, then jumps to the row after the gap, and
    the batch with that row carries the message ``gap of 11 s in the recording
    (reconnect) before t=… s: replayed as 1 s``. The rows' ``t_s`` are the file's,
    so the filters see the real Δt.

    Args:
        path: recording CSV (anything ``open_table`` reads).
        speed: replay speed factor (> 0; 2 = twice real time).
        rate_hz: sample rate for files without a time column.
        sensor: sensor profile for files with raw counts only.
        clock: the wall clock, s (``time.monotonic``; tests pass a fake one).
    """

    can_pause = True

    def __init__(
        self,
        path: str,
        speed: float = 1.0,
        rate_hz: float | None = None,
        sensor: str | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self._now = clock
        self.path, self.speed, self.rate_hz, self.sensor = path, float(speed), rate_hz, sensor
        self.label = f"replay {path} ×{speed:g}"
        self._stats = Stats()
        self._chunks: Any = None
        self._pending: list[Any] = []  # Batch rows not yet released
        self._t0: float | None = None  # file time of the first row, s
        self._wall0 = 0.0
        self._paused_at: float | None = None
        self._seq = 0
        self._lock = threading.Lock()
        self._exhausted = False
        self.meta: dict = {}
        self.warnings: list[str] = []
        self._gap_rows: dict[int, str] = {}  # row -> reason, from the sidecar's gaps
        self._jumps: list[tuple[float, float, str]] = []  # (file t to jump at, by, message)
        self._jumped = 0.0  # file seconds of gaps skipped so far
        self._gap_messages: list[str] = []
        self._t_prev: float | None = None  # file time of the last row filled

    @property
    def stats(self) -> Stats:
        return self._stats

    @property
    def paused(self) -> bool:
        return self._paused_at is not None

    def start(self) -> None:
        """Open the file (DataError for a missing or unreadable one)."""
        from imu_tui.io.table import open_table

        reader = open_table(
            self.path, rate_hz=self.rate_hz, sensor=self.sensor, chunk_rows=REPLAY_CHUNK_ROWS
        )
        self.meta = dict(getattr(reader, "meta", {}) or {})
        gaps = self.meta.get("gaps")
        for g in gaps if isinstance(gaps, list) else []:
            if isinstance(g, dict) and isinstance(g.get("row"), int) and g["row"] > 0:
                self._gap_rows[g["row"]] = str(g.get("reason", "gap"))
        self._reader = reader
        self._chunks = iter(reader)
        self._wall0 = self._now()
        self._stats.state = "streaming"

    def set_paused(self, paused: bool) -> None:
        """Pause or resume the replay clock."""
        with self._lock:
            now = self._now()
            if paused and self._paused_at is None:
                self._paused_at = now
            elif not paused and self._paused_at is not None:
                self._wall0 += now - self._paused_at
                self._paused_at = None

    def _clock(self) -> float:
        """File seconds since the first row that should have been released by now
        (the marked gaps beyond ``REPLAY_GAP_HOLD_S`` skipped)."""
        now = self._paused_at if self._paused_at is not None else self._now()
        clock = (now - self._wall0) * self.speed + self._jumped
        while self._jumps and clock >= self._jumps[0][0]:
            _, by, message = self._jumps.pop(0)
            self._jumped += by
            clock += by
            self._gap_messages.append(message)
        return clock

    def _note_gaps(self, t: np.ndarray) -> None:
        """The marked gaps among the rows ``self._seq ...`` of times ``t`` (file s
        since the first row): when the clock passes the row before + the hold, jump."""
        for row in sorted(r for r in self._gap_rows if self._seq <= r < self._seq + t.size):
            i = row - self._seq
            before = float(t[i - 1]) if i > 0 else self._t_prev
            if before is None:
                continue
            gap = float(t[i]) - before
            if gap > REPLAY_GAP_HOLD_S:
                self._jumps.append(
                    (
                        before + REPLAY_GAP_HOLD_S,
                        gap - REPLAY_GAP_HOLD_S,
                        f"gap of {gap:.3g} s in the recording ({self._gap_rows[row]}) before "
                        f"t={float(t[i]):.3f} s: replayed as {REPLAY_GAP_HOLD_S:g} s",
                    )
                )
        self._t_prev = float(t[-1])

    def _fill(self) -> bool:
        """Read one more chunk into the pending queue; False at the end or on an error."""
        if self._exhausted:
            return False
        try:
            chunk = next(self._chunks)
        except StopIteration:
            self._exhausted = True
            self.warnings = list(getattr(self._reader, "warnings", []) or [])
            return False
        except DataError as exc:
            self._exhausted = True
            self._stats.last_error = str(exc)
            return False
        n = int(np.asarray(chunk.t_s).shape[0])
        if n == 0:
            return True
        t = np.asarray(chunk.t_s, dtype=np.float64)
        if self._t0 is None:
            self._t0 = float(t[0])
        self._note_gaps(t - self._t0)
        nan3 = np.full((n, 3), np.nan)
        raw = getattr(chunk, "accel_raw", None)
        graw = getattr(chunk, "gyro_raw", None)
        gyro = getattr(chunk, "gyro_radps", None)
        self._pending.append(
            Batch(
                t_s=t - self._t0,
                seq=np.arange(self._seq, self._seq + n),
                accel_raw=nan3 if raw is None else np.asarray(raw),
                gyro_raw=nan3 if graw is None else np.asarray(graw),
                accel_mps2=np.asarray(chunk.accel_mps2, dtype=np.float64),
                gyro_radps=nan3 if gyro is None else np.asarray(gyro, dtype=np.float64),
            )
        )
        self._seq += n
        return True

    def read_batch(self, timeout: float = 0.05) -> Batch:
        """The rows due by now (waits up to ``timeout`` s when none are due)."""
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                clock = self._clock()
                while not self._pending and self._fill():
                    pass
                out = self._take(clock)
                if len(out):
                    if self._gap_messages:
                        out.messages = out.messages + self._gap_messages
                        self._gap_messages = []
                    self._stats.samples += len(out)
                    self._stats.lines += len(out)
                    return out
                if not self._pending and self._exhausted:
                    self._stats.state = "error" if self._stats.last_error else "finished"
                if self._pending and not self.paused:
                    wait = (float(self._pending[0].t_s[0]) - clock) / self.speed
                else:
                    wait = timeout
            left = deadline - time.monotonic()
            if left <= 0:
                return Batch.empty()
            time.sleep(max(0.0, min(left, wait)))

    def _take(self, clock: float) -> Batch:
        parts = []
        while self._pending:
            head = self._pending[0]
            k = int(np.searchsorted(head.t_s, clock, side="right"))
            if k == 0:
                break
            if k >= len(head):
                parts.append(self._pending.pop(0))
                if not self._pending:
                    self._fill()
                continue
            parts.append(_rows(head, slice(0, k)))
            self._pending[0] = _rows(head, slice(k, None))
            break
        if not parts:
            return Batch.empty()
        if len(parts) == 1:
            return parts[0]
        return Batch(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in _ARRAY_FIELDS),
        )

    def stop(self) -> None:
        with self._lock:
            self._pending.clear()
            self._exhausted = True
            if self._stats.state == "streaming":
                self._stats.state = "closed"


_ARRAY_FIELDS = ("t_s", "seq", "accel_raw", "gyro_raw", "accel_mps2", "gyro_radps")


def _rows(b: Batch, s: slice) -> Batch:
    return Batch(*(getattr(b, f)[s] for f in _ARRAY_FIELDS))


def make_source(args: argparse.Namespace, url: str | None = None) -> Source | None:
    """The source the command line asks for (None: start disconnected).

    ``--replay FILE`` -> ReplaySource; ``--demo`` -> DemoSource; ``--port URL``
    (or ``url``) -> SerialSource.
    """
    if getattr(args, "replay", None):
        return ReplaySource(args.replay, speed=args.speed, rate_hz=args.rate, sensor=args.sensor)
    if getattr(args, "demo", False) and url is None:
        return DemoSource(seed=args.seed, rate_hz=args.rate or 100.0, scenario="bench")
    url = url or getattr(args, "port", None)
    if not url:
        return None
    return serial_source(url, baud=args.baud, sensor=args.sensor)


def serial_source(
    url: str, baud: int = 115200, sensor: str | None = None, retry: bool = True
) -> Source:
    """A SerialSource on any pyserial URL.

    With ``retry`` (the TUI's ports), a port that is refused or missing at
    ``start()`` is retried with the backoff of a lost link (state
    ``"connecting"``, ``retry_in_s`` and ``last_error`` say so) until it opens or
    the source stops; a URL pyserial does not know raises DataError at once.
    """
    import serial

    from imu_tui.io.serial_source import SerialSource

    if retry:
        try:  # the scheme, before any retry (opens nothing)
            serial.serial_for_url(url, do_not_open=True)
        except ValueError as exc:
            raise DataError(f"{url}: {exc}") from None
    src = SerialSource(url, baud=baud, sensor=sensor)
    src.label = url  # type: ignore[attr-defined]
    src.can_pause = False  # type: ignore[attr-defined]
    if retry:
        src.start = functools.partial(src.start, retry=True)  # type: ignore[method-assign]
    return src


class DemoSource:
    """The simulated IMU over the real serial path: an in-process emulator on
    127.0.0.1 (a free port) and a SerialSource reading ``socket://`` from it."""

    can_pause = False

    def __init__(self, seed: int = 0, rate_hz: float = 100.0, scenario: str = "bench"):
        self.seed, self.rate_hz, self.scenario = seed, rate_hz, scenario
        self.label = f"demo ({scenario}, {rate_hz:g} Hz, seed {seed})"
        self._server: Any = None
        self._src: Any = None

    @property
    def stats(self) -> Any:
        return self._src.stats if self._src is not None else Stats()

    @property
    def url(self) -> str:
        return self._src_url

    def start(self) -> None:
        from imu_tui.tui.demo import start_emulator

        self._server, self._src_url = start_emulator(
            scenario=self.scenario, rate_hz=self.rate_hz, seed=self.seed
        )
        self._src = serial_source(self._src_url, retry=False)
        self._src.start()

    def read_batch(self, timeout: float = 0.05) -> Any:
        return self._src.read_batch(timeout=timeout)

    def write(self, data: bytes) -> int:
        """Send bytes to the emulated board (it reads and ignores them)."""
        if self._src is None:
            raise OSError("demo: not started")
        return self._src.write(data)

    def stop(self) -> None:
        if self._src is not None:
            self._src.stop()
        if self._server is not None:
            self._server.stop()
