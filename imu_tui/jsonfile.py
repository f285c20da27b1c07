"""The one way to read a JSON input file: bounded in size and depth, finite numbers.

``read_json(path, what)`` reads a regular file of at most ``MAX_BYTES`` (1 MiB),
refuses anything else (a device such as ``/dev/zero``, a FIFO, a folder) before
reading a byte, parses it with at most ``MAX_DEPTH`` (64) nested arrays and
objects, and refuses non-finite numbers (``NaN``, ``Infinity``, ``1e999``).
Every failure is a ``DataError`` ``file[:line]: what`` naming the file; nothing
else escapes (no RecursionError, no MemoryError, no UnicodeDecodeError).
"""

from __future__ import annotations

import json
import math
import os
import stat
from typing import Any

from imu_tui.errors import DataError

MAX_BYTES = 1 << 20  # a calibration, an Allan summary or a sidecar is a few kB
MAX_DEPTH = 64  # nested arrays and objects; the files this reads use 3


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number out of range: {text}")
    return value


def _int(text: str) -> int:
    if len(text.lstrip("-")) > 308:  # beyond any float: no OverflowError downstream
        raise ValueError(f"number out of range: {text[:20]}...")
    return int(text)


def _no_constant(text: str) -> float:
    raise ValueError(f"not a finite number: {text}")


def _depth(text: str) -> int:
    """Deepest nesting of arrays and objects in JSON ``text`` (brackets in strings
    are skipped), found without recursion."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _read_at_most(fd: int, limit: int) -> bytes:
    """Up to ``limit`` bytes of the open file ``fd``."""
    parts: list[bytes] = []
    left = limit
    while left > 0:
        chunk = os.read(fd, min(left, 1 << 16))
        if not chunk:
            break
        parts.append(chunk)
        left -= len(chunk)
    return b"".join(parts)


def parse_json(text: str, where: str) -> Any:
    """Parse JSON ``text`` (depth ≤ ``MAX_DEPTH``, finite numbers); DataError naming
    ``where`` otherwise."""
    if _depth(text) > MAX_DEPTH:
        raise DataError.at(where, None, f"JSON nested too deeply (more than {MAX_DEPTH} levels)")
    try:
        return json.loads(text, parse_float=_finite, parse_int=_int, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise DataError.at(where, exc.lineno, f"not valid JSON: {exc.msg}") from None
    except ValueError as exc:  # from _finite, _int or _no_constant
        raise DataError.at(where, None, f"not valid JSON: {exc}") from None
    except RecursionError:  # (not reached after the depth check; kept as a guard)
        raise DataError.at(where, None, "JSON nested too deeply") from None


def read_json(path: str | os.PathLike, what: str = "JSON file") -> Any:
    """The parsed content of the JSON file ``path`` (see the module docstring).

    ``what`` names the file's role in the errors (``"calibration file"``).
    """
    where = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO must not block the open
    except FileNotFoundError:
        raise DataError.at(where, None, f"{what} not found") from None
    except OSError as exc:
        raise DataError.at(where, None, f"cannot read {what}: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise DataError.at(where, None, f"{what} is not a regular file")
        if st.st_size > MAX_BYTES:
            raise DataError.at(
                where, None, f"{what} too large ({st.st_size} bytes; at most {MAX_BYTES})"
            )
        data = _read_at_most(fd, MAX_BYTES + 1)
    except OSError as exc:
        raise DataError.at(where, None, f"cannot read {what}: {exc.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > MAX_BYTES:  # grew while we read it
        raise DataError.at(where, None, f"{what} too large (more than {MAX_BYTES} bytes)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise DataError.at(where, None, f"{what} is not UTF-8 text") from None
    return parse_json(text, where)
