"""Recording CSV writer (the contract of interfaces.md "Recordings") + its sidecar.

One header row, then one row per sample::

    t_s,seq,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps
    [,ax_true_mps2,ay_true_mps2,az_true_mps2,vx_true_mps,vy_true_mps,vz_true_mps]

Number formats: ``t_s`` with ``%.6f`` (µs), ``seq`` and integer raw counts with
``%d``, every other float with ``%.9g`` (nine significant digits: a value
computed from counts reads back to the same count; a NaN gyro of a profile
without a gyro is written as ``nan``). Rows are formatted a block at a time
with one C-level ``%`` over the whole block, never cell by cell in Python.

Crash safety: with ``flush_interval_s`` (default 0.5 s) a background thread
flushes the buffer to the OS and fsyncs it whenever rows have waited that
long, so a ``kill -9`` of the writing process loses at most the last
half second of rows (the last line may be cut; the reader drops it with a
warning). ``atomic=True`` instead writes to a hidden temporary
(``imu_tui.io.outfile``) and renames it (and writes the sidecar) only at
:meth:`close`, so an interrupted run leaves nothing behind.

The sidecar ``FILE.meta.json`` holds ``format_version``, ``tool_version``,
``sensor``, ``port``, ``baud``, ``start_utc`` (ISO 8601 UTC), ``calibration``
(a dict or null), anything else passed in ``meta``, after ``close()``
``samples`` (rows written), and the gaps.

Gaps: where the rows stop for a while (a reconnect, lines lost), the sidecar's
``gaps`` lists ``{"row", "line", "t_s", "duration_s", "reason"}``: the data row
(0-based) and file line after the gap, its ``t_s`` and the Δt before it (s);
``reason`` is ``"reconnect"`` when the caller passed the row in ``breaks``
(``SampleBatch.breaks``: the link was lost and re-opened), else ``"time"``
(Δt above ``GAP_FACTOR`` × the typical Δt and at least ``GAP_MIN_S``). At most
``MAX_GAPS`` are listed; ``gaps_total`` counts all and ``gaps_s`` sums their
Δt (the three keys appear with the first gap: none means none). The sidecar
is rewritten when a gap is found (so a killed recording keeps the gaps found
so far) and at close.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import threading
import time
from pathlib import Path
from typing import IO, Any

import numpy as np

from imu_tui import __version__
from imu_tui.errors import DataError
from imu_tui.io.outfile import OutputFile, write_atomic
from imu_tui.io.timeline import GAP_FACTOR, GAP_MIN_S  # one rule for a gap, read or written

FORMAT_VERSION = 1

RECORDING_COLUMNS: tuple[str, ...] = (
    "t_s",
    "seq",
    "ax_raw",
    "ay_raw",
    "az_raw",
    "gx_raw",
    "gy_raw",
    "gz_raw",
    "ax_mps2",
    "ay_mps2",
    "az_mps2",
    "gx_radps",
    "gy_radps",
    "gz_radps",
)
TRUTH_COLUMNS: tuple[str, ...] = (
    "ax_true_mps2",
    "ay_true_mps2",
    "az_true_mps2",
    "vx_true_mps",
    "vy_true_mps",
    "vz_true_mps",
)

_BLOCK_ROWS = 8192  # rows formatted per '%' call (bounds the temporary Python tuple)
MAX_GAPS = 1000  # gaps listed in the sidecar (gaps_total counts them all)
TYPICAL_ROWS = 4096  # the typical Δt is the median over the first this many intervals


def sidecar_path(path: str | os.PathLike) -> Path:
    """``FILE`` -> ``FILE.meta.json``."""
    p = Path(path)
    return p.with_name(p.name + ".meta.json")


def utc_now_iso() -> str:
    """Current time as ISO 8601 UTC, e.g. ``2026-12-14T22:30:00.123456+00:00``."""
    return _dt.datetime.now(_dt.UTC).isoformat()


def _write_json_atomic(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n")


IN_USE = "in use: another recording is writing it"


def in_use(path: str | os.PathLike) -> bool:
    """True while another writer holds the recording's lock (see ``RecordingWriter``)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)  # also releases a lock we took
    return False


