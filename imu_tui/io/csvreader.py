"""Reading a recording or another tool's CSV table, in chunks, strictly.

``TableReader(path, rate_hz=None, sensor=None)`` reads the header (what the
columns mean: ``imu_tui.io.columns``); iterating it yields :class:`TableChunk`
blocks of about ``chunk_rows`` rows, so memory stays bounded however long the
file is (a 1 GB file is never loaded whole). Accepted (interfaces.md
"Recordings"):

- one header row, comma separated (tab or semicolon when the header has no
  comma), names case-insensitive, other tools' spellings and units too
  (``imu_tui.io.columns``: ``Time (s)``, ``AccX``, ``a_RS_S_x [m s^-2]``...);
  unknown columns are ignored; a logger's preamble before the header is
  skipped (``PREAMBLE_LINES``); ``columns`` / ``units`` / ``time_unit``
  (``--columns``, ``--units``, ``--time-unit``) name what a header does not, and
  with ``columns`` a file without a header row is read by position;
- units the header does not state settled from the first ``PEEK_ROWS`` rows
  (``imu_tui.io.guess``), said in ``reader.mapping_note``;
- time in s, ms, us, ns or ISO 8601 / clock-time text, never going backwards
  (repeats are spread, bursts and gaps handled by ``imu_tui.io.timeline``);
  epoch-like and text times start at 0; or ``rate_hz``, which always wins
  (then t_k = k / rate_hz, k from 0);
- acceleration in m/s^2, g, or raw counts with a sensor profile (argument,
  else the sidecar's ``sensor``); a missing axis reads as NaN;
- gyro (optional) in rad/s, °/s or counts;
- missing values: an empty or ``nan`` cell of a data column (every used column
  but time and ``seq``) is NaN in the chunk (``--record`` writes ``nan`` for an
  axis a device line lacked); a row with no value in any data column carries no
  sample and is skipped, counted in one warning (the airbrakes CX5 logs interleave
  such ESTIMATED rows with their RAW rows);
- truth (optional): ``ax_true_mps2``..., ``vx_true_mps``...;
- with ``temperature=True``, the first ``temp``/``temperature`` column (any unit;
  empty cells NaN) as ``chunk.temp``, its name in ``reader.temperature_column``;
- gzip-compressed files (``imu_tui.io.textstream``);
- a sidecar ``FILE.meta.json`` when present (``reader.meta``).

Bad input raises ``DataError`` ``file:line: what``: missing or unreadable
file, empty file, header only, no acceleration column, raw counts without a
profile, text in a used numeric column, an empty or NaN time (or ``seq``), inf,
binary data, a ragged row, time going backwards. Nothing before a bad
line is lost: the iteration yields the rows before it (as a last, shorter
chunk) and raises the DataError on the next step. A last line without its
newline that does not parse (a recording killed mid-write) is dropped with a
warning in ``reader.warnings``; one that parses is used, with a warning (it may
be cut inside its last cell).

Speed: each block (about ``chunk_rows`` whole lines of bytes) is parsed by one
call (``imu_tui.io.csvblocks``): the compiled parser of plain numeric blocks
(``imu_tui.io.fastparse``) in a run that has numba loaded, else one
``numpy.loadtxt`` call; ``benchmarks/table_io.py`` measures both against
``loadtxt``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io import guess
from imu_tui.io.chunk import ChunkReader, TableChunk
from imu_tui.io.columns import (
    COLUMNS_HINT,
    Column,
    ColumnMap,
    column_options,
    found_list,
    group_overrides,
    map_columns,
    recognise,
)
from imu_tui.io.csvblocks import BlockParser, missing_ok
from imu_tui.io.guess import iso_seconds
from imu_tui.io.profiles import SensorProfile, get_profile, sensor_option
from imu_tui.io.sidecar import sidecar_path
from imu_tui.io.sniff import (
    CP1252_NOTE,
    comment_block,
    decode_header,
    is_header,
    looks_like_raw_log,
    looks_numeric,
    metadata_rate,
)
from imu_tui.io.textstream import LINE_MAX, LineStream, is_binary, split_cells, split_header
from imu_tui.io.timeline import TimeRules

#: the TableChunk field of a column kind (other kinds: their own name)
_RAW_KEYS = {
    "accel_raw_extra": "accel_raw",
    "gyro_raw_extra": "gyro_raw",
    "accel_raw": "accel_raw",
    "gyro_raw": "gyro_raw",
}
PEEK_ROWS = 200  # rows read at opening to settle units the header does not state
PREAMBLE_LINES = 50  # non-blank lines before a header looked at (a logger's preamble)


#: |value| past which an SI acceleration (m/s², 1000 g) or rate (rad/s, about
#: 57 000 °/s) is no measurement but a wrong unit or a corrupt cell
PHYSICAL_LIMITS: dict[str, tuple[float, str]] = {
    "accel": (1e4, "m/s^2"),
    "atrue": (1e4, "m/s^2"),
    "gyro": (1e3, "rad/s"),
}


def _groups(line: str, delimiter: str, ncells: int) -> list[str] | None:
    """The upper row of a two-row header (gaitmap's ``sensor,left_sensor,right_sensor,
    …`` over ``axis,acc_x,acc_x,…``): as many cells as the header, none a number,
    a name repeated (it groups the columns below), or None."""
    cells = [c.strip().strip('"') for c in split_cells(line, delimiter)]
    named = [c for c in cells[1:] if c]
    if len(cells) != ncells or not named or any(looks_numeric(c) for c in named):
        return None
    return cells if len(set(named)) < len(named) else None


def _has_value(cells: list[str], index: int) -> bool:
    """Cell ``index`` of a peeked row holds a value (not empty, not ``nan``)."""
    cell = cells[index] if index < len(cells) else ""
    return bool(cell) and cell.lower().lstrip("+-") != "nan"


class TableReader(ChunkReader):
    """A CSV table opened for chunked reading (see the module docstring).

    Attributes (besides :class:`ChunkReader`'s):
        header: the column names as written (stripped); ``delimiter``: their separator.
        columns: what was found, e.g. ``{"time": "t_s", "accel": "mps2", "gyro":
            "radps", "truth": True, "raw": True}`` (``"time": None`` with a rate).
        sensor: the sensor profile used for raw columns, or None.
        warnings: messages about the file (dropped truncated line, ...).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        rate_hz: float | None = None,
        sensor: str | SensorProfile | None = None,
        chunk_rows: int = 65536,
        extras: bool = False,
        columns: str | dict[str, str] | None = None,
        units: str | dict[str, str] | None = None,
        time_unit: str | None = None,
        name: str | None = None,
        temperature: bool = False,
    ):
        super().__init__(path, rate_hz, chunk_rows, name)
        self.temperature = bool(temperature)
        self.temperature_column: str | None = None
        self.time_rules = TimeRules(self._where, self.warnings)
        self.extras = bool(extras)
        self._overrides, self._units = column_options(columns, units, time_unit)
        self._header_lines = 1
        stream = LineStream(self.path, self.warnings, self._where)
        try:
            self._read_header(stream)
        finally:
            stream.close()
        stream = LineStream(self.path, self.warnings, self._where)
        try:
            self._skip_header(stream)
            self._first_len, self._peek = self._peek_rows(stream)
        finally:
            stream.close()
        self._map_columns(sensor)

    # -- opening ------------------------------------------------------------
    def _read_header(self, stream: LineStream) -> None:
        line = stream.readline(LINE_MAX)
        while line and not line.strip():  # leading blank lines are not a header
            line = stream.readline(LINE_MAX)
        if not line:
            raise DataError.at(self._where, None, "empty file (no header row)")
        decoded = decode_header(line)  # UTF-8, or a header in cp1252 (°, ²: one byte)
        if decoded is None:
            raise DataError.at(self._where, 1, "binary data, not a CSV text file")
        if len(line) >= LINE_MAX and not line.endswith(b"\n"):
            raise DataError.at(
                self._where,
                1,
                f"the first line is longer than {LINE_MAX >> 20} MiB without a line end: "
                "not a CSV header",
            )
        if decoded[1]:
            self.warnings.append(f"{self._where}:1: {CP1252_NOTE}")
        text = decoded[0].lstrip("\ufeff").strip()
        self.delimiter, self.header = split_header(text)
        if self._overrides and len(self.header) == 1 and len(text.split()) >= 2:
            self.delimiter, self.header = " ", text.split()  # blank-separated: --columns
        text = self._skip_preamble(stream, text)
        if self._overrides and all(looks_numeric(c) for c in self.header if c):
            # no header, but --columns names the columns by position
            self.header = [str(i + 1) for i in range(len(self.header))]
            self._header_lines = self._comment_lines
            return
        if looks_like_raw_log(text):
            self._raw_log_hook()
        if all(looks_numeric(c) for c in self.header if c):
            raise DataError.at(
                self._where,
                self._comment_lines + 1,
                "no header row (the first line is numbers); "
                "add one, e.g. t_s,ax_mps2,ay_mps2,az_mps2",
            )

    def _skip_preamble(self, stream: LineStream, text: str) -> str:
        """A logger's preamble (``Logger v2``, ``Fs,100``, ...) before the header:
        when the first line names no acceleration column but one of the next
        ``PREAMBLE_LINES`` non-blank lines does, that line is the header. A rate
        line in the preamble is kept (``file_rate_hz``). Returns the header's text."""
        self.file_rate_hz: float | None = metadata_rate(text)
        self.groups: list[str] | None = None  # a two-row header's upper row (gaitmap)
        self._comment_lines = 0  # "#" lines before a headerless table
        if map_columns(self.header).accel is not None:
            return text
        if all(looks_numeric(c) for c in self.header if c):
            return text
        seen: list[str] = [text]
        for _ in range(PREAMBLE_LINES * 4):
            line = stream.readline(LINE_MAX)
            if not line or len(seen) > PREAMBLE_LINES or is_binary(line):
                break
            cand = line.decode("utf-8").strip()
            if not cand:
                continue
            delimiter, cells = split_header(cand)
            if self._overrides and len(cells) == 1 and len(cand.split()) >= 2:
                delimiter, cells = " ", cand.split()  # blank-separated: --columns
            if all(looks_numeric(c) for c in cells if c):
                if comment_block(seen, len(cells)):  # "# logged by …" before a headerless table
                    self._comment_lines = len(seen)
                    rates = {r for r in map(metadata_rate, seen) if r is not None}
                    self.file_rate_hz = rates.pop() if len(rates) == 1 else None
                    self.delimiter, self.header = delimiter, cells
                    return cand
                if len(seen) == 2 and is_header(seen[1]):  # two rows of names, no accel
                    lower = split_header(seen[1])
                    groups = _groups(seen[0], lower[0], len(lower[1]))
                    if groups is not None:  # (mocap: L_TOE,L_TOE,… over x,y,z,…)
                        self.delimiter, self.header = lower
                        self.groups, self._header_lines = groups, 2
                        return seen[1]
                break  # data before any header: the first line stays the header
            if map_columns(cells).accel is not None:
                rates = {r for r in map(metadata_rate, seen) if r is not None}
                self.file_rate_hz = rates.pop() if len(rates) == 1 else None
                self.delimiter, self.header = delimiter, cells
                self._header_lines = len(seen) + 1
                self.groups = _groups(seen[-1], delimiter, len(cells))
                if self.groups is None or len(seen) > 1:
                    self.warnings.append(
                        f"{self._where}: {len(seen)} line(s) before the header skipped "
                        f"(first: {seen[0][:40]!r})"
                    )
                return cand
            seen.append(cand)
        return text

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

    def _skip_header(self, stream: LineStream) -> int:
        """Read past the preamble, the header and the blank lines among them; the
        number of lines read."""
        line_no = skipped = 0
        while skipped < self._header_lines:
            line = stream.readline(LINE_MAX)
            if not line:
                break
            line_no += 1
            skipped += bool(line.strip())
        return line_no

    def _peek_rows(self, stream: LineStream) -> tuple[int, list[list[str]]]:
        """(length of the first data line, the cells of up to ``PEEK_ROWS`` rows)."""
        rows: list[list[str]] = []
        first = 0
        for _ in range(PEEK_ROWS + 1000):
            line = stream.readline(LINE_MAX)
            if not line or len(rows) >= PEEK_ROWS:
                break
            if line.strip():
                first = first or len(line)
                text = line.decode("utf-8", errors="replace").strip()
                rows.append([c.strip().strip('"') for c in split_cells(text, self.delimiter)])
        if not rows:
            raise DataError.at(self._where, 1, "header only: no data rows")
        return first, rows

    def _peek_values(self, cols: list[Column]) -> np.ndarray:
        """(rows, len(cols)) floats of the peeked rows (NaN where a cell is no number)."""
        out = np.full((len(self._peek), len(cols)), np.nan)
        for i, cells in enumerate(self._peek):
            for j, c in enumerate(cols):
                try:
                    out[i, j] = float(cells[c.index])
                except (ValueError, IndexError):
                    pass
        return out

    def _grouped_overrides(self) -> dict[str, str]:
        """``--columns`` with a two-row header's ``GROUP/NAME`` as positions, a
        quantity not named following the named one's group (``group_overrides``)."""
        overrides, self._group_note = group_overrides(self.header, self.groups, self._overrides)
        return overrides

    def _map_columns(self, sensor: str | SensorProfile | None) -> None:
        try:
            overrides = self._grouped_overrides()
            m = map_columns(self.header, self.extras, overrides, self._units)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        found = found_list(self.header, groups=self.groups)
        if m.accel is None:
            raise DataError.at(
                self._where,
                1,
                f"no acceleration column (ax_mps2, AccX, acc_x, Accelerometer X (g), ...): "
                f"found {found}; name them with {COLUMNS_HINT}",
            )
        if m.time is None and self.rate_hz is None and self.file_rate_hz is not None:
            self.rate_hz = self.file_rate_hz
            self.warnings.append(
                f"{self._where}: rate {self.rate_hz:g} Hz from the file's own rate line"
            )
        if m.time is None and self.rate_hz is None:
            first = self._peek_values([Column(0, self.header[0], "index")])[:, 0]
            counts = len(first) > 1 and bool(np.all(np.diff(first) == 1))
            name = repr(self.header[0]) if self.header[0] else "(unnamed: an index)"
            hint = f"; its first column {name} counts samples" if counts else ""
            raise DataError.at(
                self._where,
                1,
                f"no time column (t_s, time, timestamp, ...): give --rate HZ or --columns t=NAME "
                f"(found {found}){hint}",
            )
        if m.time is not None and self.rate_hz is not None:
            self.warnings.append(
                f"{self._where}: --rate {self.rate_hz:g} Hz used, the time column {m.time} "
                "ignored (an explicit --rate wins)"
            )
            m.cols = [c for c in m.cols if c.kind != "time"]
            m.time = None
            m.labels.pop("time", None)
            if "time" in m.unknown:
                m.unknown.remove("time")
        self.sensor: SensorProfile | None = None
        self._settle_units(m, sensor)
        if m.need_profile:
            self.sensor = self._profile(sensor)
        elif isinstance(sensor, SensorProfile):
            self.sensor = sensor
        if self.temperature:
            self._add_temperature(m)
        self.columns = m.summary()
        self.mapping = m
        self._cols = m.cols
        # the chunk's (n, 3) fields whose three axes all come from columns (made
        # without a NaN fill first)
        axes: dict[str, set[int]] = {}
        for col in self._cols:
            if col.kind not in ("time", "seq", "temp"):
                axes.setdefault(_RAW_KEYS.get(col.kind, col.kind), set()).add(col.axis)
        self._filled = frozenset(k for k, a in axes.items() if a == {0, 1, 2})
        self._t0 = self._time_origin()
        self._counts_checked = not m.need_profile

    def _add_temperature(self, m: ColumnMap) -> None:
        """The first ``temp``/``temperature`` column not otherwise used, as kind "temp"."""
        used = {c.index for c in m.cols}
        for i, name in enumerate(self.header):
            r = recognise(name) if i not in used else None
            if r is not None and r.what == "temp":
                m.cols.append(Column(i, name, "temp", allow_nan=True))
                self.temperature_column = name
                return

    @property
    def mapping_note(self) -> str:
        """The column mapping chosen, one line (``t=Time (s) [s], ax..az=...``);
        with a rate: ``t=k/100 Hz`` in front."""
        note = self.mapping.note
        if self.mapping.time is None and self.rate_hz is not None:
            note = f"t=k/{self.rate_hz:g} Hz" + (", " + note if note else "")
        if self.groups:  # a two-row header: which group the used columns are under
            used = dict.fromkeys(self.groups[c.index] for c in self._cols if c.kind != "time")
            follows = f"; {self._group_note}" if self._group_note else ""
            note += f" under {', '.join(used)} (two-row header{follows})"
        return note + "".join(f" ({g})" for g in self._guessed)

    def _settle_units(self, m: ColumnMap, sensor: str | SensorProfile | None) -> None:
        """Units neither the header nor --units state, from the peeked rows."""
        self._guessed: list[str] = []
        tcol = next((c for c in m.cols if c.kind == "time"), None)
        first = self._peek[0] if self._peek else []  # (a short first row: ragged, later)
        if tcol is not None and tcol.index < len(first) and not looks_numeric(first[tcol.index]):
            cell = self._peek[0][tcol.index]
            try:
                iso_seconds(cell)
            except ValueError:
                raise DataError.at(
                    self._where,
                    self._header_lines + 1,
                    f"time column {tcol.name} is neither a number nor ISO 8601 date-time: "
                    f"{cell[:40]!r}",
                ) from None
            tcol.iso = True
            m.set_unit("time", "s")
            m.units["time"] = "ISO 8601"
        if "time" in m.unknown and tcol is not None:
            unit, why = guess.time_unit(self._peek_values([tcol])[:, 0])
            m.set_unit("time", unit)
            self._guessed.append(f"time unit {unit}: {why}; --time-unit sets it")
        accel_unit: str | None = m.units.get("accel")
        if "accel" in m.unknown:
            cols = [c for c in m.cols if c.kind == "accel"]
            accel_unit, why = guess.accel_unit(self._peek_values(cols))
            has_profile = sensor_option(sensor) is not None or bool(self.meta.get("sensor"))
            if accel_unit is None or (accel_unit == "counts" and not has_profile):
                what = "reads like raw counts" if accel_unit == "counts" else "cannot be told"
                raise DataError.at(
                    self._where,
                    1,
                    f"the acceleration unit of {m.labels['accel'][0]} is not in the header and "
                    f"{what} ({why}): give --units accel=g|mg|m/s2"
                    + (" or --sensor PROFILE" if accel_unit == "counts" else ""),
                )
            m.set_unit("accel", accel_unit)
            self._guessed.append(f"accel unit {accel_unit}: {why}")
        if "gyro" in m.unknown:
            cols = [c for c in m.cols if c.kind == "gyro"]
            unit, why = guess.gyro_unit(self._peek_values(cols), accel_unit)
            m.set_unit("gyro", unit)
            self._guessed.append(f"gyro unit {unit}: {why}")
            if why == "assumed":
                self.warnings.append(
                    f"{self._where}: the gyro unit of {m.labels['gyro'][0]} is not in the "
                    "header: read as deg/s; give --units gyro=rad/s if it is not"
                )

    def _time_origin(self) -> float:
        """The time subtracted from every stamp (s): the first sample's when it is
        text (ISO 8601, a clock time) or epoch-like (> ``EPOCH_S``, e.g. ns since
        1970), else 0."""
        tcol = next((c for c in self._cols if c.kind == "time"), None)
        if tcol is None or not self._peek:
            return 0.0
        data = [c.index for c in self._cols if missing_ok(c)]
        first = next(  # the first row with a sample (rows without one are skipped)
            (r for r in self._peek if any(_has_value(r, i) for i in data)), self._peek[0]
        )
        try:
            cell = first[tcol.index]
            t = iso_seconds(cell) if tcol.iso else float(cell) * tcol.scale
        except (ValueError, IndexError):
            return 0.0
        return t if tcol.iso or t > guess.EPOCH_S else 0.0

    def _profile(self, sensor: str | SensorProfile | None) -> SensorProfile:
        given = sensor_option(sensor)
        if given is not None:
            return given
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
        stream = LineStream(self.path, self.warnings, self._where)
        try:
            yield from self.time_rules.run(self._chunks(stream))
        finally:
            stream.close()

    def _chunks(self, stream: LineStream) -> Iterator[TableChunk]:
        line_no = self._skip_header(stream)
        block_bytes = self.chunk_rows * max(self._first_len, 8)
        self._t_last: float | None = None
        self._days = 0  # clock times (HH:MM:SS): midnights passed so far
        self._days_warned = False
        self._clock_last: float | None = None  # the last clock reading, s since midnight
        parser = BlockParser(
            self._where, self.delimiter, len(self.header), self._cols, self.warnings
        )
        self._empty_rows, self._empty_first = 0, 0
        while True:
            data = stream.block(block_bytes)
            self.bytes_read = stream.raw.tell()
            if not data:
                self._note_empty()
                if self._empty_rows and not self.rows:
                    raise DataError.at(
                        self._where,
                        self._empty_first,
                        f"no sample: none of the {self._empty_rows} rows has a value in the "
                        f"used columns ({', '.join(c.name for c in self._cols if missing_ok(c))})",
                    )
                if parser.padding:
                    self.warnings.append(
                        f"{self._where}: {parser.padding} line(s) of NUL bytes only skipped "
                        "(a logger's padding)"
                    )
                return
            values, lines, n_lines, error = parser.parse(data, line_no + 1, stream.cut)
            line_no += n_lines
            if values.shape[0] and not np.isfinite(values).all():
                values, lines = self._drop_empty(values, lines)
            if values.shape[0]:
                good, bad = self._validate(values, lines)
                if bad is not None:  # NaN/inf or time going backwards: earlier than `error`
                    values, lines, error = values[:good], lines[:good], bad
                if values.shape[0]:
                    # the rows before a bad line are delivered; the error comes next
                    yield self._make_chunk(values, lines)
            if error is not None:
                self._note_empty()
                raise error

    def _drop_empty(self, values: np.ndarray, lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows that carry a sample: a row whose data cells (every used column
        but time and the counter) are all missing (NaN: empty or ``nan``) is left
        out and counted (the airbrakes CX5 logs interleave such records: RAW rows
        with the accelerometer, ESTIMATED rows without). A row missing some cells
        keeps NaN there (a lost axis: the filters only predict at it)."""
        data = [j for j, c in enumerate(self._cols) if missing_ok(c)]
        empty = np.isnan(values[:, data]).all(axis=1)
        if not empty.any():
            return values, lines
        if not self._empty_rows:
            self._empty_first = int(lines[np.argmax(empty)])
        self._empty_rows += int(np.count_nonzero(empty))
        return values[~empty], lines[~empty]

    def _note_empty(self) -> None:
        """The warning of the rows ``_drop_empty`` left out (once per file)."""
        if not self._empty_rows:
            return
        note = (
            f"{self._where}: {self._empty_rows} rows with no value in the used columns skipped "
            f"(first at line {self._empty_first}; interleaved records?)"
        )
        if note not in self.warnings:
            self.warnings.append(note)

    def _validate(self, values: np.ndarray, lines: np.ndarray) -> tuple[int, DataError | None]:
        """(number of leading good rows, DataError of the first bad row or None).

        Bad: inf anywhere, NaN in the time or counter column (NaN in a data
        column is a missing value: ``csvblocks.missing_ok``), an SI value beyond
        ``PHYSICAL_LIMITS`` (1e308 is no acceleration), time going backwards
        (also across chunks; a repeated stamp is fine: ``imu_tui.io.timeline``
        spreads it). Only the first bad row is named.
        """
        n = values.shape[0]
        first, error = n, None
        if not np.isfinite(values).all():
            bad = ~np.isfinite(values)
            for j, col in enumerate(self._cols):
                if col.allow_nan or missing_ok(col):
                    bad[:, j] &= ~np.isnan(values[:, j])
            if bad.any():
                i, j = np.argwhere(bad)[0]
                first = int(i)
                error = DataError.at(
                    self._where,
                    int(lines[i]),
                    f"{self._cols[j].name} is {float(values[i, j])}: NaN and inf are not accepted",
                )
        for j, col in enumerate(self._cols):  # SI values no sensor can read
            limit = PHYSICAL_LIMITS.get(col.kind)
            if limit is None or first == 0:
                continue
            v = values[:first, j]
            # cheap and exact: |v·s| = |v|·|s| and rounding is monotonic, so no
            # |v·s| exceeds the limit when max|v|·|s| does not (NaN: look closer)
            scale = abs(col.scale)
            if -float(v.min()) * scale <= limit[0] and float(v.max()) * scale <= limit[0]:
                continue
            with np.errstate(invalid="ignore", over="ignore"):
                over = np.flatnonzero(np.abs(values[:first, j] * col.scale) > limit[0])
            if over.size:
                i = int(over[0])
                first = i
                error = DataError.at(
                    self._where,
                    int(lines[i]),
                    f"{col.name} is {float(values[i, j]):g}: beyond ±{limit[0]:g} {limit[1]}, "
                    "not a measurement (check the column's unit, --units)",
                )
        tcol = next((j for j, c in enumerate(self._cols) if c.kind == "time"), None)
        if tcol is not None and first > 0:
            col = self._cols[tcol]
            if col.iso:
                self._past_midnight(values[:first, tcol], lines)
            t = values[:first, tcol] * col.scale
            prev = np.concatenate([[-np.inf if self._t_last is None else self._t_last], t[:-1]])
            back = np.flatnonzero(t < prev)
            if back.size:
                i = int(back[0])
                name = self.columns["time"]
                first = i
                error = DataError.at(
                    self._where,
                    int(lines[i]),
                    f"time goes backwards: {name}={t[i]:.9g} after {prev[i]:.9g} (must increase)",
                )
        return first, error

    def _past_midnight(self, t: np.ndarray, lines: np.ndarray) -> None:
        """Clock times of day (``HH:MM:SS``: s since midnight, all below 86 400) go on
        past midnight, in place: each stamp takes the day that puts it nearest the
        stamp before it, n_k = n_(k-1) + round((c_(k-1) - c_k) / 86 400) for clock
        readings c, so 23:59:59.99 -> 00:00:00 is 0.01 s on, and a real step back stays
        one (then refused). One warning at the first midnight. ISO date-times (s since
        1970) are left as they are."""
        if not t.size or not float(np.max(t)) < 86_400.0:
            return
        prev = t[0] if self._clock_last is None else self._clock_last
        steps = np.rint(-np.diff(np.concatenate([[prev], t])) / 86_400.0)
        days = self._days + np.cumsum(steps)
        self._clock_last = float(t[-1])
        if days.any() and not self._days_warned:
            i = int(np.flatnonzero(days)[0])
            self._days_warned = True
            self.warnings.append(
                f"{self._where}:{int(lines[i])}: the clock times pass midnight here; "
                "the time goes on from 24:00"
            )
        self._days = int(days[-1])
        t += 86_400.0 * days

    def _make_chunk(self, values: np.ndarray, lines: np.ndarray) -> TableChunk:
        """Rows already checked by ``_validate`` -> a TableChunk in SI units."""
        n = values.shape[0]
        nan3 = lambda: np.full((n, 3), np.nan)  # noqa: E731
        filled = self._filled

        def new3(key: str) -> np.ndarray:  # NaN for an axis no column gives
            return np.empty((n, 3)) if key in filled else nan3()

        out: dict[str, np.ndarray | None] = {
            "accel": new3("accel"),
            "gyro": new3("gyro"),
            "accel_raw": None,
            "gyro_raw": None,
            "vtrue": None,
            "atrue": None,
            "seq": None,
            "temp": None,
        }
        t = None
        for j, col in enumerate(self._cols):
            v = values[:, j]
            if col.kind == "time":
                t = v * col.scale if col.scale != 1.0 else v.copy()
                self._t_last = float(t[-1])  # as _validate compares it
                if self._t0:
                    t -= self._t0
            elif col.kind == "seq":
                out["seq"] = v.astype(np.int64)
            elif col.kind == "temp":
                out["temp"] = v.copy()
            else:
                key = _RAW_KEYS.get(col.kind, col.kind)
                if out[key] is None:
                    out[key] = new3(key)
                target = out[key]
                assert target is not None
                target[:, col.axis] = v * col.scale if col.scale != 1.0 else v
        if not self._counts_checked:
            self._counts_checked = True
            assert out["accel_raw"] is not None
            gyro_raw = out["gyro_raw"] if out["gyro_raw"] is not None else nan3()
            self._check_range(out["accel_raw"], gyro_raw, int(lines[0]))
        if self.columns["accel"] == "raw":
            assert self.sensor is not None and out["accel_raw"] is not None
            out["accel"] = self.sensor.accel_to_si(out["accel_raw"])
        if self.columns["gyro"] == "raw":
            assert self.sensor is not None and out["gyro_raw"] is not None
            out["gyro"] = self.sensor.gyro_to_si(out["gyro_raw"])
        if t is None:
            t = self._rate_times(n)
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
            temp=out.get("temp"),
        )
