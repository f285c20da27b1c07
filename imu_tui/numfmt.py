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
    r0: int,
    r1: int,
    out: np.ndarray,
    bounds: np.ndarray,
    pairs: np.ndarray,
) -> int:
    """Format rows r0 <= r < r1 of the table whose column j is cols[j] (cols (c, n);
    bits: the same memory as int64) into out; bounds[r - r0] = start of row r
    (bounds[r1 - r0] = end). A row that needs Python gets an empty span and
    bounds[r - r0] = -1 - start. (One function: see _plan on why the writing calls no
    helper.)"""
    c = cols.shape[0]
    pos = 0
    hundred = np.uint64(100)
    for r in range(r0, r1):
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
            bounds[r - r0] = start
        else:
            pos = start
            bounds[r - r0] = -1 - start
    bounds[r1 - r0] = pos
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
    cols = np.asarray(cols, dtype=np.float64)
    pieces: list[bytes] = []
    formatter = ColumnFormatter(precisions, block_rows=max(1, cols.shape[-1]))
    formatter.write(cols, lambda piece: pieces.append(bytes(piece)))
    return b"".join(pieces)


class ColumnFormatter:
    """``format_columns`` for a stream of tables with the same precisions, block by
    block into buffers it keeps (no allocation or copy per block): ``write(cols, sink)``
    hands the text to ``sink`` piece by piece (``sink(bytes-like)``, e.g. a file's
    ``write``; a piece is valid only during the call).

    Args:
        precisions: per column, 1..15 (``%.Pg``) or 0 (``%d``).
        block_rows: rows formatted per call of the loop (its buffer holds
            ``block_rows · columns · 26`` bytes).
        loop: the formatting loop; default the compiled one, or none without numba
            (then CPython's ``%`` formats everything); the tests pass the plain loop.
    """

    def __init__(
        self,
        precisions: list[int] | np.ndarray,
        block_rows: int = 4096,
        loop: Callable | None = None,
    ) -> None:
        prec = np.array(precisions, dtype=np.int64).reshape(-1)
        if np.any((prec < 0) | (prec > 15)):
            raise ValueError(
                f"precisions: each must be 0 (%d) or 1..15 (%.Pg), got {prec.tolist()}"
            )
        self.precisions = prec
        self.row_fmt = ",".join("%d" if p == 0 else f"%.{p}g" for p in prec.tolist()) + "\n"
        self.block_rows = int(block_rows)
        self._loop = loop if loop is not None else _kernel()
        self._out = np.empty(0, dtype=np.uint8)
        self._bounds = np.empty(self.block_rows + 1, dtype=np.int64)

    def write(self, cols: np.ndarray, sink: Callable[[bytes | memoryview], object]) -> None:
        """The CSV text of the table whose column j is cols[j] (cols (c, n)) to ``sink``."""
        cols = np.ascontiguousarray(cols, dtype=np.float64)
        c, n = cols.shape
        if c != self.precisions.shape[0]:
            raise ValueError(f"precisions: {self.precisions.shape[0]} given for {c} columns")
        for r0 in range(0, n, self.block_rows):
            r1 = min(n, r0 + self.block_rows)
            if self._loop is None:  # without numba, CPython's % is the fast way
                values = tuple(cols[:, r0:r1].T.ravel().tolist())
                sink((self.row_fmt * (r1 - r0) % values).encode("ascii"))
                continue
            if self._out.size < self.block_rows * c * _WIDTH:
                self._out = np.empty(self.block_rows * c * _WIDTH, dtype=np.uint8)
            out, bounds = self._out, self._bounds
            end = self._loop(
                cols, cols.view(np.int64), self.precisions, r0, r1, out, bounds, _PAIRS
            )
            text = out.data
            k = r1 - r0
            bad = np.flatnonzero(bounds[:k] < 0)
            prev = 0
            for i in bad.tolist():  # rows the loop left to Python (rare; see the module doc)
                start = -1 - int(bounds[i])
                if start > prev:
                    sink(text[prev:start])
                sink((self.row_fmt % tuple(cols[:, r0 + i].tolist())).encode("ascii"))
                prev = start
            if end > prev:
                sink(text[prev:end])


def _run(loop: Callable, table: np.ndarray, prec: np.ndarray, row_fmt: str) -> bytes:
    """format_rows with a given loop (compiled, or plain ``_rows_loop`` in the tests)."""
    pieces: list[bytes] = []
    formatter = ColumnFormatter(prec, block_rows=max(1, table.shape[0]), loop=loop)
    assert formatter.row_fmt == row_fmt
    formatter.write(np.asarray(table, dtype=np.float64).T, lambda b: pieces.append(bytes(b)))
    return b"".join(pieces)