def _open_locked(path: Path, exclusive: bool) -> IO[str]:
    """Open ``path`` for writing under an exclusive flock, then empty it.

    Nothing is truncated before the lock is ours, so a second writer (refused with
    a DataError) never damages the first one's file. ``exclusive``: create only,
    FileExistsError if the path exists.
    """
    flags = os.O_WRONLY | os.O_CREAT | (os.O_EXCL if exclusive else 0)
    fd = os.open(path, flags, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DataError.at(str(path), None, IN_USE) from None
    os.ftruncate(fd, 0)
    return os.fdopen(fd, "w", encoding="ascii", newline="\n")


def _col(a: Any, n: int, width: int, name: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.shape != ((n,) if width == 1 else (n, width)):
        want = f"({n},)" if width == 1 else f"({n}, {width})"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


class RecordingWriter:
    """Writes a recording CSV (+ sidecar) block by block.

    Args:
        path: the CSV to write (the sidecar is ``path + ".meta.json"``).
        meta: sidecar entries (``sensor``, ``port``, ``baud``, ``calibration``, ...);
            missing contract keys are filled (None, ``start_utc`` = now).
        truth: also write the six ``TRUTH_COLUMNS`` (True), or these truth column
            names (a tuple: e.g. ``TRUTH_COLUMNS`` + the simulator's nav truth).
        flush_interval_s: flush + fsync rows that have waited this long (s);
            None: only at close.
        atomic: write to a hidden temporary (``imu_tui.io.outfile``), rename it (and
            write the sidecar) at close.
        exclusive: (not atomic) create the file, FileExistsError if it exists.

    Not atomic, the file is written in place under an exclusive ``flock`` held
    until close: a second writer of the same file gets a DataError ("in use")
    before anything is truncated.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        meta: dict | None = None,
        truth: bool | tuple[str, ...] = False,
        flush_interval_s: float | None = 0.5,
        atomic: bool = False,
        exclusive: bool = False,
    ):
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0 s or None, got {flush_interval_s!r}")
        self.path = Path(path)
        truth_cols = truth if isinstance(truth, tuple) else (TRUTH_COLUMNS if truth else ())
        self.truth = bool(truth_cols)
        self.truth_columns: tuple[str, ...] = tuple(truth_cols)
        self.atomic = bool(atomic)
        self.columns = RECORDING_COLUMNS + self.truth_columns
        self.meta: dict[str, Any] = {
            "format_version": FORMAT_VERSION,
            "tool_version": __version__,
            "sensor": None,
            "port": None,
            "baud": None,
            "start_utc": utc_now_iso(),
            "calibration": None,
        }
        self.meta.update(meta or {})
        self.meta["format_version"] = FORMAT_VERSION
        self.meta["columns"] = list(self.columns)
        self.samples = 0
        self._t_last: float | None = None
        self._dts: list[np.ndarray] = []  # the first intervals, for the typical Δt
        self._n_dts = 0
        self._closed = False
        self._out: OutputFile | None = None
        if atomic:
            self._out = OutputFile(self.path, encoding="ascii")
            assert self._out.file is not None
            self._f: IO[str] = self._out.file
        else:
            self._f = _open_locked(self.path, exclusive)
        self._lock = threading.Lock()
        self._dirty_since: float | None = None
        self._f.write(",".join(self.columns) + "\n")
        if not atomic:
            _write_json_atomic(sidecar_path(self.path), self.meta)
        self._interval = flush_interval_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if flush_interval_s is not None:
            self._sync()  # header on disk at once
            self._thread = threading.Thread(
                target=self._flusher, name="recording-flush", daemon=True
            )
            self._thread.start()

    # -- crash safety -------------------------------------------------------
    def _sync(self) -> None:
        with self._lock:
            if self._f.closed:
                return
            self._f.flush()
            self._dirty_since = None
            fd = self._f.fileno()
        try:
            os.fsync(fd)
        except OSError:  # closed meanwhile, or a file system without fsync
            pass

    def _flusher(self) -> None:
        assert self._interval is not None
        tick = min(0.05, self._interval / 5)
        while not self._stop.wait(tick):
            since = self._dirty_since
            if since is not None and time.monotonic() - since >= self._interval - tick:
                self._sync()

    def flush(self) -> None:
        """Flush and fsync now."""
        self._sync()

    # -- rows ---------------------------------------------------------------
    def write(
        self,
        t_s: np.ndarray,
        seq: np.ndarray,
        accel_raw: np.ndarray,
        gyro_raw: np.ndarray,
        accel_mps2: np.ndarray,
        gyro_radps: np.ndarray,
        truth: np.ndarray | None = None,
        breaks: list[int] | None = None,
    ) -> None:
        """Append n rows. Shapes: t_s (n,) s, seq (n,) int, accel_raw / gyro_raw (n, 3)
        counts, accel_mps2 (n, 3) m/s^2, gyro_radps (n, 3) rad/s, truth (n, T) in the
        order of ``truth_columns`` when the writer has truth columns; ``breaks``:
        indices of rows that follow a reconnect (marked as gaps, see the module)."""
        if self._closed:
            raise ValueError("write() on a closed RecordingWriter")
        t = np.asarray(t_s, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"t_s must have shape (n,), got {t.shape}")
        n = t.shape[0]
        if n == 0:
            return
        parts = [
            t[:, None],
            _col(seq, n, 1, "seq")[:, None],
            _col(accel_raw, n, 3, "accel_raw"),
            _col(gyro_raw, n, 3, "gyro_raw"),
            _col(accel_mps2, n, 3, "accel_mps2"),
            _col(gyro_radps, n, 3, "gyro_radps"),
        ]
        if self.truth:
            if truth is None:
                raise ValueError("truth (n, T) is required: the writer has truth columns")
            parts.append(_col(truth, n, len(self.truth_columns), "truth"))
        elif truth is not None:
            raise ValueError("truth given but the writer was opened with truth=False")
        raw_fmt = "%d" if parts[2].dtype.kind in "iub" and parts[3].dtype.kind in "iub" else "%.9g"
        fmts = ["%.6f", "%d"] + [raw_fmt] * 6 + ["%.9g"] * (len(self.columns) - 8)
        row = ",".join(fmts) + "\n"
        block = np.hstack([p.astype(float, copy=False) for p in parts])
        for lo in range(0, n, _BLOCK_ROWS):
            sub = block[lo : lo + _BLOCK_ROWS]
            text = (row * sub.shape[0]) % tuple(sub.ravel().tolist())
            with self._lock:
                self._f.write(text)
                if self._dirty_since is None:
                    self._dirty_since = time.monotonic()
        self._mark_gaps(t, breaks or [])
        self.samples += n

    def _mark_gaps(self, t: np.ndarray, breaks: list[int]) -> None:
        """Note the gaps before rows of ``t`` (this block, after ``samples`` earlier rows).

        d[i] is the Δt before row i of the block (row 0: after the last row written,
        or none for the very first row)."""
        before = np.array([]) if self._t_last is None else np.array([self._t_last])
        d = np.diff(np.concatenate([before, t]))
        first = 1 - before.size  # the block row d[0] ends at
        self._t_last = float(t[-1])
        if self._n_dts < TYPICAL_ROWS:
            pos = d[d > 0][: TYPICAL_ROWS - self._n_dts]
            self._dts.append(pos)
            self._n_dts += pos.size
        typical = float(np.median(np.concatenate(self._dts))) if self._n_dts else None
        limit = max(GAP_FACTOR * typical, GAP_MIN_S) if typical else np.inf
        found = {int(i) + first: "time" for i in np.flatnonzero(d > limit)}
        found.update({int(b): "reconnect" for b in breaks if first <= b < t.size})
        if not found:
            return
        gaps = self.meta.setdefault("gaps", [])
        self.meta.setdefault("gaps_total", 0)
        self.meta.setdefault("gaps_s", 0.0)
        for row in sorted(found):
            dt = float(d[row - first])
            self.meta["gaps_total"] += 1
            self.meta["gaps_s"] += dt
            if len(gaps) < MAX_GAPS:
                k = self.samples + row
                gaps.append(
                    {
                        "row": k,
                        "line": k + 2,  # the header is line 1
                        "t_s": round(float(t[row]), 6),  # as the CSV's %.6f
                        "duration_s": round(dt, 6),
                        "reason": found[row],
                    }
                )
        if not self.atomic:
            _write_json_atomic(sidecar_path(self.path), self.meta)

    # -- end ----------------------------------------------------------------
    def _end(self) -> bool:
        """Mark closed and stop the flusher thread; False if already closed."""
        if self._closed:
            return False
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        return True

    def close(self) -> None:
        """Flush, fsync, (rename,) and write the final sidecar. Idempotent."""
        if not self._end():
            return
        with self._lock:
            if self._out is not None:
                self._out.commit()
            else:
                self._f.flush()
                os.fsync(self._f.fileno())
                self._f.close()
        self.meta["samples"] = self.samples
        _write_json_atomic(sidecar_path(self.path), self.meta)

    def abort(self) -> None:
        """Stop writing; an atomic writer removes its temporary file."""
        if not self._end():
            return
        with self._lock:
            if self._out is not None:
                self._out.abort()
            else:
                self._f.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self.atomic:
            self.abort()
        else:
            self.close()
