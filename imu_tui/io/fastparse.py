"""A compiled parser for the plain case of a CSV block: numbers, one-byte separator.

``parse_plain(data, layout, n_lines)`` returns the used columns of a block of whole
lines (bytes ending with a newline) as an (n_lines, used) float64 array (column-major:
each column contiguous), the same doubles ``numpy.loadtxt`` gives bit for bit, or
None when the block is anything but plain (then the caller parses it the usual way,
with its messages). ``kernel()`` is the loop compiled with numba (``nogil``, cached
on disk), or None: without numba, or in a run that has not loaded numba (a short
``--batch`` file runs uncompiled and never imports it), the caller keeps
``loadtxt``. The loop run as plain Python is correct but slow; only the tests run it.

Plain means: every line has exactly ``ncells`` cells; a used cell is
``[ ]*[+-]?digits[.digits][(e|E)[+-]?digits][ ]*`` (at least one digit; ``5.`` and
``.5`` too), a ``\\r`` only just before the ``\\n``; an unused cell is any bytes but
the separator, a newline, ``"``, ``\\r``, NUL or non-ASCII. Anything else (text,
quotes, blank lines, NaN or empty cells (missing values), ragged rows) falls back.

Exactness (Clinger's fast path): the digits give an integer m (leading zeros not
counted) and a decimal exponent e with value = m · 10^e. When m ≤ 2^53 and
|e| ≤ 22, both m and 10^|e| are exact doubles, so ``m * 10^e`` (or ``m / 10^-e``)
is one correctly rounded IEEE operation: the double nearest the decimal, which is
what strtod (and ``loadtxt``) returns. Zero keeps its sign (``-0.000`` is -0.0).
Any other number (more than 18 significant digits, m > 2^53 as in most 17-digit
``repr`` values, |e| > 22) is copied out of the loop and converted by one
``loadtxt`` call over those cells alone: the same conversion, so the same double.
"""

from __future__ import annotations

import io
from collections.abc import Callable

import numpy as np

from imu_tui.jit import compiled, numba_available

_POW10 = np.array([10.0**k for k in range(23)])  # exact doubles 10^0 … 10^22
_MAX_EXACT = 1 << 53  # integers up to this are exact doubles
_M_LIMIT = 10**17  # a mantissa below this takes one more digit in an int64 (< 10^18)

# bytes
_NL, _CR, _SP, _QUOTE = 10, 13, 32, 34
_PLUS, _MINUS, _POINT = 43, 45, 46
_ZERO, _NINE = 48, 57


class Layout:
    """What ``parse_plain`` needs to know of a file's lines, or ``usable`` False.

    Args:
        delimiter: the cell separator; the fast path takes one ASCII byte other
            than a blank, ``"``, a newline or NUL.
        ncells: cells per line.
        usecols: the file column of the array's column j (each at most once).
    """

    def __init__(self, delimiter: str, ncells: int, usecols: tuple[int, ...]):
        sep = delimiter.encode("utf-8", errors="replace")
        self.usable = (
            len(sep) == 1
            and sep not in (b" ", b'"', b"\n", b"\r", b"\x00")
            and sep not in b"0123456789.+-eE"  # (a byte of a number)
            and sep[0] < 128
            and ncells >= 1
            and len(set(usecols)) == len(usecols)
            and all(0 <= c < ncells for c in usecols)
        )
        self.sep = sep[0] if len(sep) == 1 else 0
        self.used = len(usecols)
        self.colmap = np.full(max(ncells, 1), -1, dtype=np.int64)  # file cell -> column j
        for j, c in enumerate(usecols):
            if 0 <= c < ncells:
                self.colmap[c] = j


