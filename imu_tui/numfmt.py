"""Fast CSV rows: a float table formatted exactly as printf's ``%.<P>g`` would.

``format_rows(table, precisions)`` returns the bytes of ``"%.{P0}g,%.{P1}g,...\\n" % row``
for every row of ``table`` (n, c), with ``P = 0`` meaning ``%d`` (an integer column);
``format_columns`` does the same from the table's columns (c, n).
CPython's ``%`` operator costs about 0.3 µs per value; the loop below, compiled
with numba when it is available, writes the digits itself and is about ten times
faster. It is exact: a value whose last digit it cannot decide with certainty
(its scaled fraction within 1e-5 of one half, or a magnitude beyond 1e±13…22 where
the power of ten is not an exact double) marks its row, and those rows are
formatted by Python's ``%`` instead. Without numba (or with ``IMU_TUI_NO_NUMBA=1``)
the whole table goes through ``%``. The tests compare every byte with ``%``, for the
compiled loop and for the same loop run as plain Python.

Method, per value x (finite, non-zero), precision P:
    e = ⌊log10 |x|⌋ (corrected so 10^e ≤ |x| < 10^(e+1)),  y = |x| · 10^(P−1−e)
    (one rounding: relative error ≤ 2⁻⁵³, i.e. < 1e-4 absolute for y < 10^12),
    m = round(y) to P digits (undecidable when |frac(y) − ½| < 1e-5: fall back),
    then %g's layout: fixed when −4 ≤ e < P, else d.ddd…e±XX; trailing zeros dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from imu_tui.jit import compiled, numba_available

_POW10 = np.array([10.0**k for k in range(23)])  # exact doubles
_POW10_INT = np.array([10**k for k in range(19)], dtype=np.int64)
_WIDTH = 26  # bytes per value at most: sign, 17 digits, '.', 'e-308', ','


def _put_int(out: np.ndarray, pos: int, v: int) -> int:
    """Decimal digits of 0 <= v < 10^18 at out[pos:]; returns the new position.
    (Unsigned arithmetic: numba's signed // and % carry Python's floor semantics.)"""
    n = 1
    while n < 18 and v >= _POW10_INT[n]:
        n += 1
    return _put_digits(out, pos, v, n)


def _put_digits(out: np.ndarray, pos: int, v: int, width: int) -> int:
    """Exactly ``width`` decimal digits of 0 <= v < 10^width (leading zeros kept)."""
    u = np.uint64(v)
    ten = np.uint64(10)
    for i in range(width - 1, -1, -1):
        q = u // ten
        out[pos + i] = np.uint8(u - q * ten) + np.uint8(48)
        u = q
    return pos + width


def _put_value(out: np.ndarray, pos: int, x: float, p: int, pow10: np.ndarray) -> int:
    """Write x as %.{p}g (p = 0: %d) at out[pos:]; returns the new position, or -1
    when the last digit cannot be decided here (the caller formats the row in Python)."""
    if x != x:  # nan
        out[pos] = 110
        out[pos + 1] = 97
        out[pos + 2] = 110
        return pos + 3
    if p == 0:  # %d: truncated toward zero
        if abs(x) >= 1.0e18:  # also inf (Python's %d refuses it; the file says inf)
            if abs(x) != math.inf:
                return -1
        else:
            v = int(x)
            if v < 0:
                out[pos] = 45
                pos += 1
                v = -v
            return _put_int(out, pos, v)
    if x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0):
        out[pos] = 45
        pos += 1
        x = -x
    if x == math.inf:
        out[pos] = 105
        out[pos + 1] = 110
        out[pos + 2] = 102
        return pos + 3
    if x == 0.0:
        out[pos] = 48
        return pos + 1
    e = int(math.floor(math.log10(x)))
    k = p - 1 - e
    if k > 22 or k < -22:
        return -1
    y = x * pow10[k] if k >= 0 else x / pow10[-k]
    lo = pow10[p - 1]
    hi = pow10[p]
    if y < lo:  # log10 rounded up across a power of ten
        e -= 1
        k += 1
        if k > 22:
            return -1
        y = x * pow10[k] if k >= 0 else x / pow10[-k]
    elif y >= hi:
        e += 1
        k -= 1
        if k < -22:
            return -1
        y = x * pow10[k] if k >= 0 else x / pow10[-k]
    if y < lo or y >= hi:
        return -1
    m = math.floor(y)
    frac = y - m
    if abs(frac - 0.5) < 1e-5:
        return -1
    digits = int(m) + (1 if frac > 0.5 else 0)
    if digits >= int(hi):  # 9.99…5 rounded up to 10^p
        digits //= 10
        e += 1
    # the p significant digits, most significant first, without trailing zeros
    nd = p
    u = np.uint64(digits)
    ten = np.uint64(10)
    while nd > 1 and u % ten == np.uint64(0):
        u //= ten
        nd -= 1
    digits = int(u)
    if -4 <= e < p:  # fixed notation
        if e < 0:  # 0.000ddd
            out[pos] = 48
            out[pos + 1] = 46
            pos += 2
            for _ in range(-e - 1):
                out[pos] = 48
                pos += 1
            return _put_int(out, pos, digits)
        if nd <= e + 1:  # an integer: the digits, then zeros
            pos = _put_int(out, pos, digits)
            for _ in range(e + 1 - nd):
                out[pos] = 48
                pos += 1
            return pos
        # e + 1 digits, the point, the other nd - e - 1 (leading zeros kept)
        scale = np.uint64(_POW10_INT[nd - e - 1])
        pos = _put_int(out, pos, int(u // scale))
        out[pos] = 46
        return _put_digits(out, pos + 1, int(u % scale), nd - e - 1)
    # scientific: d[.ddd]e±XX
    scale = np.uint64(_POW10_INT[nd - 1])
    out[pos] = 48 + int(u // scale)
    pos += 1
    if nd > 1:
        out[pos] = 46
        pos = _put_digits(out, pos + 1, int(u % scale), nd - 1)
    out[pos] = 101
    pos += 1
    if e < 0:
        out[pos] = 45
        e = -e
    else:
        out[pos] = 43
    pos += 1
    if e < 10:
        out[pos] = 48
        pos += 1
    return _put_int(out, pos, e)


def _rows_loop(
    cols: np.ndarray, precisions: np.ndarray, out: np.ndarray, bounds: np.ndarray, pow10
) -> int:
    """Format every row of the table whose column j is cols[j] (cols (c, n)) into out;
    bounds[r] = start of row r (bounds[n] = end). A row that needs Python gets an
    empty span and bounds[r] = -1 - start."""
    c, n = cols.shape
    pos = 0
    for r in range(n):
        start = pos
        ok = True
        for j in range(c):
            q = _put_value(out, pos, cols[j, r], precisions[j], pow10)
            if q < 0:
                ok = False
                break
            pos = q
            out[pos] = 44 if j < c - 1 else 10
            pos += 1
        if ok:
            bounds[r] = start
        else:
            pos = start
            bounds[r] = -1 - start
    bounds[n] = pos
    return pos


def _kernel() -> Callable | None:
    """The compiled loop (numba, cached on disk), or None without numba."""
    if not numba_available():
        return None
    return compiled(_rows_loop, (_put_int, _put_digits, _put_value), error_model="numpy")


def format_rows(table: np.ndarray, precisions: list[int] | np.ndarray) -> bytes:
    """The CSV text (ASCII bytes) of table (n, c): ``%.{P}g`` per column, ``%d`` for P = 0.

    Identical, byte for byte, to ``("%.{P0}g,...\\n" * n) % tuple(table.ravel())``.
    """
    table = np.asarray(table, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"table: must have shape (n, c), got {table.shape}")
    return format_columns(table.T, precisions)


def format_columns(cols: np.ndarray, precisions: list[int] | np.ndarray) -> bytes:
    """``format_rows`` of the table whose column j is cols[j] (cols (c, n)): the same
    bytes, from the layout a writer gathers its columns into without an (n, c) copy."""
    cols = np.ascontiguousarray(cols, dtype=np.float64)
    prec = np.ascontiguousarray(precisions, dtype=np.int64)
    c, n = cols.shape
    if c != prec.shape[0]:
        raise ValueError(f"precisions: {prec.shape[0]} given for {c} columns")
    if np.any((prec < 0) | (prec > 15)):
        raise ValueError(f"precisions: each must be 0 (%d) or 1..15 (%.Pg), got {prec.tolist()}")
    row_fmt = ",".join("%d" if p == 0 else f"%.{p}g" for p in prec.tolist()) + "\n"
    kernel = _kernel()
    if kernel is None:  # without numba, CPython's % is the fast way
        return ((row_fmt * n) % tuple(cols.T.ravel().tolist())).encode("ascii")
    return _run_columns(kernel, cols, prec, row_fmt)


def _run(kernel: Callable, table: np.ndarray, prec: np.ndarray, row_fmt: str) -> bytes:
    """format_rows with a given loop (compiled, or plain ``_rows_loop`` in the tests)."""
    return _run_columns(kernel, np.ascontiguousarray(table.T, dtype=np.float64), prec, row_fmt)


def _run_columns(kernel: Callable, cols: np.ndarray, prec: np.ndarray, row_fmt: str) -> bytes:
    c, n = cols.shape
    out = np.empty(max(1, n * c * _WIDTH), dtype=np.uint8)
    bounds = np.empty(n + 1, dtype=np.int64)
    end = kernel(cols, prec, out, bounds, _POW10)
    bad = np.flatnonzero(bounds[:n] < 0)
    if bad.size == 0:
        return out[:end].tobytes()
    starts = np.where(bounds[:n] < 0, -1 - bounds[:n], bounds[:n])
    pieces = []
    prev = 0
    for r in bad.tolist():
        pieces.append(out[prev : starts[r]].tobytes())
        pieces.append((row_fmt % tuple(cols[:, r].tolist())).encode("ascii"))
        prev = starts[r]
    pieces.append(out[prev:end].tobytes())
    return b"".join(pieces)
