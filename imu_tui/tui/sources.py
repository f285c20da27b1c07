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
    """A recording released in (scaled) real time, with seek, step and live speed.

    The file is read once at ``start()`` (``open_table``, in the reader thread)
    into memory (about 112 bytes a row: 10 min at 1666 Hz is 110 MB). A file
    clock runs at ``speed`` × wall time while not paused; row i is released once
    ``t_s[i] − t_s[0]`` ≤ the file clock. A malformed file keeps every chunk read
    before the bad line (``REPLAY_CHUNK_ROWS`` rows each), releases them, then
    sets ``stats.state = "error"`` and ``stats.last_error`` to ``file:line: what``;
    the end of the file sets ``state = "finished"``.

    Gaps the recording's sidecar marks (``gaps``: a reconnect, lost lines; see
    ``imu_tui.io.recording``) are not waited out: the file clock runs in replay
    time, where each marked gap longer than ``REPLAY_GAP_HOLD_S`` lasts only that
    long, and the batch with the row after it carries the message ``gap of 11 s in
    the recording (reconnect) before t=… s: replayed as 1 s``. The rows' ``t_s``
    are the file's, so the filters see the real Δt; positions and seeks are in
    file time.

    Seeking forward (``seek(+s)``, ``step``) moves the file clock on: the rows in
    between are released at once (the filters see every row). Seeking back
    restarts the release at the earlier row: the caller restarts its filters
    (``seek`` returns True then; the Feeder does it in its own thread).

    Args:
        path: recording CSV (anything ``open_table`` reads).
        speed: replay speed factor (> 0; 2 = twice real time).
        rate_hz: sample rate for files without a time column.
        sensor: sensor profile for files with raw counts only.
        table: further ``open_table`` keywords (``columns``, ``units``, ``time_unit``).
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
        table: dict | None = None,
    ):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self._now = clock
        self.path, self.speed, self.rate_hz, self.sensor = path, float(speed), rate_hz, sensor
        self.table = dict(table or {})  # --columns, --units, --time-unit (open_table's)
        self.label = f"replay {path}"
        self._stats = Stats()
        self._data: Batch | None = None  # the whole file, t_s from 0
        self._pos = 0  # next row to release
        self._file_at = 0.0  # the file clock at wall time _wall_at, s
        self._wall_at = 0.0
        self._paused_at: float | None = None
        self._lock = threading.Lock()
        self._error: str | None = None
        self.file_rate_hz = 0.0  # the file's own rate (median interval), Hz
        self.meta: dict = {}
        self._replay_t: np.ndarray = np.zeros(0)  # row times with marked gaps held, s
        self._gap_notes: dict[int, str] = {}  # row after a held gap -> its message
        self.warnings: list[str] = []

    @property
    def stats(self) -> Stats:
        return self._stats

    @property
    def paused(self) -> bool:
        return self._paused_at is not None

    def start(self) -> None:
        """Read the file (DataError for a missing or unreadable one)."""
        from imu_tui.io.table import open_table

        reader = open_table(
            self.path, rate_hz=self.rate_hz, sensor=self.sensor, chunk_rows=REPLAY_CHUNK_ROWS,
            **self.table,
        )  # fmt: skip
        self.meta = dict(getattr(reader, "meta", {}) or {})
        parts = []
        try:
            for chunk in reader:
                if int(np.asarray(chunk.t_s).shape[0]):
                    parts.append(_as_batch(chunk))
        except DataError as exc:
            self._error = str(exc)
        self.warnings = list(getattr(reader, "warnings", []) or [])
        data = merge_rows(parts) if parts else Batch.empty()
        if data.t_s.shape[0]:
            data = _with(data, t_s=data.t_s - data.t_s[0], seq=np.arange(data.t_s.shape[0]))
        self._data = data
        self._hold_gaps(data.t_s)
        if data.t_s.shape[0] > 1:
            self.file_rate_hz = 1.0 / float(np.median(np.diff(data.t_s)))
        with self._lock:
            self._wall_at, self._file_at = self._now(), 0.0
            self._stats.state = "streaming"
            self._stats.line_rate_hz = self.file_rate_hz * self.speed

    def _hold_gaps(self, t: np.ndarray) -> None:
        """Replay times: t with every marked gap longer than the hold shortened to
        ``REPLAY_GAP_HOLD_S`` (rt[i] = t[i] − Σ skips before row i)."""
        rt = np.array(t, dtype=float)
        # the entries are well formed: io.sidecar.load_sidecar drops any other
        for g in self.meta.get("gaps", []):
            row = g["row"]
            if not 0 < row < t.shape[0]:  # the mark may lie past a file cut short
                continue
            gap = float(t[row] - t[row - 1])
            if gap > REPLAY_GAP_HOLD_S:
                rt[row:] -= gap - REPLAY_GAP_HOLD_S
                self._gap_notes[row] = (
                    f"gap of {gap:.3g} s in the recording ({g.get('reason', 'gap')}) before "
                    f"t={float(t[row]):.3f} s: replayed as {REPLAY_GAP_HOLD_S:g} s"
                )
        self._replay_t = rt

    def _replay_time(self, file_s: float) -> float:
        """The replay time of file time ``file_s`` (the held gaps before it taken out)."""
        d = self._data
        if d is None or not d.t_s.shape[0]:
            return file_s
        i = max(0, int(np.searchsorted(d.t_s, file_s, side="right")) - 1)
        return file_s - float(d.t_s[i] - self._replay_t[i])

    # -- position ---------------------------------------------------------------
    def _clock(self) -> float:
        """The replay clock: replay seconds (file time with the held gaps taken out,
        ``_replay_t``) that should have been released by now."""
        now = self._paused_at if self._paused_at is not None else self._now()
        return self._file_at + (now - self._wall_at) * self.speed

    def _held_before(self, replay_s: float) -> float:
        """File seconds of held gaps before replay time ``replay_s``."""
        d = self._data
        if d is None or not d.t_s.shape[0]:
            return 0.0
        i = max(0, int(np.searchsorted(self._replay_t, replay_s, side="right")) - 1)
        return float(d.t_s[i] - self._replay_t[i])

    def _anchor(self, file_s: float) -> None:
        """The file clock is ``file_s`` now (paused: it stays there)."""
        now = self._now()
        self._file_at, self._wall_at = file_s, now
        if self._paused_at is not None:
            self._paused_at = now

    @property
    def total_s(self) -> float:
        """Length of the file, s (0 before ``start``)."""
        d = self._data
        return float(d.t_s[-1]) if d is not None and d.t_s.shape[0] else 0.0

    @property
    def position_s(self) -> float:
        """Where the replay is: the file time of the last row released, s."""
        d = self._data
        if d is None or self._pos == 0:
            return 0.0
        return float(d.t_s[self._pos - 1])

    def set_paused(self, paused: bool) -> None:
        """Pause or resume the replay clock."""
        with self._lock:
            now = self._now()
            if paused and self._paused_at is None:
                self._paused_at = now
            elif not paused and self._paused_at is not None:
                self._wall_at += now - self._paused_at
                self._paused_at = None
            rate = 0.0 if self.paused else self.file_rate_hz * self.speed
            self._stats.line_rate_hz = rate

    def set_speed(self, speed: float) -> None:
        """Change the speed from now on (the file clock carries on from where it is)."""
        if not (speed > 0 and np.isfinite(speed)):
            raise ValueError(f"speed must be > 0, got {speed}")
        with self._lock:
            self._anchor(self._clock())
            self.speed = float(speed)
            if not self.paused:
                self._stats.line_rate_hz = self.file_rate_hz * self.speed

    def seek(self, delta_s: float) -> bool:
        """Move the replay by ``delta_s`` file seconds (clamped to the file). Forward:
        the rows in between are released at once. Back: the release restarts at the
        row there; returns True then (the filters must restart)."""
        with self._lock:
            clock_file = self._clock() + self._held_before(self._clock())
            here = max(self.position_s, min(clock_file, self.total_s))
            target = min(max(0.0, here + delta_s), self.total_s)
            if delta_s >= 0:
                self._anchor(self._replay_time(target))
                return False
            d = self._data
            self._pos = int(np.searchsorted(d.t_s, target, side="left")) if d is not None else 0
            self._anchor(self._replay_time(target))
            if self._stats.state == "finished":
                self._stats.state = "streaming"
            return True

    def step(self, seconds: float = 0.1) -> None:
        """Release the next ``seconds`` of the file (meant while paused)."""
        self.seek(seconds)

    # -- reading -----------------------------------------------------------------
    def read_batch(self, timeout: float = 0.05) -> Batch:
        """The rows due by now (waits up to ``timeout`` s when none are due)."""
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                d = self._data
                n_rows = 0 if d is None else int(d.t_s.shape[0])
                clock = self._clock()
                end = self._pos
                if d is not None:
                    end = int(np.searchsorted(self._replay_t, clock, side="right"))
                if end > self._pos and d is not None:
                    out = _rows(d, slice(self._pos, end))
                    notes = [m for r, m in self._gap_notes.items() if self._pos <= r < end]
                    if notes:
                        out.messages = list(out.messages) + notes
                    self._pos = end
                    self._stats.samples += len(out)
                    self._stats.lines += len(out)
                    return out
                if d is not None and self._pos >= n_rows and self._stats.state == "streaming":
                    if self._error:
                        self._stats.state, self._stats.last_error = "error", self._error
                    else:
                        self._stats.state = "finished"
                if d is not None and self._pos < n_rows and not self.paused:
                    wait = (float(self._replay_t[self._pos]) - clock) / self.speed
                else:
                    wait = timeout
            left = deadline - time.monotonic()
            if left <= 0:
                return Batch.empty()
            time.sleep(max(0.0, min(left, wait)))

    def stop(self) -> None:
        with self._lock:
            if self._data is not None:
                self._pos = int(self._data.t_s.shape[0])
            if self._stats.state == "streaming":
                self._stats.state = "closed"


def _as_batch(chunk: Any) -> Batch:
    """A table chunk as a Batch (NaN for the columns the file lacks)."""
    n = int(np.asarray(chunk.t_s).shape[0])
    nan3 = np.full((n, 3), np.nan)
    raw = getattr(chunk, "accel_raw", None)
    graw = getattr(chunk, "gyro_raw", None)
    gyro = getattr(chunk, "gyro_radps", None)
    return Batch(
        t_s=np.asarray(chunk.t_s, dtype=np.float64),
        seq=np.zeros(n, dtype=np.int64),
        accel_raw=nan3 if raw is None else np.asarray(raw),
        gyro_raw=nan3 if graw is None else np.asarray(graw),
        accel_mps2=np.asarray(chunk.accel_mps2, dtype=np.float64),
        gyro_radps=nan3 if gyro is None else np.asarray(gyro, dtype=np.float64),
    )


def merge_rows(parts: list[Batch]) -> Batch:
    """Batches joined row-wise (the array fields)."""
    if len(parts) == 1:
        return parts[0]
    return Batch(*(np.concatenate([getattr(p, f) for p in parts]) for f in _ARRAY_FIELDS))


def _with(b: Batch, **fields: Any) -> Batch:
    cols = {f: getattr(b, f) for f in _ARRAY_FIELDS}
    cols.update(fields)
    return Batch(**cols)


_ARRAY_FIELDS = ("t_s", "seq", "accel_raw", "gyro_raw", "accel_mps2", "gyro_radps")


def _rows(b: Batch, s: slice) -> Batch:
    return Batch(*(getattr(b, f)[s] for f in _ARRAY_FIELDS))


def make_source(args: argparse.Namespace, url: str | None = None) -> Source | None:
    """The source the command line asks for (None: start disconnected).

    ``--replay FILE`` -> ReplaySource; ``--demo`` -> DemoSource; ``--port URL``
    (or ``url``) -> SerialSource.
    """
    if getattr(args, "replay", None):
        from imu_tui.batch import table_options

        table = table_options(args)  # the --batch reader's options
        return ReplaySource(
            args.replay, speed=args.speed, rate_hz=table.pop("rate_hz"),
            sensor=table.pop("sensor"), table=table,
        )  # fmt: skip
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
