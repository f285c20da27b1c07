"""Reading a pipe, a FIFO or stdin as a file: spooled to an unnamed temporary first.

The readers (``imu_tui.io.table``) open their file several times (the sniff, the
header, the first rows, then the pass), which a pipe cannot give. ``open_input``
copies a pipe, FIFO, socket or stdin (``-``) into an unnamed temporary file
(``O_TMPFILE`` in the temporary folder: it has no name, so no exit path, not even
``kill -9``, leaves it behind) and returns a path that reopens it
(``/proc/self/fd/N``) with the name messages should use (``<stdin>`` for ``-``
and a pipe read as ``/dev/stdin``, else the FIFO's path). Memory stays bounded
(the data go to disk in 1 MiB pieces).

Bounded wait: when nothing arrives for ``wait_s`` seconds (default
``WAIT_S``; the environment variable ``IMU_TUI_PIPE_WAIT_S`` sets it) -- no
writer opened the FIFO, or the writer stalls -- it stops with
``DataError`` ``NAME: nothing arrived for N s (...)``. A regular file, a
device or anything else is returned as it is.
"""

from __future__ import annotations

import math
import os
import select
import stat
import tempfile
from dataclasses import dataclass
from typing import IO, Any

from imu_tui.errors import DataError

STDIN = "-"
STDIN_NAME = "<stdin>"
#: other names of the standard input: a pipe read through them is named ``<stdin>`` too
STDIN_PATHS = frozenset({"/dev/stdin", "/dev/fd/0", "/proc/self/fd/0"})
WAIT_S = 10.0  # s without a byte before a pipe is given up
WAIT_ENV = "IMU_TUI_PIPE_WAIT_S"
PIECE = 1 << 20  # bytes per read


@dataclass
class Input:
    """A file to read: ``path`` to open (maybe a spool), ``name`` for messages.

    ``keep`` holds the spool open (the path is valid while this object lives);
    ``spooled`` is the byte count copied from a pipe, or None for a plain file.
    """

    path: str
    name: str
    keep: IO[bytes] | None = None
    spooled: int | None = None

    def close(self) -> None:
        """Release the spool (its space is freed; a plain file: nothing)."""
        if self.keep is not None:
            self.keep.close()
            self.keep = None


def wait_seconds() -> float:
    """The bounded wait, s: ``IMU_TUI_PIPE_WAIT_S`` when set (finite, > 0), else ``WAIT_S``."""
    text = os.environ.get(WAIT_ENV)
    if not text:
        return WAIT_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise DataError(f"{WAIT_ENV}={text!r}: must be a finite number of seconds > 0")
    return value


def is_pipe(path: str) -> bool:
    """``-``, or a path that is a FIFO or a socket (``/dev/stdin`` of ``cat f |``)."""
    if path == STDIN:
        return True
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False  # missing: the reader says so
    return stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)


def open_input(path: str, wait_s: float | None = None) -> Input:
    """``path`` ready for the readers: as it is, or a pipe's spool (see the module).

    Raises:
        DataError: nothing arrived for ``wait_s`` s, or the pipe could not be read.
    """
    if not is_pipe(path):
        return Input(path, path)
    wait = wait_seconds() if wait_s is None else wait_s
    name = STDIN_NAME if path == STDIN or path in STDIN_PATHS else path
    if path == STDIN:
        try:
            os.fstat(0)
        except OSError:
            raise DataError.at(name, None, "no standard input (closed)") from None
        fd, own = 0, False
    else:
        try:  # non-blocking: a FIFO's open waits for a writer otherwise
            fd, own = os.open(path, os.O_RDONLY | os.O_NONBLOCK), True
        except OSError as exc:
            raise DataError.at(name, None, f"cannot open: {exc.strerror or exc}") from None
    spool = tempfile.TemporaryFile()  # O_TMPFILE on Linux: no name, nothing to clean up
    try:
        total = _copy(fd, spool, wait, name)
    except BaseException:
        spool.close()
        raise
    finally:
        if own:
            os.close(fd)
    spool.flush()
    return Input(f"/proc/self/fd/{spool.fileno()}", name, spool, total)


def _copy(fd: int, out: Any, wait: float, name: str) -> int:
    """Copy ``fd`` to ``out`` until its end; DataError after ``wait`` s of silence."""
    total = 0
    while True:
        ready, _, _ = select.select([fd], [], [], wait)
        if not ready:
            what = "no writer opened it, or the writer stalled" if total == 0 else "stalled"
            raise DataError.at(
                name,
                None,
                f"nothing arrived for {wait:g} s after {total} bytes ({what}); "
                f"{WAIT_ENV} sets the wait",
            )
        try:
            data = os.read(fd, PIECE)
        except BlockingIOError:  # woken without data (a writer came and went)
            continue
        except OSError as exc:
            raise DataError.at(name, None, f"read error: {exc.strerror or exc}") from None
        if not data:
            return total
        out.write(data)
        total += len(data)
