"""Telling a raw serial log from a CSV table by its first lines.

``is_raw_log(path)`` decides which reader ``open_table`` uses;
``looks_like_raw_log(text)`` and ``looks_numeric(text)`` let the CSV reader
explain a first line that is no header. A first line of names is a header,
never a device line: an empty first cell (pandas' index) or two such rows
(pandas' MultiIndex columns) included, and a header that is not UTF-8 is read
as Windows-1252 (``decode_header``). ``comment_block`` tells ``#`` lines before
a headerless table from a ``#``-prefixed header.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from imu_tui.io.columns import is_known_column, map_columns
from imu_tui.io.parsers import parse_line
from imu_tui.io.textstream import HEADER_MAX, LineStream, is_binary, split_header

SNIFF_LINES = 200  # non-blank lines looked at to tell a raw log from a CSV
BOOT_LINES = 20000  # ... and as many as this while every line so far is garbled (bad baud)
_RE_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_RAW_LOG_STARTS = ("A:", "G:", "G X:", "!ANG", "M:")


def looks_numeric(text: str) -> bool:
    """``float(text)`` succeeds (``"1e3"``, ``" -2 "``, ``"nan"``)."""
    try:
        float(text)
        return True
    except ValueError:
        return False


def looks_like_raw_log(text: str) -> bool:
    """A device line (``A: 1 2 3  G: ...``, ``!ANG:...``) or whitespace-separated numbers."""
    if text.startswith(_RAW_LOG_STARTS):
        return True
    tokens = text.replace(",", " ").split()
    return len(tokens) >= 3 and "," not in text and all(looks_numeric(t) for t in tokens)


def _csv_header(text: str, cells: list[str]) -> bool:
    """A separated line of names (``Time,AccX,AccY``), not a device line.

    Names: at least two, none a number, and at least half the cells. Empty
    cells only in front, unnamed index columns: pandas' ``to_csv`` writes
    ``,gyr_x,gyr_y,…`` for its index and ``,left_sensor,…`` over ``,acc_x,…``
    for MultiIndex columns without level names (a banner's ``Init,,ok`` is no header)."""
    if len(cells) < 2 or not any(sep in text for sep in ",;\t"):
        return False
    lead = next((i for i, c in enumerate(cells) if c), len(cells))
    names = cells[lead:]
    if len(names) < 2 or 2 * len(names) < len(cells) or not all(names):
        return False
    if parse_line(text).kind == "data":
        return False
    return all(_RE_NUMBER.fullmatch(c) is None for c in names)


def is_header(text: str) -> bool:
    """``text`` (one line, decoded) is a separated line of names (``_csv_header``)."""
    text = text.lstrip("\ufeff").strip()
    return _csv_header(text, split_header(text)[1])


def decode_header(line: bytes) -> tuple[str, bool] | None:
    """A first line's text: (UTF-8 text, False); else, when it is a header in
    Windows-1252 / Latin-1 (``°``, ``²`` as single bytes, as Windows loggers write
    them), (that text, True); else None (binary or garbled: NUL bytes, not UTF-8).

    The fallback is strict, so a garbled line (a wrong baud rate) stays garbled:
    no NUL or control byte, at most one byte in ten above 0x7F, every non-empty
    cell holds an ASCII letter, and the line is a header (``_csv_header``)."""
    if b"\x00" in line:
        return None
    try:
        return line.decode("utf-8"), False
    except UnicodeDecodeError:
        pass
    high = len(line.translate(None, bytes(range(0x80))))  # bytes above 0x7F
    if 10 * high > len(line):
        return None
    try:
        text = line.decode("cp1252")
    except UnicodeDecodeError:  # 0x81, 0x8D, ... are undefined in cp1252
        text = line.decode("latin-1")
    text = text.rstrip("\r\n")
    if any(ord(c) < 32 and c != "\t" or 0x7F <= ord(c) < 0xA0 for c in text):
        return None
    cells = split_header(text.strip())[1]
    if not all(re.search("[A-Za-z]", c) for c in cells if c):
        return None
    return (text, True) if is_header(text) else None


CP1252_NOTE = "the header is not UTF-8: read as Windows-1252 (°, ² as single bytes)"


def _names_accel(line: bytes) -> bool:
    """A separated line of names that maps acceleration columns (a table's header)."""
    text = line.decode("utf-8", errors="replace").strip()
    cells = split_header(text)[1]
    return _csv_header(text, [c.lower() for c in cells]) and map_columns(cells).accel is not None


def is_raw_log(path: str | os.PathLike) -> bool:
    """True when ``path`` holds device lines rather than a CSV with a header.

    A raw log: the first non-blank line names no column of a recording (t_s,
    ax_mps2, ...) and is no separated row of names (another tool's header, left
    to the CSV reader's "no acceleration column" message), no later line before
    a data line is a header naming acceleration columns (after a logger's
    preamble), and either one of
    the first ``SNIFF_LINES`` non-blank lines is a device data line, or the
    first line is a device message without separators (a banner, ``Failed
    to detect…``). While every line so far is garbled (NUL or non-UTF-8 bytes:
    a wrong baud rate at boot), up to ``BOOT_LINES`` are looked at. Anything
    else is left to the CSV reader and its messages.
    DataError only for a missing or unreadable file.
    """
    stream = LineStream(Path(path), [])
    try:
        first: bytes | None = None
        seen = garbled = 0
        while seen < SNIFF_LINES or (garbled == seen and seen < BOOT_LINES):
            line = stream.readline(HEADER_MAX)
            if not line:
                break
            if not line.strip():
                continue
            seen += 1
            line = line.rstrip(b"\r\n")
            if first is None and seen == 1 and is_binary(line):
                decoded = decode_header(line)
                if decoded is not None:  # a Windows logger's header (°, ² in cp1252)
                    return False
            if garbled == seen - 1 and is_binary(line):
                garbled += 1
                continue
            if first is None:
                first = line
                text = line.decode("utf-8", errors="replace").lstrip("\ufeff").strip()
                cells = [c.lower() for c in split_header(text)[1]]
                if any(is_known_column(c) for c in cells):
                    return False
                if _csv_header(text, cells):
                    return False  # another tool's header: the CSV reader names what is missing
            elif _names_accel(line):
                return False  # a table's header after a preamble
            if parse_line(line).kind == "data":
                return True
        if first is None:
            return False
        p = parse_line(first)
        text = first.decode("utf-8", errors="replace")
        return p.kind == "message" and not any(s in text for s in ",;\t")
    finally:
        stream.close()


def has_device_lines(path: str | os.PathLike) -> bool:
    """The first non-blank line is a device line other than plain numbers
    (``A: … G: …``, ``!ANG:…``, ``label:value`` pairs): never a headerless table."""
    stream = LineStream(Path(path), [])
    try:
        for _ in range(SNIFF_LINES):
            line = stream.readline(HEADER_MAX)
            if not line:
                return False
            if line.strip():
                p = parse_line(line.rstrip(b"\r\n"))
                return p.kind == "data" and p.fmt != "csv"
        return False
    finally:
        stream.close()


_RE_RATE_LINE = re.compile(
    r"\s*[#;/%]*\s*(?:fs|rate|sample[ _-]?rate|sampling[ _-]?rate|sampling[ _-]?frequency|odr|"
    r"freq|frequency|sample[ _-]?freq)\s*(?:\(hz\)|\[hz\])?\s*[:=,\t ]\s*"
    r"([0-9]+(?:\.[0-9]*)?)\s*(?:hz)?\s*",
    re.IGNORECASE,
)


def metadata_rate(line: bytes | str) -> float | None:
    """The rate (Hz) a metadata line states (``Fs,100``, ``# rate: 100``,
    ``sample rate = 104 Hz``), or None."""
    text = line.decode("utf-8", errors="replace") if isinstance(line, bytes) else line
    m = _RE_RATE_LINE.fullmatch(text.strip())
    if m is None:
        return None
    rate = float(m.group(1))
    return rate if rate > 0 else None


def comment_block(lines: list[str], ncells: int) -> bool:
    """``lines`` (the non-blank lines before the first data line, of ``ncells``
    cells) are comments, not a header: each starts with ``#`` (``# logged by
    foo``, ``# rate 100 Hz``) and none splits into ``ncells`` cells (a
    ``#timestamp,ax,ay,az`` line with one name per column is a header)."""
    if not lines or not all(s.lstrip().startswith("#") for s in lines):
        return False
    return not any(ncells >= 2 and len(split_header(s)[1]) == ncells for s in lines)
