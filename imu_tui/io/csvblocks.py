"""Parsing a block of CSV lines into numbers, fast or line by line.

A :class:`BlockParser` turns a block of whole lines (bytes, as
``LineStream.block`` returns them) into an (n, used columns) float array. A plain
numeric block goes through the compiled parser (``imu_tui.io.fastparse``) when
the run has numba loaded: the same doubles as loadtxt, about four times faster.
Otherwise, or when that parser declines the block, the fast path checks the block
with vectorised byte counts (separators, newlines, NUL bytes) and parses it with
one ``numpy.loadtxt`` call; only a block that fails is parsed line by line, to
name the offending line in a ``DataError`` ``file:line: what``. An empty data
cell (any used column but time and the sample counter: :func:`missing_ok`) is a
missing value and reads as NaN, as a ``nan`` cell does; such blocks take the
loadtxt or line-by-line path (the compiled parser declines them). Checking the
values (NaN, time order, rows with no value) is the reader's.
"""

from __future__ import annotations

import io
import re

import numpy as np

from imu_tui.errors import DataError
from imu_tui.io.columns import Column
from imu_tui.io.fastparse import Layout, parse_plain
from imu_tui.io.guess import iso_seconds
from imu_tui.io.textstream import split_cells

#: an empty cell of a block (at a line's start or after a separator, before a
#: separator or the line's end), per separator
_EMPTY_CELL = {
    d: re.compile(
        rb"(?<![^" + re.escape(d.encode()) + rb"\n])(?=[" + re.escape(d.encode()) + rb"\r\n])"
    )
    for d in (",", ";", "\t")
}


def missing_ok(col: Column) -> bool:
    """A cell of this column may be missing (empty or ``nan``: NaN in the chunk):
    every data column (acceleration, gyro, counts, truth, temperature), not the
    time and the sample counter, which every row needs."""
    return col.kind not in ("time", "seq")


