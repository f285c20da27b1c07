"""Opening a text file (plain or gzip) and reading it in bounded pieces.

``LineStream(path, warnings)`` opens ``path`` (gzip detected by its magic bytes,
whatever the name) and hands out single lines (at most ``HEADER_MAX`` bytes when
asked) or blocks of about ``size`` bytes that end at a line end, so a reader's
memory is bounded however long the file is. Missing, unreadable and corrupt
files raise ``DataError``; a compressed stream cut short ends early with a
warning. ``is_binary`` and ``split_header`` look at one line's text.
"""

from __future__ import annotations

import csv
import gzip
import io
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from imu_tui.errors import DataError

HEADER_MAX = 1 << 16  # bytes per line when sniffing (a first look at a file's lines)
LINE_MAX = 1 << 20  # bytes: a CSV header or row longer than 1 MiB without a newline is refused
CR_NOTE = "CR-only line endings (an old Mac or a logger's): read with CR as the line end"


class _CRtoLF(io.RawIOBase):
    """A byte stream with every CR turned into LF (same length: positions are kept)."""

    def __init__(self, f: BinaryIO):
        self._f = f

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:  # type: ignore[no-untyped-def, override]
        data = self._f.read(len(b))
        n = len(data)
        b[:n] = data.replace(b"\r", b"\n")
        return n

    def close(self) -> None:
        self._f.close()
        super().close()


def cr_only(head: bytes) -> bool:
    """The first bytes of a file end their lines with CR alone (no LF at all)."""
    return b"\n" not in head and b"\r" in head.rstrip(b"\r")


def open_bytes(path: Path) -> tuple[BinaryIO, BinaryIO]:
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


def _peek(f: BinaryIO, n: int) -> bytes:
    """Up to n first bytes of a fresh stream, which is then back at its start."""
    if isinstance(f, gzip.GzipFile):
        try:
            head = f.peek(n)[:n]  # what one decompression step gave: enough to judge
        except (EOFError, OSError, zlib.error):
            return b""  # corrupt or cut: the reads say so
        return head
    head = f.read(n)
    f.seek(0)
    return head


class LineStream:
    """Byte blocks of whole lines, with gzip errors turned into DataError/warnings.

    Attributes:
        path: the file; ``where``: its name in messages (default the path).
        f: the (decompressed) byte stream; ``raw``: the file on disk, whose
            ``tell()`` is the reading position in bytes.
        warnings: the caller's list; a cut compressed stream appends to it.
        eof: the end was reached; ``cut``: a compressed stream ended early.
    """

    def __init__(self, path: Path, warnings: list[str], where: str | None = None):
        self.path = path
        self.where = where or str(path)  # the name messages give the file
        self.f, self.raw = open_bytes(path)
        self.warnings = warnings
        self.eof = False
        self.cut = False
        self.cr_only = cr_only(_peek(self.f, HEADER_MAX))
        if self.cr_only:  # CR-only line ends: read as if they were LF
            self.f = io.BufferedReader(_CRtoLF(self.f))  # type: ignore[assignment]
            note = f"{self.where}: {CR_NOTE}"
            if note not in warnings:
                warnings.append(note)

    def _guard(self, fn: Callable[[int], bytes], size: int) -> bytes:
        try:
            return fn(size)
        except EOFError:
            self.warnings.append(
                f"{self.where}: compressed data ends early (file cut short?); read what was there"
            )
            self.eof = self.cut = True
            return b""
        except (gzip.BadGzipFile, zlib.error) as exc:
            raise DataError.at(self.where, None, f"corrupt gzip data: {exc}") from None
        except OSError as exc:
            raise DataError.at(self.where, None, f"read error: {exc}") from None

    def readline(self, limit: int = -1) -> bytes:
        """The next line with its newline (at most ``limit`` bytes), b"" at the end."""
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
        if not parts:
            self.eof = True
            return b""
        if not parts[-1].endswith(b"\n"):
            parts.append(self.readline())  # the rest of the cut line
        return b"".join(parts)  # (one piece: that very object, no copy)

    def close(self) -> None:
        self.f.close()
        self.raw.close()


def is_binary(data: bytes) -> bool:
    """NUL bytes or not UTF-8: not a text line."""
    if b"\x00" in data:
        return True
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return True
    return False


def split_cells(text: str, delimiter: str) -> list[str]:
    """The cells of one line; a line with a double quote is split by the csv
    module's rules (``"a,b"`` is one cell, ``""`` an escaped quote); delimiter
    ``" "`` means runs of blanks (a whitespace-separated, maybe aligned, file)."""
    if delimiter == " ":
        return text.split()
    if '"' not in text:
        return text.split(delimiter)
    try:
        return next(csv.reader([text], delimiter=delimiter, strict=True))
    except (csv.Error, StopIteration):
        return text.split(delimiter)  # an unbalanced quote: the plain split judges it


def split_header(text: str) -> tuple[str, list[str]]:
    """(delimiter, cells) of a header line: ``,``, else tab, else ``;``, else ``,``
    (outside double quotes); each cell stripped of blanks and quotes, its case kept."""
    bare = csv_unquoted(text)
    delimiter = "," if "," in bare else "\t" if "\t" in bare else ";" if ";" in bare else ","
    cells = split_cells(text, delimiter)
    return delimiter, [c.strip().strip('"').strip("'").strip() for c in cells]


def csv_unquoted(text: str) -> str:
    """``text`` without what is inside double quotes (to find its separator)."""
    if '"' not in text:
        return text
    return "".join(part for i, part in enumerate(text.split('"')) if i % 2 == 0)
