"""Reading recordings and other tools' CSVs, in chunks, strictly.

``open_table(path, rate_hz=None, sensor=None)`` returns a :class:`TableReader`;
iterating it yields :class:`TableChunk` blocks of about ``chunk_rows`` rows, so
memory stays bounded however long the file is (a 1 GB file is never loaded
whole). Accepted (interfaces.md "Recordings"):

- one header row, comma separated (tab or semicolon when the header has no
  comma), names case-insensitive; unknown columns are ignored;
- time: ``t_s``, ``time``, ``t`` or ``time_s`` in seconds (``t_ms``/``time_ms``
  in ms), strictly increasing; or no time column and ``rate_hz``
  (then t_k = k / rate_hz, k from 0);
- acceleration: ``ax_mps2``... (m/s^2), else ``ax_g``... (× 9.80665), else
  ``ax_raw``... with a sensor profile (argument, else the sidecar's
  ``sensor``); a missing axis reads as NaN;
- gyro (optional): ``gx_radps``..., else ``gx_dps``..., else ``gx_raw``...
  with the profile; NaN cells are accepted in gyro columns (a profile
  without a gyro records NaN);
- truth (optional): ``ax_true_mps2``..., ``vx_true_mps``...;
- gzip-compressed files (detected by their magic bytes, e.g. ``FILE.csv.gz``);
- a sidecar ``FILE.meta.json`` when present (``reader.meta``; for ``FILE.gz``
  also the uncompressed name's sidecar).

Bad input raises ``DataError`` ``file:line: what``: missing or unreadable
file, empty file, header only, no acceleration column, raw counts without a
profile, text (or an empty cell) in a used numeric column, NaN/inf, binary
data, a ragged row, time going backwards or repeating. Nothing before a bad
line is lost: the iteration yields the rows before it (as a last, shorter
chunk) and raises the DataError on the next step. A last line without its
newline that does not parse (a recording killed mid-write) is dropped with a
warning in ``reader.warnings``. A raw serial log (device lines, no header) is
read by ``imu_tui.io.rawlog`` instead (``open_table`` tells them apart).

Speed: each block (about ``chunk_rows`` whole lines of bytes) is checked with
vectorised byte counts (separators, newlines, NUL bytes) and parsed by one
``numpy.loadtxt`` call on the used columns (plus the last, which proves no row
is short); a per-line parse runs only on a block that fails, to name the
offending line. ``benchmarks/table_io.py`` measures it against ``loadtxt``.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.profiles import STANDARD_GRAVITY, SensorProfile, get_profile

TIME_COLUMNS: tuple[tuple[str, float], ...] = (
    ("t_s", 1.0),
    ("time", 1.0),
    ("t", 1.0),
    ("time_s", 1.0),
    ("t_ms", 1e-3),
    ("time_ms", 1e-3),
)
ACCEL_UNITS: tuple[tuple[str, float | None], ...] = (
    ("mps2", 1.0),
    ("g", STANDARD_GRAVITY),
    ("raw", None),  # needs a sensor profile
)
GYRO_UNITS: tuple[tuple[str, float | None], ...] = (
    ("radps", 1.0),
    ("dps", math.pi / 180.0),
    ("raw", None),
)
_AXES = ("x", "y", "z")
_HEADER_MAX = 1 << 16  # a "header" longer than 64 KiB without a newline is not a CSV
_TARGET_BLOCK = 1 << 22  # bytes per block when the line length is unknown


@dataclass
class TableChunk:
    """About ``chunk_rows`` consecutive rows of a table, in SI units.

    Attributes:
        t_s: (n,) time, s.
        accel_mps2: (n, 3) specific force, m/s^2 (NaN for an axis the file lacks).
        gyro_radps: (n, 3) angular rate, rad/s (all NaN without gyro columns).
        accel_raw: (n, 3) raw counts as float when the acceleration is read from
            ``a?_raw`` columns (or with ``extras=True``), else None.
        gyro_raw: (n, 3) raw gyro counts likewise, or None.
        seq: (n,) the ``seq`` column with ``extras=True``, else None.
        vel_true_mps: (n, 3) true velocity, m/s, or None without truth columns.
        accel_true_mps2: (n, 3) true specific force, m/s^2, or None.
        first_line: 1-based file line of row 0 (the header is line 1).
        lines: (n,) 1-based file line of every row.
    """

    t_s: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    accel_raw: np.ndarray | None
    gyro_raw: np.ndarray | None
    seq: np.ndarray | None
    vel_true_mps: np.ndarray | None
    accel_true_mps2: np.ndarray | None
    first_line: int
    lines: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def sidecar_path(path: str | os.PathLike) -> Path:
    """``FILE`` -> ``FILE.meta.json``."""
    p = Path(path)
    return p.with_name(p.name + ".meta.json")


def load_sidecar(path: Path, warnings: list[str]) -> dict[str, Any]:
    """The sidecar dict of ``path`` (``FILE.meta.json``; for ``FILE.gz`` also the
    uncompressed name's), or {}; an unreadable one is ignored with a warning."""
    side = sidecar_path(path)
    if not side.is_file() and path.suffix == ".gz":
        side = sidecar_path(path.with_suffix(""))  # rec.csv.gz -> rec.csv.meta.json
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        warnings.append(f"{side}: sidecar ignored ({exc})")
        return {}
    return data if isinstance(data, dict) else {}


def _open_bytes(path: Path) -> tuple[BinaryIO, BinaryIO]:
    """(stream to read, underlying raw file for progress); DataError if unusable."""
    if not path.exists():
        raise DataError.at(str(path), None, "no such file")
    if path.is_dir():
        raise DataError.at(str(path), None, "is a directory, not a CSV file")
    try:
        raw = open(path, "rb")
    except OSError as exc:
        raise DataError.at(str(path), None, f"cannot open: {exc.strerror or exc}") from None
    if raw.read(2) == b"\x1f\x8b":
        raw.seek(0)
        return gzip.GzipFile(fileobj=raw, mode="rb"), raw  # type: ignore[return-value]
    raw.seek(0)
    return raw, raw


class _Stream:
    """Byte blocks of whole lines, with gzip errors turned into DataError/warnings."""

    def __init__(self, path: Path, warnings: list[str]):
        self.path = path
        self.f, self.raw = _open_bytes(path)
        self.warnings = warnings
        self.eof = False
        self.cut = False  # a compressed stream that ended early

    def _guard(self, fn, *a):
        try:
            return fn(*a)
        except EOFError:
            self.warnings.append(
                f"{self.path}: compressed data ends early (file cut short?); read what was there"
            )
            self.eof = self.cut = True
            return b""
        except (gzip.BadGzipFile, zlib.error) as exc:
            raise DataError.at(str(self.path), None, f"corrupt gzip data: {exc}") from None
        except OSError as exc:
            raise DataError.at(str(self.path), None, f"read error: {exc}") from None

    def readline(self, limit: int = -1) -> bytes:
        if self.eof:
            return b""
        return self._guard(self.f.readline, limit)

    def block(self, size: int) -> bytes:
        """About ``size`` bytes, ending at a line end (or at the end of the file)."""
        if self.eof:
            return b""
        parts: list[bytes] = []
        got = 0
        while got < size:  # read1: a cut gzip stream loses nothing already decompressed
            piece = self._guard(self.f.read1, size - got)
            if not piece:
                break
            parts.append(piece)
            got += len(piece)
        data = b"".join(parts)
        if not data:
            self.eof = True
            return b""
        if not data.endswith(b"\n"):
            data += self.readline()
        return data

    def close(self) -> None:
        self.f.close()
        self.raw.close()


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


_RAW_LOG_STARTS = ("A:", "G:", "G X:", "!ANG", "M:")


def _looks_like_raw_log(text: str) -> bool:
    """A device line (``A: 1 2 3  G: ...``, ``!ANG:...``) or whitespace-separated numbers."""
    if text.startswith(_RAW_LOG_STARTS):
        return True
    tokens = text.replace(",", " ").split()
    return len(tokens) >= 3 and "," not in text and all(_looks_numeric(t) for t in tokens)


def _binary(data: bytes) -> bool:
    if b"\x00" in data:
        return True
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return True
    return False


@dataclass
class _Col:
    """One used column: its index in the row, output field and axis, scale."""

    index: int
    name: str
    kind: str  # "time", "seq", "accel", "gyro", "accel_raw", "gyro_raw", "vtrue", "atrue"
    axis: int = 0
    scale: float = 1.0
    allow_nan: bool = False


class TableReader:
    """A CSV table opened for chunked reading (see the module docstring).

    Attributes:
        path: the file.
        header: the column names as written (stripped).
        columns: what was found, e.g. ``{"time": "t_s", "accel": "mps2", "gyro":
            "radps", "truth": True, "raw": True}`` (``"time": None`` with a rate).
        meta: the sidecar dict, or {}.
        rate_hz: the given rate (used only without a time column).
        sensor: the sensor profile used for raw columns, or None.
        warnings: messages about the file (dropped truncated line, ...).
        rows: data rows read so far (after a full iteration: all).
        bytes_total: size of the file on disk; ``bytes_read``: position in it.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        rate_hz: float | None = None,
        sensor: str | SensorProfile | None = None,
        chunk_rows: int = 65536,
        extras: bool = False,
    ):
        self.path = Path(path)
        self.extras = bool(extras)
        self._where = str(path)
        if rate_hz is not None and not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        if chunk_rows < 1:
            raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
        self.rate_hz = rate_hz
        self.chunk_rows = int(chunk_rows)
        self.warnings: list[str] = []
        self.rows = 0
        self.meta = self._load_meta()
        self.bytes_total = self.path.stat().st_size if self.path.is_file() else 0
        self.bytes_read = 0
        stream = _Stream(self.path, self.warnings)
        try:
            self._read_header(stream)
            self._first_len = self._peek_first_row(stream)
        finally:
            stream.close()
        self._map_columns(sensor)

    # -- opening ------------------------------------------------------------
    def _load_meta(self) -> dict[str, Any]:
        return load_sidecar(self.path, self.warnings)

    def _read_header(self, stream: _Stream) -> None:
        line = stream.readline(_HEADER_MAX)
        while line and not line.strip():  # leading blank lines are not a header
            line = stream.readline(_HEADER_MAX)
        if not line:
            raise DataError.at(self._where, None, "empty file (no header row)")
        if _binary(line) or (len(line) >= _HEADER_MAX and not line.endswith(b"\n")):
            raise DataError.at(self._where, 1, "binary data, not a CSV text file")
        text = line.decode("utf-8").lstrip("\ufeff").strip()
        self.delimiter = (
            "," if "," in text else "\t" if "\t" in text else ";" if ";" in text else ","
        )
        self.header = [c.strip().strip('"').strip("'").strip() for c in text.split(self.delimiter)]
        if _looks_like_raw_log(text):
            self._raw_log_hook()
        if all(_looks_numeric(c) for c in self.header if c):
            raise DataError.at(
                self._where,
                1,
                "no header row (the first line is numbers); "
                "add one, e.g. t_s,ax_mps2,ay_mps2,az_mps2",
            )

    def _raw_log_hook(self) -> None:
        """A first line of device shape that ``open_table`` did not hand to the raw
        log reader (``imu_tui.io.rawlog``): none of the first lines fits a device
        line format, e.g. 5 or 8 plain numbers per line. Say so, not guess."""
        raise DataError.at(
            self._where,
            1,
            "looks like a raw serial log, but no line fits a device line format "
            "(lsm6 'A: ... G: ...', lsm303, ahrs '!ANG:...', or plain numbers: "
            "3, 4, 6, 7, 9, 10 or 11+ per line); or add a CSV header row",
        )

    def _peek_first_row(self, stream: _Stream) -> int:
        for _ in range(1000):
            line = stream.readline(_HEADER_MAX)
            if not line:
                break
            if line.strip():
                return len(line)
        raise DataError.at(self._where, 1, "header only: no data rows")

    def _map_columns(self, sensor: str | SensorProfile | None) -> None:
        names = {n.lower(): i for i, n in reversed(list(enumerate(self.header))) if n}
        cols: list[_Col] = []
        found: dict[str, Any] = {"time": None, "accel": None, "gyro": None}
        for name, scale in TIME_COLUMNS:
            if name in names:
                cols.append(_Col(names[name], self.header[names[name]], "time", scale=scale))
                found["time"] = self.header[names[name]]
                break
        if found["time"] is None and self.rate_hz is None:
            raise DataError.at(self._where, 1, "no time column (t_s, time or t): give --rate HZ")
        if found["time"] is not None and self.rate_hz is not None:
            self.warnings.append(
                f"{self._where}: --rate ignored, the file has a time column {found['time']}"
            )
        if "seq" in names and self.extras:
            cols.append(_Col(names["seq"], "seq", "seq"))
        self.sensor: SensorProfile | None = None
        need_profile = False
        for unit, scale in ACCEL_UNITS:
            present = [(a, f"a{a}_{unit}") for a in _AXES if f"a{a}_{unit}" in names]
            if present:
                found["accel"] = unit
                kind = "accel" if scale is not None else "accel_raw"
                need_profile |= scale is None
                for a, n in present:
                    cols.append(_Col(names[n], n, kind, _AXES.index(a), scale or 1.0))
                break
        if found["accel"] is None:
            raise DataError.at(
                self._where,
                1,
                "no acceleration column (ax_mps2, ax_g or ax_raw, ...): found "
                + ", ".join(self.header[:12]),
            )
        for unit, scale in GYRO_UNITS:
            present = [(a, f"g{a}_{unit}") for a in _AXES if f"g{a}_{unit}" in names]
            if present:
                found["gyro"] = unit
                kind = "gyro" if scale is not None else "gyro_raw"
                need_profile |= scale is None
                for a, n in present:
                    cols.append(_Col(names[n], n, kind, _AXES.index(a), scale or 1.0, True))
                break
        # raw counts alongside SI columns are returned too (not converted)
        for p, kind in (("a", "accel"), ("g", "gyro")):
            if found[kind] != "raw" and self.extras:
                for a in _AXES:
                    n = f"{p}{a}_raw"
                    if n in names:
                        cols.append(_Col(names[n], n, f"{kind}_raw_extra", _AXES.index(a)))
                        found["raw"] = True
        found["truth"] = False
        for prefix, unit, kind in (("v", "true_mps", "vtrue"), ("a", "true_mps2", "atrue")):
            for a in _AXES:
                n = f"{prefix}{a}_{unit}"
                if n in names:
                    cols.append(_Col(names[n], n, kind, _AXES.index(a)))
                    found["truth"] = True
        if need_profile:
            self.sensor = self._profile(sensor)
        elif isinstance(sensor, SensorProfile):
            self.sensor = sensor
        self.columns = found
        self._cols = cols
        self._usecols = tuple(c.index for c in cols)
        self._ncells = len(self.header)

    def _profile(self, sensor: str | SensorProfile | None) -> SensorProfile:
        if isinstance(sensor, SensorProfile):
            return sensor
        if sensor:
            try:
                return get_profile(sensor)
            except ValueError as exc:
                raise UsageError(f"--sensor: {exc}") from None
        spec = self.meta.get("sensor")
        if isinstance(spec, str) and spec:
            try:
                return get_profile(spec)
            except ValueError as exc:
                raise DataError.at(str(sidecar_path(self.path)), None, str(exc)) from None
        raise DataError.at(
            self._where,
            1,
            "the data are raw counts (ax_raw, ...): give --sensor PROFILE to convert them",
        )

    # -- reading ------------------------------------------------------------
    def __iter__(self) -> Iterator[TableChunk]:
        """Chunks from the start of the file (each iteration reads the file anew)."""
        self.rows = 0
        stream = _Stream(self.path, self.warnings)
        try:
            yield from self._chunks(stream)
        finally:
            stream.close()

    def read_all(self) -> TableChunk:
        """Every row as one chunk (for small files and tests)."""
        chunks = list(self)
        names = ("t_s", "accel_mps2", "gyro_radps", "lines")
        out = {k: np.concatenate([getattr(c, k) for c in chunks]) for k in names}
        for k in ("accel_raw", "gyro_raw", "seq", "vel_true_mps", "accel_true_mps2"):
            parts = [getattr(c, k) for c in chunks]
            out[k] = None if parts[0] is None else np.concatenate(parts)
        return TableChunk(first_line=chunks[0].first_line, **out)

    def _chunks(self, stream: _Stream) -> Iterator[TableChunk]:
        # header and leading blank lines
        line_no = 0
        while True:
            line = stream.readline(_HEADER_MAX)
            line_no += 1
            if line.strip():
                break
        block_bytes = self.chunk_rows * max(self._first_len, 8)
        self._t_last: float | None = None
        self._fast_mode = "lean"
        self._lean_cols = self._usecols + (self._ncells - 1,)
        while True:
            data = stream.block(block_bytes)
            self.bytes_read = stream.raw.tell()
            if not data:
                return
            values, lines, n_lines, error = self._parse_block(data, line_no + 1, stream)
            line_no += n_lines
            if values.shape[0]:
                good, bad = self._validate(values, lines)
                if bad is not None:  # NaN/inf or time going backwards: earlier than `error`
                    values, lines, error = values[:good], lines[:good], bad
                if values.shape[0]:
                    # the rows before a bad line are delivered; the error comes next
                    yield self._make_chunk(values, lines)
            if error is not None:
                raise error

    def _parse_block(
        self, data: bytes, first_line: int, stream: _Stream
    ) -> tuple[np.ndarray, np.ndarray, int, DataError | None]:
        """(values (n, used), file line of each row (n,), lines in the block, error).

        ``error`` is the DataError of the first bad line, or None; the rows
        returned are then those before it.
        """
        tail = b""
        if not data.endswith(b"\n"):  # only at the end of the file
            cut = data.rfind(b"\n") + 1
            data, tail = data[:cut], data[cut:]
        n_lines = int(np.count_nonzero(np.frombuffer(data, dtype=np.uint8) == 10))
        values = self._fast(data, n_lines)
        error: DataError | None = None
        if values is None:
            values, lines, error = self._slow(data, first_line)
            if error is not None:
                return values, lines, n_lines, error
        else:
            lines = np.arange(first_line, first_line + n_lines, dtype=np.int64)
        if tail.strip():
            row = None if stream.cut else self._tail_row(tail, first_line + n_lines)
            if stream.cut:
                self._warn_cut(first_line + n_lines)
            if row is not None:
                values = np.vstack([values, row[None, :]])
                lines = np.append(lines, first_line + n_lines)
            n_lines += 1
        return values, lines, n_lines, None

    def _fast(self, data: bytes, n_lines: int) -> np.ndarray | None:
        """loadtxt on a block; None when anything looks off (then the slow path).

        Every line must have exactly ``ncells`` cells. Mode "lean" parses the
        used columns plus the last one (so every line has at least ``ncells``
        cells) and checks that the block holds ``n_lines·(ncells−1)``
        separators in all (so none has more). When the last column is not
        numeric, mode "counted" parses the used columns only and counts the
        separators of every line with vectorised byte operations instead.
        """
        if n_lines == 0 or b"\x00" in data:
            return None
        sep = self.delimiter.encode()
        if self._fast_mode == "lean":
            buf = np.frombuffer(data, dtype=np.uint8)
            if np.count_nonzero(buf == sep[0]) != n_lines * (self._ncells - 1):
                return None
            usecols = self._lean_cols
        else:
            buf = np.frombuffer(data, dtype=np.uint8)
            ends = np.flatnonzero(buf == 10)
            seps = np.flatnonzero(buf == sep[0])
            per_line = np.diff(np.searchsorted(seps, ends), prepend=0)
            if np.any(per_line != self._ncells - 1):
                return None
            usecols = self._usecols
        try:
            values = np.loadtxt(
                io.BytesIO(data),  # whole lines: the block ends with a newline
                delimiter=self.delimiter,
                usecols=usecols,
                dtype=np.float64,
                ndmin=2,
                comments=None,
                quotechar='"',
            )
        except ValueError:
            if self._fast_mode == "lean":
                self._fast_mode = "counted"  # maybe text in the last column: retry
                return self._fast(data, n_lines)
            return None
        if values.shape[0] != n_lines:  # blank lines: loadtxt skips them silently
            return None
        if usecols is not self._usecols:
            values = values[:, : len(self._usecols)]
        return values

    def _parse_line(self, text: str, line_no: int) -> np.ndarray:
        cells = text.split(self.delimiter)
        if len(cells) != self._ncells:
            raise DataError.at(
                self._where,
                line_no,
                f"ragged row: {len(cells)} cells, the header has {self._ncells}",
            )
        out = np.empty(len(self._cols))
        for j, col in enumerate(self._cols):
            cell = cells[col.index].strip().strip('"')
            if not cell:
                raise DataError.at(self._where, line_no, f"empty cell in column {col.name}")
            try:
                out[j] = float(cell)
            except ValueError:
                shown = cell if len(cell) <= 40 else cell[:37] + "..."
                raise DataError.at(
                    self._where, line_no, f"not a number in column {col.name}: {shown!r}"
                ) from None
        return out

    def _slow(
        self, data: bytes, first_line: int
    ) -> tuple[np.ndarray, np.ndarray, DataError | None]:
        """Per-line parse of a block: (rows before the first bad line, their
        file lines, the DataError of the bad line or None)."""
        rows: list[np.ndarray] = []
        lines: list[int] = []
        error: DataError | None = None
        for i, raw in enumerate(data.split(b"\n")[:-1]):
            line_no = first_line + i
            try:
                if b"\x00" in raw:
                    raise DataError.at(self._where, line_no, "binary data (NUL bytes) in a CSV")
                try:
                    text = raw.decode("utf-8")
                except UnicodeDecodeError:
                    raise DataError.at(
                        self._where, line_no, "binary data (not UTF-8 text)"
                    ) from None
                if not text.strip():
                    continue  # blank lines are skipped
                rows.append(self._parse_line(text.rstrip("\r"), line_no))
            except DataError as exc:
                error = exc
                break
            lines.append(line_no)
        if not rows:
            return np.empty((0, len(self._cols))), np.empty(0, dtype=np.int64), error
        return np.vstack(rows), np.asarray(lines, dtype=np.int64), error

    def _tail_row(self, tail: bytes, line_no: int) -> np.ndarray | None:
        """The last line (no newline): kept when it parses, else dropped with a warning."""
        try:
            if b"\x00" in tail:
                raise DataError("binary")
            return self._parse_line(tail.decode("utf-8").rstrip("\r"), line_no)
        except (DataError, UnicodeDecodeError):
            self._warn_cut(line_no)
            return None

    def _warn_cut(self, line_no: int) -> None:
        self.warnings.append(
            f"{self._where}:{line_no}: last line is cut short (no newline); dropped"
        )

    def _validate(self, values: np.ndarray, lines: np.ndarray) -> tuple[int, DataError | None]:
        """(number of leading good rows, DataError of the first bad row or None).

        Bad: NaN/inf in a column that does not allow NaN, time not strictly
        increasing (also across chunks). Only the first bad row is named.
        """
        n = values.shape[0]
        first, error = n, None
        bad = ~np.isfinite(values)
        if bad.any():
            for j, col in enumerate(self._cols):
                if col.allow_nan:
                    bad[:, j] &= ~np.isnan(values[:, j])
            if bad.any():
                i, j = np.argwhere(bad)[0]
                first = int(i)
                error = DataError.at(
                    self._where,
                    int(lines[i]),
                    f"{self._cols[j].name} is {float(values[i, j])}: NaN and inf are not accepted",
                )
        tcol = next((j for j, c in enumerate(self._cols) if c.kind == "time"), None)
        if tcol is not None and first > 0:
            col = self._cols[tcol]
            t = values[:first, tcol] * col.scale
            prev = np.concatenate([[-np.inf if self._t_last is None else self._t_last], t[:-1]])
            back = np.flatnonzero(t <= prev)
            if back.size:
                i = int(back[0])
                what = "repeats" if t[i] == prev[i] else "goes backwards"
                name = self.columns["time"]
                first = i
                error = DataError.at(
                    self._where,
                    int(lines[i]),
                    f"time {what}: {name}={t[i]:.9g} after {prev[i]:.9g} (must increase)",
                )
        return first, error

    def _make_chunk(self, values: np.ndarray, lines: np.ndarray) -> TableChunk:
        """Rows already checked by ``_validate`` -> a TableChunk in SI units."""
        n = values.shape[0]
        nan3 = lambda: np.full((n, 3), np.nan)  # noqa: E731
        out: dict[str, np.ndarray | None] = {
            "accel": nan3(),
            "gyro": nan3(),
            "accel_raw": None,
            "gyro_raw": None,
            "vtrue": None,
            "atrue": None,
            "seq": None,
        }
        t = None
        for j, col in enumerate(self._cols):
            v = values[:, j]
            if col.kind == "time":
                t = v * col.scale if col.scale != 1.0 else v.copy()
            elif col.kind == "seq":
                out["seq"] = v.astype(np.int64)
            else:
                key = {
                    "accel_raw_extra": "accel_raw",
                    "gyro_raw_extra": "gyro_raw",
                    "accel_raw": "accel_raw",
                    "gyro_raw": "gyro_raw",
                }.get(col.kind, col.kind)
                if out[key] is None:
                    out[key] = nan3()
                target = out[key]
                assert target is not None
                target[:, col.axis] = v * col.scale if col.scale != 1.0 else v
        if self.columns["accel"] == "raw":
            assert self.sensor is not None and out["accel_raw"] is not None
            out["accel"] = self.sensor.accel_to_si(out["accel_raw"])
        if self.columns["gyro"] == "raw":
            assert self.sensor is not None and out["gyro_raw"] is not None
            out["gyro"] = self.sensor.gyro_to_si(out["gyro_raw"])
        if t is None:
            assert self.rate_hz is not None
            t = np.arange(self.rows, self.rows + n) / self.rate_hz
        else:
            self._t_last = float(t[-1])
        self.rows += n
        return TableChunk(
            t_s=t,
            accel_mps2=out["accel"],  # type: ignore[arg-type]
            gyro_radps=out["gyro"],  # type: ignore[arg-type]
            accel_raw=out["accel_raw"],
            gyro_raw=out["gyro_raw"],
            seq=out["seq"],
            vel_true_mps=out["vtrue"],
            accel_true_mps2=out["atrue"],
            first_line=int(lines[0]),
            lines=lines,
        )


def open_table(
    path: str | os.PathLike,
    rate_hz: float | None = None,
    sensor: str | SensorProfile | None = None,
    chunk_rows: int = 65536,
    extras: bool = False,
) -> TableReader:
    """Open a CSV table (or a raw serial log) for chunked reading; DataError
    ``file:line: what`` on bad input.

    A file of device lines (``A: … G: …``, ``!ANG:…``, plain numbers without a
    header, ...) is read by ``imu_tui.io.rawlog.RawLogReader`` (same chunks,
    ``rate_hz`` for the time, ``sensor`` or the line format's profile).

    Args:
        path: the CSV or log (optionally gzip-compressed).
        rate_hz: sample rate, Hz, for files without a time column.
        sensor: profile spec (``"minimu9v5"``) or profile for ``*_raw`` columns;
            default: the sidecar's ``sensor``.
        chunk_rows: about this many rows per chunk.
        extras: also parse ``seq`` and the raw-count columns of a file that has SI
            columns (``chunk.seq``, ``chunk.accel_raw``, ``chunk.gyro_raw``); off by
            default because the pipeline needs neither and parsing them costs time.
    """
    from imu_tui.io.rawlog import RawLogReader, is_raw_log  # imports this module

    if rate_hz is not None and not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
    if is_raw_log(path):
        return RawLogReader(path, rate_hz=rate_hz, sensor=sensor, chunk_rows=chunk_rows)  # type: ignore[return-value]
    return TableReader(path, rate_hz=rate_hz, sensor=sensor, chunk_rows=chunk_rows, extras=extras)
