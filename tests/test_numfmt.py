"""numfmt.format_rows writes exactly the bytes printf's %.Pg / %d would."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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
