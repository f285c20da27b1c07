"""Fast CSV rows: a float table formatted exactly as printf's ``%.<P>g`` would.

``format_rows(table, precisions)`` returns the bytes of ``"%.{P0}g,%.{P1}g,...\\n" % row``
for every row of ``table`` (n, c), with ``P = 0`` meaning ``%d`` (an integer column);
``format_columns`` does the same from the table's columns (c, n).
CPython's ``%`` operator costs about 0.2 µs per value; the loop below, compiled
with numba when it is available, writes the digits itself and is about ten times
faster (``benchmarks/batch_throughput.py`` prints both). It is exact: a value it
cannot format with certainty marks its row, and those rows are formatted by
Python's ``%`` instead. Those are the magnitudes where the power of ten it needs is
not an exact double (10^k is exact for |k| <= 22 only: |x| below about 10^(P−23) or
from about 10^(P+21) up, P the precision) and the subnormals.
Without numba (or with ``IMU_TUI_NO_NUMBA=1``) the whole table goes through ``%``.
The tests compare every byte with ``%``, for the compiled loop and for the same
loop run as plain Python.

Method, per value x (finite, non-zero, not an integer below 10^P), precision P:
    e = ⌊log10 |x|⌋ from the binary exponent b (⌊b·log10 2⌋, or one more when
    fl(y) > 10^P below),  y = fl(|x| · 10^(P−1−e)) (one rounding, 10^(P−1−e) exact),
    m = y rounded to an integer: rounding is monotonic and every half-integer
    below 2^52 is a double, so fl(y) decides it unless fl(y) = m + ½ exactly,
    where the sign of the product's (or quotient's) exact error does,
    then %g's layout: fixed when −4 ≤ e < P, else d.ddd…e±XX; trailing zeros dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from imu_tui.jit import compiled, numba_available

_POW10 = np.array([10.0**k for k in range(23)])  # exact doubles (5^22 < 2^53)
_POW10_INT = np.array([10**k for k in range(19)], dtype=np.int64)
# "00", "01", ..., "99": two digits per lookup
_PAIRS = np.frombuffer(b"".join(b"%02d" % i for i in range(100)), dtype=np.uint8).copy()
_WIDTH = 26  # bytes per value at most: sign, 17 digits, '.', 'e-308', ','

# what _plan decided a value is written as
_UNDECIDED, _INTEGER, _FIXED_SMALL, _FIXED, _SCIENTIFIC, _NAN, _INF = -1, 0, 1, 2, 3, 4, 5


def _digit_count(v: int) -> int:
    """Decimal digits of 0 <= v < 10^18 (1 for 0)."""
    n = 1
    while n < 18 and v >= _POW10_INT[n]:
        n += 1
    return n


def _two_product(u: float, v: float) -> tuple[float, float]:
    """(fl(u·v), u·v − fl(u·v)), both exact doubles (Dekker: u and v split into 26-bit
    halves, whose products are exact; no FMA needed). For |u|, |v| < 2^995 and a
    product far from underflow."""
    c = 134217729.0 * u  # 2^27 + 1
    uh = c - (c - u)
    ul = u - uh
    c = 134217729.0 * v
    vh = c - (c - v)
    vl = v - vh
    w = u * v
    return w, ((uh * vh - w) + uh * vl + ul * vh) + ul * vl


def _rounding_side(a: float, y: float, k: int) -> int:
    """Sign of a·10^k − y, exactly, for y = fl(a·10^k) (k >= 0) or fl(a / 10^−k)."""
    if k >= 0:
        err = _two_product(a, _POW10[k])[1]  # a·10^k = y + err
    else:  # a − y·10^−k, whose sign is that of a/10^−k − y
        w, werr = _two_product(y, _POW10[-k])
        err = (a - w) - werr  # a − w exact (Sterbenz: w is within an ulp of a)
    return 1 if err > 0.0 else (-1 if err < 0.0 else 0)


def _plan(x: float, bits: int, p: int) -> tuple[int, bool, int, int, int]:
    """How %.{p}g (p = 0: %d) writes x, whose IEEE-754 bit pattern is ``bits``:
    (layout, negative, m, nd, e) -- the digits are those of the nd-digit integer m,
    laid out by ``layout`` (_INTEGER: as they are; _FIXED_SMALL: 0.000ddd; _FIXED:
    d.ddd with e + 1 digits before the point; _SCIENTIFIC: d.ddde±XX) with trailing
    zeros dropped after a point; layout _UNDECIDED: Python must format it.

    (Scalars only, no arrays: numba keeps reference counts on array arguments, which
    cost more than the whole formatting in a function of this many branches.)"""
    if x != x:
        return _NAN, False, 0, 0, 0
    neg = x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0)
    a = -x if neg else x
    if p == 0:  # %d: truncated toward zero
        if a >= 1.0e18:  # also inf (Python's %d refuses it; the file says inf)
            return (_INF, neg, 0, 0, 0) if a == math.inf else (_UNDECIDED, neg, 0, 0, 0)
        v = int(a)
        return _INTEGER, neg and v != 0, v, _digit_count(v), 0
    if a == math.inf:
        return _INF, neg, 0, 0, 0
    hi = _POW10[p]
    if a < hi:
        v = int(a)
        if v == a:  # an integer of at most p digits (0 too): %g writes it as it is
            return _INTEGER, neg, v, _digit_count(v), 0
    # e: the decimal exponent, 10^e <= a < 10^(e+1). With a = f·2^b (1 <= f < 2),
    # log10 a lies in [b·log10 2, (b+1)·log10 2), a span of 0.30: e is ⌊b·log10 2⌋
    # (= (b·78913) >> 18, exact for |b| <= 1650; tested) or one more.
    be = (bits >> 52) & 2047
    if be == 0:  # subnormal
        return _UNDECIDED, neg, 0, 0, 0
    e = ((be - 1023) * 78913) >> 18
    k = p - 1 - e
    if k > 22 or k < -21:  # 10^k (or 10^(k-1)) is not an exact double
        return _UNDECIDED, neg, 0, 0, 0
    # y = a·10^k in one rounding (10^k exact, |k| <= 22). Rounding is monotonic and
    # every integer and half-integer below 2^52 (> 10^15 >= y) is a double, so fl(y)
    # is on the same side of each of them as a·10^k, or on it: fl(y) > 10^p means
    # a·10^k > 10^p (e was one low); fl(y) = 10^p rounds to p digits as a·10^k does
    # (it is within half an ulp, 1/16, of 10^p), and so does any fl(y) other than
    # m + 1/2 exactly. In that case the sign of a·10^k - fl(y), computed exactly
    # (_rounding_side), decides; 0 is a true tie, rounded half to even as % does.
    y = a * _POW10[k] if k >= 0 else a / _POW10[-k]
    if y > hi:
        e += 1
        k -= 1
        y = a * _POW10[k] if k >= 0 else a / _POW10[-k]
    if y < _POW10[p - 1] or y > hi:  # cannot happen (e is ⌊log10 a⌋ or one less): a guard
        return _UNDECIDED, neg, 0, 0, 0
    m = int(y)
    frac = y - m  # exact
    if frac > 0.5:
        m += 1
    elif frac == 0.5:
        side = _rounding_side(a, y, k)
        if side > 0 or (side == 0 and m % 2 == 1):
            m += 1
    if m == _POW10_INT[p]:  # 9.99…5 rounded up to 10^p
        m = _POW10_INT[p - 1]
        e += 1
    if e < -4 or e >= p:
        return _SCIENTIFIC, neg, m, p, e
    return (_FIXED_SMALL if e < 0 else _FIXED), neg, m, p, e


def _rows_loop(
    cols: np.ndarray,
    bits: np.ndarray,
    precisions: np.ndarray,
    out: np.ndarray,
    bounds: np.ndarray,
    pairs: np.ndarray,
) -> int:
    """Format every row of the table whose column j is cols[j] (cols (c, n); bits: the
    same memory as uint64) into out; bounds[r] = start of row r (bounds[n] = end). A
    row that needs Python gets an empty span and bounds[r] = -1 - start.
    (One function: see _plan on why the writing calls no helper.)"""
    c, n = cols.shape
    pos = 0
    hundred = np.uint64(100)
    for r in range(n):
        start = pos
        ok = True
        for j in range(c):
            layout, neg, m, nd, e = _plan(cols[j, r], int(bits[j, r]), precisions[j])
            if layout == _UNDECIDED:
                ok = False
                break
            if neg:
                out[pos] = 45
                pos += 1
            if layout == _NAN:
                out[pos] = 110
                out[pos + 1] = 97
                out[pos + 2] = 110
                pos += 3
            elif layout == _INF:
                out[pos] = 105
                out[pos + 1] = 110
                out[pos + 2] = 102
                pos += 3
            else:
                # the nd digits of m at out[first:first + nd]: after "0." and -e-1
                # zeros, or one byte on (where the leading digit(s) move left to make
                # room for the point)
                first = pos
                if layout == _FIXED_SMALL:
                    out[pos] = 48
                    out[pos + 1] = 46
                    out[pos + 2] = 48
                    out[pos + 3] = 48
                    out[pos + 4] = 48
                    first = pos + 1 - e
                elif layout != _INTEGER:
                    first = pos + 1
                end = first + nd
                # two digits per step from the "00".."99" table (unsigned: numba's
                # signed // carries floor semantics; // 100 becomes a multiply)
                u = np.uint64(m)
                i = end
                while i - first >= 2:
                    q = u // hundred
                    d = 2 * int(u - q * hundred)
                    out[i - 2] = pairs[d]
                    out[i - 1] = pairs[d + 1]
                    i -= 2
                    u = q
                if i > first:
                    out[i - 1] = 48 + int(u)
                if layout == _INTEGER:
                    pos = end
                else:
                    if layout == _FIXED:  # e + 1 digits, the point, the others
                        for i in range(pos, pos + e + 1):
                            out[i] = out[i + 1]
                        out[pos + e + 1] = 46
                    elif layout == _SCIENTIFIC:
                        out[pos] = out[pos + 1]
                        out[pos + 1] = 46
                    # trailing zeros, then a bare point, dropped (a nonzero digit or
                    # the point comes first)
                    while out[end - 1] == 48:
                        end -= 1
                    if out[end - 1] == 46:
                        end -= 1
                    pos = end
                    if layout == _SCIENTIFIC:  # e±XX (at least two digits)
                        out[pos] = 101
                        out[pos + 1] = 43 if e >= 0 else 45
                        ae = e if e >= 0 else -e
                        if ae >= 100:
                            out[pos + 2] = 48 + ae // 100
                            ae %= 100
                            pos += 1
                        out[pos + 2] = pairs[2 * ae]
                        out[pos + 3] = pairs[2 * ae + 1]
                        pos += 4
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
    return compiled(
        _rows_loop, (_digit_count, _two_product, _rounding_side, _plan), error_model="numpy"
    )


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
    end = kernel(cols, cols.view(np.int64), prec, out, bounds, _PAIRS)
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
