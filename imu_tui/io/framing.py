"""Byte stream -> lines, with a bound on line length.

A serial device delivers bytes in arbitrary chunks; ``LineFramer.feed`` turns
them into complete lines, whatever the chunking (the result of feeding a stream
in pieces equals the result of feeding it whole). Rules:

- a line ends at ``\\n``; one trailing ``\\r`` is removed (CRLF and LF both work);
- empty lines are skipped (``Serial.println()`` with nothing before it);
- a line whose bytes before the ``\\n`` exceed ``max_line`` is *cut*: it is
  discarded as a whole, counted in ``errors``, and the framer never holds more
  than ``max_line`` bytes (a 1 MB line without a newline costs no memory);
- bytes are bytes: NUL and non-UTF-8 bytes pass through (the parser judges them).
"""

from __future__ import annotations

DEFAULT_MAX_LINE = 4096  # bytes; the longest sketch line is < 100 bytes


class LineFramer:
    """Incremental line splitter with bounded memory.

    Attributes:
        max_line: longest accepted line, bytes (without the ``\\n``).
        errors: number of overlong lines cut so far.
        lines: number of lines returned so far.
    """

    def __init__(self, max_line: int = DEFAULT_MAX_LINE) -> None:
        if max_line < 1:
            raise ValueError(f"max_line must be >= 1 byte, got {max_line}")
        self.max_line = max_line
        self.errors = 0
        self.lines = 0
        self._buf = bytearray()
        self._discarding = False  # inside an overlong line: drop bytes until "\n"

    @property
    def pending(self) -> int:
        """Bytes held of the current, not yet terminated line."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[bytes]:
        """Add bytes; return the lines they complete (without ``\\r\\n``)."""
        out: list[bytes] = []
        buf = self._buf
        start = 0
        find = data.find
        while True:
            nl = find(b"\n", start)
            if nl < 0:
                break
            if self._discarding:
                self._discarding = False  # the overlong line ends here (already counted)
            elif len(buf) + (nl - start) > self.max_line:
                self.errors += 1
            else:
                if buf:
                    buf += data[start:nl]
                    line = bytes(buf)
                else:
                    line = data[start:nl]
                if line.endswith(b"\r"):
                    line = line[:-1]
                if line:
                    out.append(line)
            buf.clear()
            start = nl + 1
        if start < len(data) and not self._discarding:
            if len(buf) + (len(data) - start) > self.max_line:
                self.errors += 1
                self._discarding = True
                buf.clear()
            else:
                buf += data[start:]
        self.lines += len(out)
        return out

    def reset(self) -> int:
        """Forget the partial line (e.g. after the link was lost); return its length."""
        dropped = len(self._buf)
        self._buf.clear()
        self._discarding = False
        return dropped