def parse_loop(
    buf: np.ndarray,
    sep: int,
    colmap: np.ndarray,
    out: np.ndarray,
    pow10: np.ndarray,
    marks: np.ndarray,
    spill: np.ndarray,
    info: np.ndarray,
) -> bool:
    """Parse the block buf (bytes, ending with a newline) into out (used, n_lines):
    out[j] is the array's column j (column-major: the reader's checks then read
    each column contiguously, several times faster than strided).

    colmap (ncells,): the out row of each cell, -1 for a skipped cell. Cells the
    loop cannot convert exactly: their flat index into out goes to marks, their bytes
    (one a line) to spill; info[0] = how many, info[1] = bytes of spill used.
    Returns False when the block is not plain (out is then garbage). (One function,
    the number's parse inline: a compiled helper call per cell costs as much again.)"""
    n = buf.shape[0]
    if n == 0 or buf[n - 1] != _NL:
        return False
    # (every scan below stops at a newline at the latest: no end checks needed)
    ncells = colmap.shape[0]
    rows = out.shape[1]
    pos = 0
    row = 0
    nmark = 0
    nspill = 0
    while pos < n:
        if row >= rows:
            return False
        k = 0  # cell index in the line
        while True:
            if k >= ncells:
                return False  # more cells than the header
            j = colmap[k]
            if j < 0:  # a skipped cell: any bytes but these
                while True:
                    c = buf[pos]
                    if c == sep or c == _NL or c == _CR:
                        break
                    if c == _QUOTE or c == 0 or c >= 128:
                        return False
                    pos += 1
            else:  # [ ]*[+-]?digits[.digits][(e|E)[+-]?digits][ ]*
                while buf[pos] == _SP:
                    pos += 1
                start = pos
                # the sign without a branch (a random sign would be mispredicted)
                minus = int(buf[pos] == _MINUS)
                pos += minus + int(buf[pos] == _PLUS)
                # the digits as an integer m, value = m · 10^e; m < 10^18 (int64): a
                # digit past that is dropped and the cell goes to loadtxt (exact False)
                m = 0
                e = 0
                exact = True
                first = pos
                while True:  # the integer part (leading zeros leave m = 0)
                    d = int(buf[pos]) - _ZERO
                    if d < 0 or d > 9:
                        break
                    if m < _M_LIMIT:
                        m = m * 10 + d
                    else:
                        exact = False
                        e += 1
                    pos += 1
                digits = pos - first
                if buf[pos] == _POINT:
                    pos += 1
                    first = pos
                    while True:  # the fraction: each digit kept lowers e
                        d = int(buf[pos]) - _ZERO
                        if d < 0 or d > 9:
                            break
                        if m < _M_LIMIT:
                            m = m * 10 + d
                            e -= 1
                        else:
                            exact = False
                        pos += 1
                    digits += pos - first
                if digits == 0:
                    return False  # "", "-", ".", text
                if buf[pos] == 101 or buf[pos] == 69:  # e, E
                    pos += 1
                    exp_negative = False
                    if buf[pos] == _PLUS or buf[pos] == _MINUS:
                        exp_negative = buf[pos] == _MINUS
                        pos += 1
                    ex = 0
                    exp_digits = 0
                    while _ZERO <= buf[pos] <= _NINE:
                        if ex < 100000:  # (beyond: 0 or inf, loadtxt says which)
                            ex = ex * 10 + (int(buf[pos]) - _ZERO)
                        exp_digits += 1
                        pos += 1
                    if exp_digits == 0:
                        return False  # "1e"
                    e += -ex if exp_negative else ex
                end = pos
                while buf[pos] == _SP:
                    pos += 1
                if exact and m <= _MAX_EXACT and -22 <= e <= 22:
                    # Clinger: m and 10^|e| exact doubles, one correctly rounded
                    # operation; the sign by a multiplication (exact; 0 -> -0.0 too)
                    value = float(m) * pow10[e] if e >= 0 else float(m) / pow10[-e]
                    value *= 1.0 - 2.0 * minus
                else:  # converted by loadtxt after the loop
                    value = 0.0
                    marks[nmark] = j * rows + row
                    nmark += 1
                    for q in range(start, end):
                        spill[nspill] = buf[q]
                        nspill += 1
                    spill[nspill] = _NL
                    nspill += 1
                out[j, row] = value
            c = buf[pos]
            if c == _CR:  # only as the line's end, CR LF
                if buf[pos + 1] == _NL:
                    pos += 1
                    c = buf[pos]
                else:
                    return False
            pos += 1
            k += 1
            if c == _NL:
                break
            if c != sep:
                return False  # a cell ended by something else (e.g. "1.2.3")
        if k != ncells:
            return False  # fewer cells than the header (or a blank line)
        row += 1
    info[0] = nmark
    info[1] = nspill
    return row == rows


def kernel() -> Callable | None:
    """The compiled loop, or None: without numba (``IMU_TUI_NO_NUMBA``, a run that
    chose the uncompiled loops) or while numba is not loaded in this process (a run
    whose filters do not load it; importing it only to parse costs more than it
    saves on all but huge files). A compiled ``--batch`` reads its first block
    before the filters load numba (a bad file fails without that start-up): that
    block goes through loadtxt, the rest through this loop."""
    import sys

    if "numba" not in sys.modules or not numba_available():
        return None
    return compiled(parse_loop, error_model="numpy")


def parse_plain(
    data: bytes, layout: Layout, n_lines: int, loop: Callable | None = None
) -> np.ndarray | None:
    """The (n_lines, used) float64 values of a plain block, or None (see the module
    docstring). ``data``: whole lines, ending with a newline, ``n_lines`` of them;
    ``loop``: the parsing loop (default the compiled ``kernel()``; the tests pass
    the plain ``parse_loop``); None as well when there is none."""
    if loop is None:
        loop = kernel()
    if loop is None or not layout.usable or n_lines == 0:
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    out = np.empty((layout.used, n_lines), dtype=np.float64)  # returned as out.T
    # (np.empty: pages never written cost no memory; most blocks mark no cell)
    marks = np.empty(n_lines * layout.used, dtype=np.int64)
    spill = np.empty(buf.shape[0] + 1, dtype=np.uint8)
    info = np.zeros(2, dtype=np.int64)
    if not loop(buf, layout.sep, layout.colmap, out, _POW10, marks, spill, info):
        return None
    nmark, nspill = int(info[0]), int(info[1])
    if nmark:
        try:
            values = np.loadtxt(
                io.BytesIO(spill[:nspill].tobytes()), dtype=np.float64, ndmin=1, comments=None
            )
        except ValueError:
            return None
        if values.shape != (nmark,):
            return None
        out.reshape(-1)[marks[:nmark]] = values
    return out.T
