"""Opening a text file (plain or gzip) and reading it in bounded pieces.

``LineStream(path, warnings)`` opens ``path`` (gzip detected by its magic bytes,
whatever the name) and hands out single lines (at most ``HEADER_MAX`` bytes when
asked) or blocks of about ``size`` bytes that end at a line end, so a reader's
memory is bounded however long the file is. Missing, unreadable and corrupt
files raise ``DataError``; a compressed stream cut short ends early with a
warning. ``is_binary`` and ``split_header`` look at one line's text.
"""

from __future__ import annotations

import gzip
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from imu_tui.errors import DataError

HEADER_MAX = 1 << 16  # bytes: a "header" longer than 64 KiB without a newline is not a CSV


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


class LineStream:
    """Byte blocks of whole lines, with gzip errors turned into DataError/warnings.

    Attributes:
        path: the file.
        f: the (decompressed) byte stream; ``raw``: the file on disk, whose
            ``tell()`` is the reading position in bytes.
        warnings: the caller's list; a cut compressed stream appends to it.
        eof: the end was reached; ``cut``: a compressed stream ended early.
    """

    def __init__(self, path: Path, warnings: list[str]):
        self.path = path
        self.f, self.raw = open_bytes(path)
        self.warnings = warnings
        self.eof = False
        self.cut = False

    def _guard(self, fn: Callable[[int], bytes], size: int) -> bytes:
        try:
            return fn(size)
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


def is_binary(data: bytes) -> bool:
    """NUL bytes or not UTF-8: not a text line."""
    if b"\x00" in data:
        return True
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return True
    return False


def split_header(text: str) -> tuple[str, list[str]]:
    """(delimiter, cells) of a header line: ``,``, else tab, else ``;``, else ``,``;
    each cell stripped of blanks and quotes, its case kept."""
    delimiter = "," if "," in text else "\t" if "\t" in text else ";" if ";" in text else ","
    return delimiter, [c.strip().strip('"').strip("'").strip() for c in text.split(delimiter)]
