"""Reading a raw serial log -- the lines as a board printed them -- in chunks.

A log captured with ``cat /dev/ttyACM0 > log.txt`` (or any file of device
lines) is read through the same :class:`~imu_tui.io.framing.LineFramer` and
:class:`~imu_tui.io.parsers.LineParser` as the serial source, so every line
format of interfaces.md is accepted: ``lsm6`` ``A: … G: …``, ``lsm303``
``A: … M: …``, ``ahrs`` ``!ANG:…,AN:…``, plain numbers (``csv``) and Serial
Plotter pairs. ``open_table`` hands such a file (``imu_tui.io.sniff.is_raw_log``)
to :class:`RawLogReader`; iterating it yields the same
:class:`~imu_tui.io.chunk.TableChunk` fields as a CSV.

Rules:

- **format**: the most common among the first 50 data lines (a capture that
  starts inside a line must not decide it), then held (a line of another
  shape is malformed). Lines without accelerometer values (``l3g``, ``ahrs``
  without ``,AN:…``) are refused: no acceleration to read.
- **profile**: ``sensor`` (``--sensor``), else the detected format's default
  (``lsm6`` -> minimu9v5, ``lsm303`` -> minimu9v2, ``ahrs`` -> minimu9-ahrs,
  plain numbers and plotter pairs -> ``si``, i.e. m/s^2 and rad/s). Plain
  integers whose acceleration is far beyond any real one (median |a| > 100,
  i.e. > 10 g read as m/s^2) are raw counts: without ``--sensor`` that is a
  DataError asking for it, not a silent guess.
- **time**: an explicit ``rate_hz`` (``--rate``) always wins: t_k = k / rate_hz,
  k counting the data lines from 0 (malformed lines and device messages take no
  time slot). Else plain-number lines with a leading time column (4, 7 or 10
  numbers: ``t,ax,ay,az[,gx,gy,gz[,mx,my,mz]]``) carry their own time:
  **milliseconds** when every voting line's time is an integer (``millis()``),
  else seconds; ``time_unit`` (``--time-unit``) sets it. Those stamps pass
  :class:`~imu_tui.io.timeline.DeviceClock` (one garbled value or a wrap does not
  drop the rest). Else a rate line of the log (``Fs,100``, ``# rate: 100``:
  ``imu_tui.io.sniff.metadata_rate``) when all such lines agree. Eleven or more
  numbers are read as a, g, m and the rest ignored (with a warning); exactly
  11 whose last two are the pololu-sensors logger's millisecond stamps
  (``ax ay az gx gy gz mx my mz t_accgyr_ms t_mag_ms``, ``pololu_stamps``) take
  their time from column 10 (ms, or ``time_unit``), with a warning; other such
  logs need a rate (the message suggests ``--columns t=N,…``). Then the time
  rules of ``imu_tui.io.timeline`` (repeats, bursts, gaps) as for tables.
- **units**: plain numbers are m/s^2 and rad/s, or ``units`` (``--units
  accel=g,gyro=deg/s``); a first chunk that is not about 1 g warns.
- **bad lines**: device messages (banners, ``Failed to …``) are skipped and
  counted; malformed lines (garbage, cut or overlong lines, another format) are
  skipped and counted by reason (:class:`Skips`), the first three named in
  ``reader.warnings``, those before the first data line (a wrong baud rate at
  boot) apart. A file without a single data line is a DataError naming the
  reasons, and so is one where more than half the lines after the first data line
  are malformed (raised at the end of the iteration: never a run on the rest).
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.chunk import ChunkReader, TableChunk
from imu_tui.io.columns import UNIT_SCALES, column_options
from imu_tui.io.framing import LineFramer
from imu_tui.io.parsers import (
    DEFAULT_PROFILE,
    LineParser,
    ParsedLine,
    count_values,
    parse_line,
    value_cells,
)
from imu_tui.io.profiles import SensorProfile, get_profile, sensor_option
from imu_tui.io.sniff import metadata_rate
from imu_tui.io.textstream import HEADER_MAX, LineStream
from imu_tui.io.timeline import DeviceClock, TimeRules

VOTE_LINES = 50  # data lines whose most common format is the stream's
COUNTS_MPS2 = 100.0  # median |a| above this (> 10 g) in an "si" log: raw counts
_INT_TEXT = re.compile(r"\s*[+-]?\d+(?=\s*[,;\s])")

#: the formats read a block at a time (``regular_lines``): the second label's letter
_BLOCK_FORMATS = {"lsm6": ord("G"), "lsm303": ord("M")}
_TO_SPACES = bytes.maketrans(b"AGM:", b"    ")
_LF, _CR, _COLON = 10, 13, 58


def _mask_table(values: bytes) -> bytes:
    """A ``bytes.translate`` table: the bytes of ``values`` -> 1, every other -> 0."""
    return bytes(1 if i in values else 0 for i in range(256))


_DIGITS, _SIGNS, _BLANKS = b"0123456789", b"+-", b" \t"
_IS_TOKEN = _mask_table(_DIGITS + _SIGNS)
_IS_SIGN = _mask_table(_SIGNS)
_IS_SPECIAL = bytes(1 - v for v in _mask_table(_DIGITS + _SIGNS + _BLANKS))


def regular_lines(data: bytes, second: int, max_line: int) -> np.ndarray:
    """Which lines of ``data`` (whole lines, each ending with ``\\n``) are plain
    ``A: a a a  X: b b b`` lines (X = chr(second): ``G`` for lsm6, ``M`` for
    lsm303), the (L,) bool mask, by vectorised byte checks.

    True exactly when the line is what the per-line parser reads as data of that
    format from ASCII: optional blanks (space, tab), ``A:``, three integers
    ``[+-]?[0-9]+``, ``X:``, three integers, optional blanks, at most one ``\\r``
    before the newline; blanks between the integers and before ``X:``, no other
    byte, at most ``max_line`` bytes (the framer's bound). Anything else (blank
    lines, messages, garbage, another format) is False: the caller parses those
    lines one by one. (Masks of bytes come from ``bytes.translate``: one C pass each.)
    """

    def mask(table: bytes) -> np.ndarray:
        return np.frombuffer(data.translate(table), dtype=np.bool_)

    buf = np.frombuffer(data, dtype=np.uint8)
    special = np.flatnonzero(mask(_IS_SPECIAL))  # not a digit, sign or blank: ~6 a line
    what = buf[special]
    ends = special[what == _LF]
    L = ends.shape[0]
    if L == 0:
        return np.zeros(0, dtype=np.bool_)
    last = buf.shape[0] - 1
    starts = np.empty(L, dtype=np.int64)
    starts[:1] = 0
    starts[1:] = ends[:-1] + 1
    ok = (ends - starts <= max_line) & (ends > starts)

    def line_of(positions: np.ndarray) -> np.ndarray:  # the line of each position
        return np.searchsorted(ends, positions)

    is_a, is_x, is_colon, is_cr = (what == ord("A"), what == second, what == _COLON,
                                   what == _CR)  # fmt: skip
    other = ~(is_a | is_x | is_colon | is_cr | (what == _LF))
    ok[line_of(special[other])] = False  # no other byte
    a_pos, x_pos = special[is_a], special[is_x]
    a_line, x_line = line_of(a_pos), line_of(x_pos)
    ok &= np.bincount(a_line, minlength=L) == 1
    ok &= np.bincount(x_line, minlength=L) == 1
    ok &= np.bincount(line_of(special[is_colon]), minlength=L) == 2
    cr = special[is_cr]
    ok[line_of(cr[buf[np.minimum(cr + 1, last)] != _LF])] = False  # \r only before the newline
    token = mask(_IS_TOKEN)
    sign = np.flatnonzero(mask(_IS_SIGN))  # only first in a token, then a digit
    after = buf[np.minimum(sign + 1, last)]
    bad = (token[np.maximum(sign - 1, 0)] & (sign > 0)) | (after < 48) | (after > 57)
    ok[line_of(sign[bad])] = False
    a_at = np.array(starts)
    x_at = np.minimum(starts + 1, last)
    a_at[a_line] = a_pos  # (lines already refused keep any index inside the buffer)
    x_at[x_line] = x_pos
    a_at, x_at = np.where(ok, a_at, starts), np.where(ok, x_at, np.minimum(starts + 1, last))
    ok &= (a_at < x_at) & (buf[np.minimum(a_at + 1, last)] == _COLON)
    ok &= buf[np.minimum(x_at + 1, last)] == _COLON
    b = buf[np.maximum(x_at - 1, 0)]
    ok &= (b == 32) | (b == 9)  # a blank before the second label
    # three integers after each label, none before "A:" (a token starts after a blank
    # or a colon); with the colons, X and \r placed, only blanks are left before "A:"
    first = np.flatnonzero(token[1:] & ~token[:-1]) + 1
    if token[0]:
        first = np.concatenate([[0], first])
    before = lambda q: np.searchsorted(first, q)  # noqa: E731  # token starts before q
    at_a, at_x = before(a_at), before(x_at)
    ok &= (at_a == before(starts)) & (at_x - at_a == 3) & (before(ends) - at_x == 3)
    return ok


def parse_regular(data: bytes) -> np.ndarray | None:
    """The six integers of each line of ``data`` (lines ``regular_lines`` accepted),
    (n, 6) float64, or None if numpy refuses them (then the lines go one by one)."""
    import io

    try:
        values = np.loadtxt(
            io.BytesIO(data.translate(_TO_SPACES)), dtype=np.float64, comments=None, ndmin=2
        )
    except ValueError:
        return None
    return values if values.shape[1] == 6 else None


class RawLogReader(ChunkReader):
    """A raw serial log opened for chunked reading (see the module docstring).

    Attributes (besides :class:`ChunkReader`'s):
        fmt: the detected line format (``"lsm6"``, ``"csv"``, ...).
        columns: what was found, e.g. ``{"time": None, "accel": "raw", "gyro":
            "raw", "truth": False, "raw": True, "format": "lsm6", "raw_log": True}``
            (``"time"``: None with a rate, else ``"t_s"`` / ``"t_ms"``, the unit
            assumed for the lines' leading time column); ``accel``/``gyro`` are
            ``"mps2"``/``"radps"`` with the ``si`` profile.
        sensor: the sensor profile used.
        warnings: messages about the file (skipped lines, ignored options).
        malformed, messages: lines skipped by the last iteration.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        rate_hz: float | None = None,
        sensor: str | SensorProfile | None = None,
        chunk_rows: int = 65536,
        units: str | dict[str, str] | None = None,
        time_unit: str | None = None,
        name: str | None = None,
    ):
        super().__init__(path, rate_hz, chunk_rows, name)
        self.time_rules = TimeRules(self._where, self.warnings)
        self.malformed = 0
        self.messages = 0
        self.metadata = 0
        self.skips = Skips()
        self._sensor_arg = sensor
        self._counts_checked = sensor is not None
        self._range_checked = bool(units)  # --units: the user has said what the numbers are
        _, self._units = column_options(None, units, time_unit)
        self._open()

    # -- opening ------------------------------------------------------------
    def _open(self) -> None:
        """Find the line format, time column and profile (or DataError).

        The format (and, for plain numbers, the count per line) is the most
        common among the first ``VOTE_LINES`` data lines, so a capture that
        starts inside a line (``   296   -415   -340`` cut from an lsm6 line)
        does not set the stream to the wrong format.
        """
        framer = LineFramer()
        stream = LineStream(self.path, self.warnings, self._where)
        found: list[tuple[str, int, ParsedLine, int]] = []  # (fmt, count, line, length)
        lines = messages = 0
        skips = Skips()
        rates: set[float] = set()
        try:
            while len(found) < VOTE_LINES:
                raw = stream.readline(HEADER_MAX)
                if not raw:
                    break
                lines += 1
                framed = framer.feed(raw if raw.endswith(b"\n") else raw + b"\n")
                if not framed and raw.strip() and len(raw) >= framer.max_line:
                    skips.add(lines, f"line longer than {framer.max_line} bytes")
                for line in framed:
                    p = parse_line(line)
                    rate = metadata_rate(line)
                    if rate is not None:
                        rates.add(rate)
                    elif p.kind == "data":
                        count = count_values(p.text) if p.fmt == "csv" else 0
                        found.append((str(p.fmt), count, p, len(raw)))
                    elif p.kind == "message":
                        messages += 1
                    else:
                        skips.add(lines, p.text)
        finally:
            stream.close()
        if not found:
            raise DataError.at(
                self._where,
                None,
                f"no data line in a raw serial log ({lines} lines: {messages} device "
                f"message(s), {skips.count} malformed{skips.why()})",
            )
        self.file_rate_hz: float | None = rates.pop() if len(rates) == 1 else None
        if len(rates) > 1:
            self.warnings.append(
                f"{self._where}: rate lines disagree ({', '.join(f'{r:g}' for r in sorted(rates))}"
                " Hz): none used"
            )
        votes = Counter((f, c) for f, c, _, _ in found)
        (fmt, count), _ = votes.most_common(1)[0]
        _, _, first, self._first_len = next(x for x in found if x[:2] == (fmt, count))
        self.fmt: str = fmt
        self.n_values: int | None = count or None
        if first.accel is None:  # l3g (gyro only), ahrs without ",AN:..."
            raise DataError.at(
                self._where,
                None,
                f"{self.fmt} lines carry no acceleration to read"
                + (" (no ',AN:...' values)" if self.fmt == "ahrs" else " (gyro only)"),
            )
        self.sensor = self._profile(self._sensor_arg)
        self._time_scale: float | None = None  # time divisor: 1000 for ms, 1 for s
        self._time_name: str | None = None
        self._time_col: int | None = None  # 0-based: the time's column (None: col 1)
        voters = [p for f, c, p, _ in found if (f, c) == (fmt, count)]
        pololu = self.fmt == "csv" and self.n_values == 11 and pololu_stamps(voters)
        if pololu and self.rate_hz is None:
            # the pololu-sensors layout: ax ay az gx gy gz mx my mz t_accgyr_ms t_mag_ms
            unit = self._units.get("time") or "ms"
            self._time_scale = 1.0 / UNIT_SCALES["time"][unit]  # type: ignore[operator]
            self._time_name, self._time_col = f"t_{unit}", POLOLU_TIME
            stamps = np.array([_nth(p.text, POLOLU_TIME) for p in voters]) / self._time_scale
            steps = np.diff(stamps)
            steps = steps[steps > 0]
            self._typical_dt = float(np.median(steps)) if steps.size else 0.01
            self.warnings.append(
                f"{self._where}: 11 numbers per line read as the pololu-sensors layout "
                f"ax ay az gx gy gz mx my mz t_ms t_mag_ms: time from column 10 [{unit}] "
                "(--rate HZ overrides it, --time-unit sets its unit)"
            )
        elif first.time is not None and self.rate_hz is not None:
            self.warnings.append(
                f"{self._where}: --rate {self.rate_hz:g} Hz used, the lines' time column "
                "ignored (an explicit --rate wins)"
            )
        elif first.time is not None:
            # ms when every voting line's time is an integer (millis()), else s
            is_int = all(_INT_TEXT.match(p.text) is not None for p in voters)
            unit = self._units.get("time") or ("ms" if is_int else "s")
            self._time_scale = 1.0 / UNIT_SCALES["time"][unit]  # type: ignore[operator]
            self._time_name = f"t_{unit}"
            stamps = np.array([p.time for p in voters], dtype=float) / self._time_scale
            steps = np.diff(stamps)
            steps = steps[steps > 0]
            self._typical_dt = float(np.median(steps)) if steps.size else 0.01
        elif self.rate_hz is None and self.file_rate_hz is not None:
            self.rate_hz = self.file_rate_hz
            self.warnings.append(
                f"{self._where}: rate {self.rate_hz:g} Hz from the file's own rate line"
            )
        elif self.rate_hz is None and self.fmt == "csv":
            n = self.n_values or 0
            hint = (
                "; or, if a column holds the time, name it and the axes: --columns "
                "t=N,ax=1,ay=2,az=3,gx=4,gy=5,gz=6 (the pololu-sensors layout: t=10)"
                if n >= 11
                else ""
            )
            raise DataError.at(
                self._where,
                None,
                f"no header row and no time column: plain numbers ({n} per line) "
                "are read as a raw serial log and need --rate HZ (or add a CSV header row, "
                f"e.g. t_s,ax_mps2,ay_mps2,az_mps2){hint}",
            )
        elif self.rate_hz is None:
            raise DataError.at(
                self._where,
                None,
                f"raw serial log of {self.fmt} lines without a time column: give --rate HZ",
            )
        if self.n_values is not None and self.n_values >= 11 and self._time_col is None:
            self.warnings.append(
                f"{self._where}: {self.n_values} numbers per line read as ax ay az gx gy gz "
                f"mx my mz; columns 10-{self.n_values} ignored (time from --rate)"
            )
        si = self.sensor.raw_is_float
        self.columns: dict[str, Any] = {
            "time": self._time_name,
            "accel": "mps2" if si else "raw",
            "gyro": "radps" if si else "raw",
            "truth": False,
            "raw": not si,
            "format": self.fmt,
            "raw_log": True,
        }

    def _profile(self, sensor: str | SensorProfile | None) -> SensorProfile:
        """``--sensor`` when given, else the line format's default profile; plain
        numbers (``si``) scaled by ``--units accel=g,gyro=deg/s`` when given."""
        given = sensor_option(sensor)
        prof = given if given is not None else get_profile(DEFAULT_PROFILE[self.fmt])
        accel, gyro = self._units.get("accel"), self._units.get("gyro")
        if prof.raw_is_float and (accel or gyro):
            a = UNIT_SCALES["accel"][accel or "m/s^2"]
            w = UNIT_SCALES["gyro"][gyro or "rad/s"]
            if a is None or w is None:
                raise UsageError("--units: counts need --sensor PROFILE, not --units")
            name = f"si:accel={accel or 'm/s^2'},gyro={gyro or 'rad/s'}"
            prof = replace(prof, name=name, accel_scale=a, gyro_scale=w)
        return prof

    @property
    def mapping_note(self) -> str:
        """How the lines were read, one line (``csv lines: t=col 1 [ms], a, g [si]``)."""
        t = (
            f"t=k/{self.rate_hz:g} Hz"
            if self._time_scale is None
            else f"t=col {(self._time_col or 0) + 1} [{self._time_name}]"
        )
        return f"{self.fmt} lines: {t}, profile {self.sensor.name}"

    # -- reading ------------------------------------------------------------
    def __iter__(self) -> Iterator[TableChunk]:
        """Chunks from the start of the file (each iteration reads the file anew)."""
        self.rows = self.malformed = self.messages = self.metadata = 0
        self.skips = Skips()
        self._data_seen = False
        self._msg: tuple[int, str] | None = None
        self._clock = DeviceClock(getattr(self, "_typical_dt", 0.01))
        yield from self.time_rules.run(self._raw_chunks())

    def _raw_chunks(self) -> Iterator[TableChunk]:
        """The chunks as the lines give them (the time rules come after)."""
        framer, parser = LineFramer(), LineParser(self.fmt)
        parser.n_values = self.n_values
        stream = LineStream(self.path, self.warnings, self._where)
        block_bytes = self.chunk_rows * max(self._first_len, 8)
        line_no = 0
        try:
            while True:
                data = stream.block(block_bytes)
                self.bytes_read = stream.raw.tell()
                if not data:
                    break
                if self.fmt in _BLOCK_FORMATS:
                    lines, accel, gyro = self._parse_regular_block(
                        data, line_no + 1, framer, parser
                    )
                    if lines.shape[0]:
                        yield self._make_chunk_of(lines, accel, gyro, None)
                else:
                    rows = self._parse_block(data, line_no + 1, framer, parser)
                    if rows:
                        yield self._make_chunk(rows)
                line_no += data.count(b"\n") + (0 if data.endswith(b"\n") else 1)
            ok, bad = self._clock.finish()
            self._settle(ok, bad, rows := [])
            if rows:
                yield self._make_chunk(rows)
        finally:
            stream.close()
        self._report()

    def _settle(self, ok: list, bad: list, rows: list) -> None:
        """The device clock's verdicts: accepted rows appended, rejected ones skipped."""
        for item, why in bad:
            self._skip(item[0], why)
        for t, item in ok:
            rows.append((*item, t))

    def _skip(self, line_no: int, what: str) -> None:
        self.malformed += 1
        self.skips.add(line_no, what, before_data=not self._data_seen)

    def _parse_block(
        self, data: bytes, first_line: int, framer: LineFramer, parser: LineParser
    ) -> list[tuple[int, tuple, tuple, float | None]]:
        """Data rows of a block of whole lines: (file line, accel, gyro, time)."""
        nan3 = (math.nan, math.nan, math.nan)
        rows: list[tuple[int, tuple, tuple, float | None]] = []
        pieces = data.split(b"\n")
        if pieces[-1] == b"":
            pieces.pop()
        scale = self._time_scale
        errors0 = framer.errors
        whole = framer.feed(data if data.endswith(b"\n") else data + b"\n")
        one_to_one = len(whole) == len(pieces)  # no blank or overlong line: line i = piece i
        if not one_to_one:
            framer.errors = errors0  # the block ended at a line end: the framer is clear
        for i, raw in enumerate(pieces):
            line_no = first_line + i
            if one_to_one:
                line = whole[i]
            else:
                errors = framer.errors
                lines = framer.feed(raw + b"\n")
                if not lines:
                    if framer.errors != errors:
                        self._skip(line_no, f"line longer than {framer.max_line} bytes")
                    continue  # blank
                line = lines[0]
            p = parser.parse(line)
            if p.kind == "data":
                self._data_seen = True
                item = (line_no, p.accel or nan3, p.gyro or nan3)
                if scale is None:
                    rows.append((*item, None))
                else:
                    stamp = p.time if self._time_col is None else _nth(p.text, self._time_col)
                    self._settle(*self._clock.feed(stamp / scale, item), rows)  # type: ignore[operator]
            elif p.kind != "message" and metadata_rate(line) is not None:
                self.metadata += 1
            elif p.kind == "message":
                self.messages += 1
                if self._msg is None:
                    self._msg = (line_no, p.text[:60])
            else:
                self._skip(line_no, p.text)
        return rows

    def _parse_regular_block(
        self, data: bytes, first_line: int, framer: LineFramer, parser: LineParser
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_parse_block`` for lsm6 / lsm303 (no time column): (file lines (n,),
        accel (n, 3), gyro (n, 3)) of the data lines, the same values.

        The runs of lines ``regular_lines`` accepts are parsed at once
        (``parse_regular``); every other line (and a last line without its newline)
        goes through ``_parse_block`` alone, in order, so messages, malformed lines
        and their counts are exactly those of the per-line path."""
        whole = data if data.endswith(b"\n") else data[: data.rfind(b"\n") + 1]
        ok = regular_lines(whole, _BLOCK_FORMATS[self.fmt], framer.max_line)
        ends = np.flatnonzero(np.frombuffer(whole, dtype=np.uint8) == 10)
        parts: list[tuple[np.ndarray, np.ndarray]] = []  # (lines, (k, 6) values)
        nan3 = (math.nan, math.nan, math.nan)

        def one_by_one(lo: int, hi: int, i: int) -> None:
            rows = self._parse_block(data[lo:hi], first_line + i, framer, parser)
            if rows:
                vals = [(*r[1], *r[2]) for r in rows]
                parts.append((np.array([r[0] for r in rows], dtype=np.int64), np.array(vals)))

        # runs of accepted lines [i, j), then the refused line j, one by one
        refused = np.flatnonzero(~ok).tolist() + [ok.shape[0]]
        i = 0
        for j in refused:
            if j > i:
                lo = 0 if i == 0 else int(ends[i - 1]) + 1
                hi = int(ends[j - 1]) + 1
                values = parse_regular(whole[lo:hi])
                if values is None or values.shape[0] != j - i:
                    for k in range(i, j):  # (never seen: the byte checks held)
                        one_by_one(0 if k == 0 else int(ends[k - 1]) + 1, int(ends[k]) + 1, k)
                else:
                    self._data_seen = True
                    parser.counts["data"] += j - i
                    if self.fmt == "lsm303":  # A: accel  M: magnetometer (no gyro)
                        values[:, 3:] = nan3
                    parts.append((np.arange(first_line + i, first_line + j), values))
            if j < ok.shape[0]:
                one_by_one(0 if j == 0 else int(ends[j - 1]) + 1, int(ends[j]) + 1, j)
            i = j + 1
        if len(whole) < len(data):  # the last line, without its newline
            one_by_one(len(whole), len(data), ok.shape[0])
        if not parts:
            return np.empty(0, dtype=np.int64), np.empty((0, 3)), np.empty((0, 3))
        lines = np.concatenate([p[0] for p in parts])
        values = np.concatenate([p[1].reshape(-1, 6) for p in parts])
        return lines, values[:, :3].copy(), values[:, 3:].copy()

    def _make_chunk(self, rows: list[tuple[int, tuple, tuple, float | None]]) -> TableChunk:
        n = len(rows)
        lines = np.fromiter((r[0] for r in rows), dtype=np.int64, count=n)
        accel_raw = np.array([r[1] for r in rows], dtype=np.float64).reshape(n, 3)
        gyro_raw = np.array([r[2] for r in rows], dtype=np.float64).reshape(n, 3)
        times = None if self._time_scale is None else [r[3] for r in rows]
        return self._make_chunk_of(lines, accel_raw, gyro_raw, times)

    def _make_chunk_of(
        self,
        lines: np.ndarray,
        accel_raw: np.ndarray,
        gyro_raw: np.ndarray,
        times: list[float | None] | None,
    ) -> TableChunk:
        """A chunk from the data lines' file lines (n,), raw accel and gyro (n, 3)
        and device times (None: from the rate)."""
        n = lines.shape[0]
        if not self._counts_checked:
            self._check_counts(accel_raw, int(lines[0]))
        if not self._range_checked:
            self._range_checked = True
            self._check_range(accel_raw, gyro_raw, int(lines[0]))
        if times is None:
            t = self._rate_times(n)
        else:
            t = np.asarray(times, dtype=np.float64)
        self.rows += n
        return TableChunk(
            t_s=t,
            accel_mps2=self.sensor.accel_to_si(accel_raw),
            gyro_radps=self.sensor.gyro_to_si(gyro_raw),
            accel_raw=accel_raw,
            gyro_raw=gyro_raw,
            seq=None,
            vel_true_mps=None,
            accel_true_mps2=None,
            first_line=int(lines[0]),
            lines=lines,
        )

    def _check_counts(self, accel: np.ndarray, line_no: int) -> None:
        """Plain numbers read as m/s^2 (no --sensor) must not be raw counts."""
        self._counts_checked = True
        if not self.sensor.raw_is_float:
            return
        finite = accel[np.isfinite(accel).all(axis=1)]
        if finite.size == 0 or not np.array_equal(finite, np.round(finite)):
            return
        with np.errstate(over="ignore"):  # |a| of 1e200 cells: inf, no warning
            norm = float(np.median(np.linalg.norm(finite, axis=1)))
        if norm > COUNTS_MPS2:
            raise DataError.at(
                self._where,
                line_no,
                f"integers with median |a| = {norm:.0f} read as m/s^2: these look like raw "
                "counts; give --sensor PROFILE (e.g. minimu9v5) to convert them",
            )

    def _report(self) -> None:
        """Warnings for the lines skipped by the iteration just finished; DataError
        when most lines after the first data line were malformed."""
        sk = self.skips
        if sk.count:
            line, what = sk.first[0]
            more = "".join(f"; line {n}: {w}" for n, w in sk.first[1:])
            self.warnings.append(
                f"{self._where}:{line}: {sk.count} malformed line(s) skipped (first: {what}"
                f"{more}){sk.why()}"
            )
        if sk.boot:
            self.warnings.append(
                f"{self._where}: {sk.boot} of them before the first data line (garbled start: "
                "a wrong baud rate at boot?)"
            )
        if self.messages and self._msg is not None:
            line, text = self._msg
            self.warnings.append(
                f"{self._where}:{line}: {self.messages} device message(s) skipped (first: {text!r})"
            )
        if self._clock.wraps:
            self.warnings.append(
                f"{self._where}: the device clock wrapped {self._clock.wraps} time(s); "
                "later stamps shifted to continue one typical Δt after the last"
            )
        after = sk.count - sk.boot
        if after > self.rows:
            raise DataError.at(
                self._where,
                None,
                f"{after} of {after + self.rows} lines after the first data line are malformed"
                f"{sk.why()}: refusing to read the {self.rows} left (wrong line format, baud "
                "rate or clock?)",
            )


POLOLU_TIME = 9  # 0-based column of t_accgyr_ms in the pololu-sensors layout


def _nth(text: str, i: int) -> float:
    """The ``i``-th (0-based) number of a plain-number line."""
    return float(value_cells(text)[i])


def pololu_stamps(lines: list[ParsedLine]) -> bool:
    """11 plain numbers per line whose last two are the pololu-sensors logger's
    millisecond stamps (``ax ay az gx gy gz mx my mz t_accgyr_ms t_mag_ms``):
    both integers that never go down, the accelerometer's advancing by a median
    0.5-500 ms, and the two clocks within 1 s of each other."""
    try:
        t = np.array([[_nth(p.text, 9), _nth(p.text, 10)] for p in lines])
    except (ValueError, IndexError):
        return False
    if t.shape[0] < 2 or not np.array_equal(t, np.round(t)):
        return False
    d = np.diff(t, axis=0)
    if (d < 0).any():
        return False
    step = float(np.median(d[:, 0]))
    return 0.5 <= step < 500.0 and float(np.median(np.abs(t[:, 1] - t[:, 0]))) < 1000.0


class Skips:
    """Skipped lines counted by reason (the text before its first ``:``).

    Attributes:
        count: lines skipped; ``boot``: of them before the first data line.
        first: (line, what) of the first ``EXAMPLES`` skipped lines.
        reasons: how many lines per reason.
    """

    EXAMPLES = 3

    def __init__(self) -> None:
        self.count = 0
        self.boot = 0
        self.first: list[tuple[int, str]] = []
        self.reasons: Counter[str] = Counter()

    def add(self, line_no: int, what: str, before_data: bool = False) -> None:
        """Count one skipped line (``what``: why, e.g. ``malformed lsm6 line: '...'``)."""
        self.count += 1
        self.boot += before_data
        self.reasons[what.split(":", 1)[0].split(" (")[0].strip()] += 1
        if len(self.first) < self.EXAMPLES:
            self.first.append((line_no, what))

    def why(self) -> str:
        """``: 12 × NUL bytes, 3 × malformed lsm6 line`` (most common first), or ""."""
        if not self.count:
            return ""
        return ": " + ", ".join(f"{n} × {r}" for r, n in self.reasons.most_common(4))
