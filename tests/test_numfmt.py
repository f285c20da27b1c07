"""numfmt.format_rows writes exactly the bytes printf's %.Pg / %d would."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui import numfmt
from imu_tui.numfmt import format_rows


def printf(table: np.ndarray, precisions: list[int]) -> bytes:
    fmt = ",".join("%d" if p == 0 else f"%.{p}g" for p in precisions) + "\n"
    return ((fmt * table.shape[0]) % tuple(table.ravel().tolist())).encode("ascii")


def hard_values() -> np.ndarray:
    """Specials, powers of ten and their neighbours, rounding edges, half-way cases."""
    vals = [0.0, -0.0, np.nan, np.inf, -np.inf, 0.5, 1.5, 2.5, -2.5, 0.25, 0.125]
    vals += [1.0000000005, 9.9999999995, 9.99999999949, 999999999.95, 99999.999995]
    vals += [1e-5, 1e-4, 0.0001, 0.00012345, 123456789012.0, 1234567890123.0, 5e-324]
    vals += [1.7976931348623157e308, 2.2250738585072014e-308, 3.0, 1e16, 12345678.9]
    for k in range(-25, 26):
        p = 10.0**k
        vals += [p, np.nextafter(p, 0), np.nextafter(p, np.inf), -p, 5 * p, 9.5 * p]
    return np.array(vals)


@pytest.mark.parametrize("p", list(range(1, 16)))
def test_hard_values_at_every_precision(p):
    v = hard_values()
    t = np.column_stack([v, v[::-1]])
    assert format_rows(t, [p, p]) == printf(t, [p, p])


def test_random_magnitudes_and_the_estimates_layout():
    rng = np.random.default_rng(0)
    n = 20000
    t = rng.normal(size=(n, 8)) * np.exp(rng.uniform(-35, 35, (n, 8)))
    t[::7, 1] = 0.0
    t[::11, 2] = np.nan
    t[::13, 3] = -np.inf
    t[:, 4] = np.round(t[:, 4])
    t[:, 5] = rng.integers(0, 2, n)  # a 0/1 column written with %d
    t[:, 6] = rng.uniform(-3, 3, n)  # %d truncates toward zero, like Python's
    t[:, 0] = np.arange(n) * 0.01 + 12345.678  # t_s at %.12g
    prec = [12, 10, 10, 10, 10, 0, 0, 10]
    assert format_rows(t, prec) == printf(t, prec)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=30),
    st.integers(min_value=1, max_value=15),
)
def test_any_float_at_any_precision(values, p):
    t = np.array(values, dtype=float)[:, None]
    assert format_rows(t, [p]) == printf(t, [p])


def plain_loop(table: np.ndarray, precisions: list[int]) -> bytes:
    """format_rows through the very loop numba compiles, run as Python."""
    fmt = ",".join("%d" if p == 0 else f"%.{p}g" for p in precisions) + "\n"
    return numfmt._run(numfmt._rows_loop, table, np.array(precisions), fmt)


def neighbours(x: float, steps: int) -> float:
    """x moved by ``steps`` ulps (toward +inf when steps > 0)."""
    for _ in range(abs(steps)):
        x = float(np.nextafter(x, np.inf if steps > 0 else -np.inf))
    return x


_ulps = st.integers(min_value=-3, max_value=3)
_digits = st.integers(min_value=1, max_value=15)
# powers of ten (the nearest double to 10^k) and the doubles around them
_powers = st.builds(lambda k, s: neighbours(float(f"1e{k}"), s), st.integers(-308, 308), _ulps)
# d.ddd…d5 × 10^e with P digits before the 5: the decimal half-way cases (rarely a
# double exactly, so y lands within an ulp of m + 1/2)
_halfway = st.builds(
    lambda d, lead, e, s: neighbours(float(f"{lead}.{d}5e{e}"), s),
    st.text("0123456789", min_size=0, max_size=14),
    st.integers(1, 9),
    st.integers(-30, 30),
    _ulps,
)
# m + 1/2 exactly, scaled by 2^-j: true ties at some precision (round half to even)
_ties = st.builds(lambda m, j: (m + 0.5) * 2.0**-j, st.integers(0, 2**40), st.integers(0, 12))
# 99…95 × 10^(e-P+1): rounds up to 10^(e+1) at P digits, across the fixed/scientific
# switch (e near -5, -4 and P - 1, P)
_switch = st.builds(
    lambda p, e, s: neighbours(float(f"{'9' * p}5e{e - p}"), s),
    _digits,
    st.integers(-7, 17),
    _ulps,
)
_subnormal = st.floats(min_value=5e-324, max_value=2.2250738585072014e-308)
# 1e±15 .. 1e±308: where 10^k is no longer an exact double
_huge_tiny = st.builds(
    lambda f, k: f * 10.0**k,
    st.floats(min_value=1.0, max_value=9.999999),
    st.integers(15, 307) | st.integers(-308, -15),
)
_hard = _powers | _halfway | _ties | _switch | _subnormal | _huge_tiny | st.floats(allow_nan=True)


@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.tuples(_hard, st.booleans()), min_size=1, max_size=40),
    st.integers(min_value=0, max_value=15),
)
def test_hard_cases_compiled_and_plain(values, p):
    v = np.array([-x if neg else x for x, neg in values], dtype=float)
    if p == 0:  # Python's %d refuses nan and inf
        v = v[np.isfinite(v)]
        if v.size == 0:
            return
    t = v[:, None]
    ref = printf(t, [p])
    assert format_rows(t, [p]) == ref
    assert plain_loop(t, [p]) == ref


def test_the_binary_exponent_gives_the_decimal_one():
    # _plan takes ⌊log10 2^b⌋ as (b·78913) >> 18: exact over the whole double range
    for b in range(-1074, 1024):
        exact = len(str(2**b)) - 1 if b >= 0 else len(str(5**-b)) - 1 + b
        assert (b * 78913) >> 18 == exact, b


def ordinary_table(n: int, seed: int) -> np.ndarray:
    """Estimates-like columns: time, velocities and variances over many decades,
    gains in (0, 1), λ exactly 1 or a bit above, NIS."""
    rng = np.random.default_rng(seed)
    t = np.empty((n, 8))
    t[:, 0] = np.cumsum(0.01 + np.abs(rng.normal(0, 3e-4, n))) + 1.7e9
    t[:, 1:3] = rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-8, 3, (n, 2))
    t[:, 3] = 10.0 ** rng.uniform(-12, -2, n)
    t[:, 4] = rng.uniform(0, 1, n)
    t[:, 5] = np.where(rng.uniform(size=n) < 0.5, 1.0, 1.0 + rng.exponential(1, n))
    t[:, 6] = rng.chisquare(1, n)
    t[:, 7] = rng.integers(0, 2, n)
    return t


def test_ordinary_data_takes_the_fast_path():
    # the fast loop decides almost every value itself: Python's % is the exception
    t = ordinary_table(20000, 3)
    prec = np.array([15, 10, 10, 10, 10, 10, 10, 0])
    kernel = numfmt._kernel() or numfmt._rows_loop
    cols = np.ascontiguousarray(t.T)
    out = np.empty(t.size * numfmt._WIDTH, dtype=np.uint8)
    bounds = np.empty(t.shape[0] + 1, dtype=np.int64)
    kernel(cols, cols.view(np.int64), prec, 0, t.shape[0], out, bounds, numfmt._PAIRS)
    undecided = int(np.count_nonzero(bounds[:-1] < 0))
    assert undecided <= 2, undecided  # of 20000 rows
    assert format_rows(t, prec) == printf(t, prec)


def test_the_plain_python_loop_gives_the_same_bytes():
    # without numba format_rows uses %; here the very loop numba compiles runs as Python
    code = textwrap.dedent(
        """
        import numpy as np
        from imu_tui import numfmt
        assert numfmt._kernel() is None
        rng = np.random.default_rng(1)
        t = rng.normal(size=(300, 4)) * np.exp(rng.uniform(-30, 30, (300, 4)))
        t[::5, 1] = np.nan
        t[:, 3] = rng.integers(0, 2, 300)
        prec = np.array([12, 10, 3, 0])
        fmt = "%.12g,%.10g,%.3g,%d\\n"
        ref = ((fmt * 300) % tuple(t.ravel().tolist())).encode()
        assert numfmt._run(numfmt._rows_loop, t, prec, fmt) == ref
        assert numfmt.format_rows(t, prec) == ref
        print("ok")
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={"IMU_TUI_NO_NUMBA": "1", "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_bad_precisions_are_refused():
    with pytest.raises(ValueError, match="precisions"):
        format_rows(np.zeros((2, 2)), [10])
    with pytest.raises(ValueError, match="precisions"):
        format_rows(np.zeros((2, 1)), [16])


@pytest.mark.parametrize("plain", [False, True])
def test_blocks_with_rows_left_to_python(plain):
    # rows the loop cannot format (subnormals, 1e300, 1e-300) among ordinary ones,
    # across block edges: the pieces join to %'s text, in order
    t = ordinary_table(101, 4)
    t[[0, 6, 7, 50, 100], 2] = [5e-324, 1e300, -1e-300, 2.5e-310, 1.2345e250]
    prec = [15, 10, 10, 10, 10, 10, 10, 0]
    loop = numfmt._rows_loop if plain else None
    formatter = numfmt.ColumnFormatter(prec, block_rows=7, loop=loop)
    pieces: list[bytes] = []
    for half in (t[:60], t[60:]):  # one formatter, two tables: its buffers reused
        formatter.write(half.T, lambda piece: pieces.append(bytes(piece)))
    assert b"".join(pieces) == printf(t, prec)


@pytest.mark.parametrize("behind", [False, True])
def test_estimates_writer_file(tmp_path, behind):
    # three chunks through the worker thread into the committed file: the header,
    # then %'s rows of the columns, -0.0 written as 0. behind: the worker is held
    # busy, so the caller formats the later chunks itself (the worker writes them)
    import threading

    from imu_tui.batch import EstimatesWriter, estimate_columns
    from imu_tui.estimation.bank import FilterOutput
    from imu_tui.pipeline import EstimateChunk

    rng = np.random.default_rng(5)
    tables = []
    writer = EstimatesWriter(str(tmp_path / "est.csv"), ("x", "y"), ("kf",), "velocity")
    if behind:
        gate = threading.Event()
        for _ in range(writer.PENDING):  # the queue full of tasks that wait for the gate
            writer._pending.append(writer._pool.submit(gate.wait))
        own = writer._own.write

        def own_then_open(cols, sink):  # the caller formats, then lets the worker go
            own(cols, sink)
            gate.set()

        writer._own.write = own_then_open
    for lo in (0, 3000, 7000):
        n = 3000 + lo // 3
        t = ordinary_table(n, lo)
        x, lam, gain, nis = (t[:, 1:3], t[:, 4:6], t[:, 5:7], t[:, 2:4])
        v_meas = rng.normal(size=(n, 2))
        v_meas[::9] = -0.0
        kf = FilterOutput(x=x, lam=lam, gain=gain, nis=nis)
        est = EstimateChunk(t[:, 0], np.diff(t[:, 0], prepend=0.0), v_meas, v_meas, {"kf": kf})
        writer.write(est)
        if not behind:  # the worker done before the next chunk: it formats them all
            for task in writer._pending:
                task.result()
        cols = [t[:, 0]]
        for i in range(2):
            cols += [v_meas[:, i], x[:, i], lam[:, i], gain[:, i], nis[:, i]]
        tables.append(np.column_stack(cols))
    writer.commit()
    assert (writer.formatted_here > 0) == behind
    names, fmts = zip(*estimate_columns(("x", "y"), ("kf",), "velocity"), strict=True)
    table = np.concatenate(tables) + 0.0
    row = ",".join(fmts) + "\n"
    expected = ",".join(names) + "\n" + (row * table.shape[0]) % tuple(table.ravel().tolist())
    text = (tmp_path / "est.csv").read_bytes()
    assert b"-0," not in text and text == expected.encode("ascii")