class BlockParser:
    """The used columns of a CSV's data lines, block by block (one per iteration).

    Args:
        where: the file's name for messages.
        delimiter: the cell separator (one character).
        ncells: cells per line (the header's count).
        cols: the used columns; the array's column j is ``cols[j]``.
        warnings: the reader's list (a dropped last line is reported there).
    """

    def __init__(
        self, where: str, delimiter: str, ncells: int, cols: list[Column], warnings: list[str]
    ):
        self.where = where
        self.delimiter = delimiter
        self.ncells = ncells
        self.cols = cols
        self.warnings = warnings
        self.usecols = tuple(c.index for c in cols)
        self.optional = tuple(missing_ok(c) for c in cols)  # an empty cell reads as NaN
        self.mode = "lean"  # "counted" once a block's last column is not numeric
        self.trailing = 0  # the first line with a trailing separator (warned once)
        self.padding = 0  # lines of NUL bytes only, skipped
        # the last column makes loadtxt refuse a short line (when it is not used anyway)
        last = () if ncells - 1 in self.usecols else (ncells - 1,)
        self.lean_cols = self.usecols + last
        # ISO 8601 time cells: converted per cell (their column index in the file)
        self.converters = {c.index: iso_seconds for c in cols if c.iso} or None
        if self.converters and ncells - 1 in self.converters:
            self.lean_cols = self.usecols  # the last column is the ISO one: no number
        # the compiled parser of plain numeric blocks (imu_tui.io.fastparse): not for
        # ISO time cells, a blank separator or a multi-byte one
        layout = Layout(delimiter, ncells, self.usecols)
        self.layout = layout if layout.usable and not self.converters else None

    def parse(
        self, data: bytes, first_line: int, cut: bool
    ) -> tuple[np.ndarray, np.ndarray, int, DataError | None]:
        """(values (n, used), file line of each row (n,), lines in the block, error).

        ``error`` is the DataError of the first bad line, or None; the rows
        returned are then those before it. ``cut``: the stream ended early (a
        last line without newline is then dropped with a warning). A last line
        without newline that parses is used, with a warning (it may be cut inside
        its last cell).
        """
        tail = b""
        if not data.endswith(b"\n"):  # only at the end of the file
            end = data.rfind(b"\n") + 1
            data, tail = data[:end], data[end:]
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
            row = None if cut else self._tail_row(tail, first_line + n_lines)
            if cut:
                self._warn_cut(first_line + n_lines)
            if row is not None:
                note = (
                    f"{self.where}:{first_line + n_lines}: the last line has no newline "
                    "(cut short?): used as it is"
                )
                if note not in self.warnings:  # (once, however often the file is read)
                    self.warnings.append(note)
                values = np.vstack([values, row[None, :]])
                lines = np.append(lines, first_line + n_lines)
            n_lines += 1
        return values, lines, n_lines, None

    def _fast(self, data: bytes, n_lines: int) -> np.ndarray | None:
        """The block's values; None when anything looks off (then the slow path).

        A plain block: the compiled parser (``fastparse.parse_plain``), when the
        run has it. Else loadtxt: every line must have exactly ``ncells`` cells.
        Mode "lean" parses the used columns plus the last one (so every line has
        at least ``ncells`` cells) and checks that the block holds ``n_lines·(ncells−1)``
        separators in all (so none has more). When the last column is not
        numeric, mode "counted" parses the used columns only and counts the
        separators of every line with vectorised byte operations instead.
        """
        if n_lines == 0:
            return None
        if self.layout is not None:  # the compiled parser, when this run has numba
            values = parse_plain(data, self.layout, n_lines)
            if values is not None:
                return values
        if b"\x00" in data:
            return None
        sep = self.delimiter.encode()
        if self.mode == "lean":
            buf = np.frombuffer(data, dtype=np.uint8)
            if np.count_nonzero(buf == sep[0]) != n_lines * (self.ncells - 1):
                return None
            usecols = self.lean_cols
        else:
            buf = np.frombuffer(data, dtype=np.uint8)
            ends = np.flatnonzero(buf == 10)
            seps = np.flatnonzero(buf == sep[0])
            per_line = np.diff(np.searchsorted(seps, ends), prepend=0)
            if np.any(per_line != self.ncells - 1):
                return None
            usecols = self.usecols
        try:
            values = self._loadtxt(data, usecols)
        except ValueError:
            values = self._with_missing(data, usecols)
            if values is None:
                if self.mode == "lean":
                    self.mode = "counted"  # maybe text in the last column: retry
                    return self._fast(data, n_lines)
                return None
        if values.shape[0] != n_lines:  # blank lines: loadtxt skips them silently
            return None
        if usecols is not self.usecols:
            values = values[:, : len(self.usecols)]
        return values

    def _loadtxt(self, data: bytes, usecols: tuple[int, ...]) -> np.ndarray:
        return np.loadtxt(
            io.BytesIO(data),  # whole lines: the block ends with a newline
            delimiter=self.delimiter,
            usecols=usecols,
            dtype=np.float64,
            ndmin=2,
            comments=None,
            quotechar='"',
            converters=self.converters,
        )

    def _with_missing(self, data: bytes, usecols: tuple[int, ...]) -> np.ndarray | None:
        """loadtxt of a block whose empty cells are written ``nan`` (missing values:
        an interleaved log's other records), or None: no empty cell, another fault,
        or a NaN in a column every row needs (time: the line-by-line parse names it).
        Only after loadtxt refused the block: the common case pays nothing."""
        if self.delimiter not in _EMPTY_CELL:
            return None
        filled, count = _EMPTY_CELL[self.delimiter].subn(b"nan", data)
        if not count:
            return None
        try:
            values = self._loadtxt(filled, usecols)
        except ValueError:
            return None
        required = [j for j, ok in enumerate(self.optional) if not ok]
        if required and np.isnan(values[:, required]).any():
            return None
        return values

    def parse_line(self, text: str, line_no: int) -> np.ndarray:
        """The used cells of one line (no newline) as (used,) floats; DataError if bad."""
        cells = split_cells(text, self.delimiter)  # quoted cells by the csv module's rules
        if len(cells) == self.ncells + 1 and not cells[-1].strip():
            cells.pop()  # a trailing separator (sketches often print one): no cell
            if not self.trailing:
                self.trailing = line_no
                self.warnings.append(
                    f"{self.where}:{line_no}: rows end with a separator the header has not; "
                    "the empty last cell is ignored"
                )
        if len(cells) != self.ncells:
            raise DataError.at(
                self.where,
                line_no,
                f"ragged row: {len(cells)} cells, the header has {self.ncells}",
            )
        out = np.empty(len(self.cols))
        for j, col in enumerate(self.cols):
            cell = cells[col.index].strip().strip('"')
            if not cell and self.optional[j]:
                out[j] = np.nan  # a missing value (an interleaved record, a lost axis)
                continue
            if not cell:
                raise DataError.at(self.where, line_no, f"empty cell in column {col.name}")
            try:
                out[j] = iso_seconds(cell) if col.iso else float(cell)
            except ValueError:
                shown = cell if len(cell) <= 40 else cell[:37] + "..."
                raise DataError.at(
                    self.where, line_no, f"not a number in column {col.name}: {shown!r}"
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
                if b"\x00" in raw and not raw.strip(b"\x00\r \t"):
                    self.padding += 1  # a logger's NUL padding (preallocated file): no data
                    continue
                if b"\x00" in raw:
                    raise DataError.at(self.where, line_no, "binary data (NUL bytes) in a CSV")
                try:
                    text = raw.decode("utf-8")
                except UnicodeDecodeError:
                    raise DataError.at(
                        self.where, line_no, "binary data (not UTF-8 text)"
                    ) from None
                if not text.strip():
                    continue  # blank lines are skipped
                rows.append(self.parse_line(text.rstrip("\r"), line_no))
            except DataError as exc:
                error = exc
                break
            lines.append(line_no)
        if not rows:
            return np.empty((0, len(self.cols))), np.empty(0, dtype=np.int64), error
        return np.vstack(rows), np.asarray(lines, dtype=np.int64), error

    def _tail_row(self, tail: bytes, line_no: int) -> np.ndarray | None:
        """The last line (no newline): kept when it parses, else dropped with a warning."""
        try:
            if b"\x00" in tail and not tail.strip(b"\x00\r \t"):
                self.padding += 1
                return None
            if b"\x00" in tail:
                raise DataError("binary")
            return self.parse_line(tail.decode("utf-8").rstrip("\r"), line_no)
        except (DataError, UnicodeDecodeError):
            self._warn_cut(line_no)
            return None

    def _warn_cut(self, line_no: int) -> None:
        note = f"{self.where}:{line_no}: last line is cut short (no newline); dropped"
        if note not in self.warnings:
            self.warnings.append(note)
