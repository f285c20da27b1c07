"""The compiled block parser (imu_tui.io.fastparse) gives loadtxt's doubles bit for
bit on plain blocks, and falls back (None) on everything else; the reader's chunks,
warnings and messages are the same with it and without it."""

from __future__ import annotations

import io
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.errors import DataError
from imu_tui.io import fastparse
from imu_tui.io.fastparse import Layout, parse_plain
from imu_tui.io.table import open_table

NUMBER = re.compile(rb" *[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)? *")
SKIPPED = re.compile(rb'[^"\r\n\x00\x80-\xff]*')


@pytest.fixture(scope="module")
def compiled_loop():
    import numba  # noqa: F401  (a default dependency; kernel() needs it loaded)

    loop = fastparse.kernel()
    assert loop is not None and loop is not fastparse.parse_loop
    return loop


def reference(block: bytes, delim: str, ncells: int, usecols: tuple[int, ...]):
    """loadtxt's (n, used) array of the block, or None where loadtxt refuses it or a
    line does not have ``ncells`` cells (loadtxt alone does not check that)."""
    lines = block.split(b"\n")[:-1]
    if any(len(line.removesuffix(b"\r").split(delim.encode())) != ncells for line in lines):
        return None
    try:
        ref = np.loadtxt(
            io.BytesIO(block),
            delimiter=delim,
            usecols=usecols,
            dtype=np.float64,
            ndmin=2,
            comments=None,
            quotechar='"',
        )
    except ValueError:
        return None
    return ref if ref.shape[0] == len(lines) else None


def is_plain(block: bytes, delim: str, ncells: int, usecols: tuple[int, ...]) -> bool:
    """The module's definition of a plain block, written as regular expressions."""
    if not block.endswith(b"\n"):
        return False
    for line in block.split(b"\n")[:-1]:
        cells = line.removesuffix(b"\r").split(delim.encode())
        if len(cells) != ncells:
            return False
        for k, cell in enumerate(cells):
            grammar = NUMBER if k in usecols else SKIPPED
            if not grammar.fullmatch(cell):
                return False
    return True


def check(block: bytes, delim: str, ncells: int, usecols: tuple[int, ...], loop) -> bool:
    """Assert the parser's answer on one block; True when it took the fast path."""
    n_lines = block.count(b"\n")
    got = parse_plain(block, Layout(delim, ncells, usecols), n_lines, loop)
    plain = is_plain(block, delim, ncells, usecols)
    if not plain:
        assert got is None, block
        return False
    ref = reference(block, delim, ncells, usecols)
    assert ref is not None, block  # a plain block is one loadtxt reads
    assert got is not None, block  # ... and the fast path takes it
    assert got.shape == ref.shape
    # bit for bit: -0.0 against 0.0, the last bit of every double
    np.testing.assert_array_equal(got.view(np.int64), ref.view(np.int64), err_msg=repr(block))
    return True


def fmt(value: float, style: str) -> str:
    return {
        "f6": f"{value:.6f}",
        "repr": repr(float(value)),
        "g17": f"{value:.17g}",
        "e": f"{value:e}",
        "e3": f"{value:.3E}",
        "g": f"{value:g}",
        "f0": f"{value:.0f}",
        "f2": f"{value:.2f}",
    }[style]


STYLES = ["f6", "repr", "g17", "e", "e3", "g", "f0", "f2"]
BAD = ["1.2.3", "1e", "-", "", "abc", '"1.5"', "nan", "inf", "1_0", "0x10", "1 2", "\t1", "1e+"]
SPECIAL = ["-0", "-0.000", "+0", "0e999", "-0e-999", "1e400", "1e-400", ".5", "5.", "007.50"]
FLOATS = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(min_value=-20.0, max_value=20.0),
    st.floats(min_value=-1e-3, max_value=1e-3),
    st.integers(-(10**20), 10**20).map(float),
)


@st.composite
def cells(draw, plain_only: bool) -> str:
    """One used cell: a float in some style, maybe with a sign, zeros and blanks."""
    kind = draw(st.sampled_from(["number"] * 8 + ["special"] + ([] if plain_only else ["bad"])))
    if kind == "special":
        return draw(st.sampled_from(SPECIAL))
    if kind == "bad":
        return draw(st.sampled_from(BAD))
    value = draw(FLOATS)
    text = fmt(value, draw(st.sampled_from(STYLES)))
    if not text.startswith("-") and draw(st.booleans()):
        text = "+" + text
    zeros = draw(st.integers(0, 25)) if draw(st.booleans()) else 0
    if zeros:  # leading zeros must not take up the mantissa's digits
        sign = text[0] if text[0] in "+-" else ""
        text = sign + "0" * zeros + text[len(sign) :]
    if draw(st.booleans()):
        text = " " * draw(st.integers(0, 2)) + text + " " * draw(st.integers(0, 2))
    return text


@st.composite
def blocks(draw, plain_only: bool = False, max_rows: int = 12):
    """(block, delimiter, ncells, usecols): random layouts, used columns in any order."""
    delim = draw(st.sampled_from([",", ";", "\t", "|"]))
    ncells = draw(st.integers(1, 6))
    usecols = tuple(draw(st.permutations(range(ncells)))[: draw(st.integers(1, ncells))])
    crlf = draw(st.booleans())
    lines = []
    for _ in range(draw(st.integers(1, max_rows))):
        row = []
        for k in range(ncells):
            if k in usecols:
                row.append(draw(cells(plain_only)))
            else:  # a skipped cell: a number, some text or nothing
                row.append(draw(st.one_of(cells(True), st.text("abc _:/-.0123456789", max_size=6))))
        lines.append(delim.join(row))
    if not plain_only and draw(st.integers(0, 9)) == 0:  # a blank, ragged or NUL line
        extra = draw(st.sampled_from(["", delim.join(["1"] * (ncells + 1)), "1\x00"]))
        lines.insert(draw(st.integers(0, len(lines))), extra)
    end = "\r\n" if crlf else "\n"
    block = (end.join(lines) + end).encode()
    return block, delim, ncells, usecols


@settings(max_examples=600, deadline=None)
@given(blocks())
def test_compiled_parser_equals_loadtxt_or_falls_back(compiled_loop, case):
    check(*case, compiled_loop)


@settings(max_examples=150, deadline=None)
@given(blocks(max_rows=4))
def test_the_plain_python_loop_is_the_same_parser(case):
    # what numba compiles, run as Python (the run never does: it keeps loadtxt)
    check(*case, fastparse.parse_loop)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.lists(FLOATS, min_size=7, max_size=7), min_size=1, max_size=30),
    st.sampled_from(["f6", "repr"]),
)
def test_recording_formats_take_the_fast_path(compiled_loop, rows, style):
    """What --record writes (%.6f) and Python's repr are parsed in the loop (not
    handed back to loadtxt as a block)."""
    block = "".join(",".join(fmt(v, style) for v in row) + "\n" for row in rows).encode()
    assert check(block, ",", 7, tuple(range(7)), compiled_loop)


def test_hard_decimals_are_exact(compiled_loop):
    """Doubles next to powers of ten, halfway-looking decimals, 2^53 and around it,
    the Clinger limits (10^22, 10^-22), subnormals: every one as loadtxt gives it."""
    vals = [2.0**53, 2.0**53 + 2, 2.0**53 - 1, 9007199254740993.0, 5e-324, 2.2250738585072014e-308]
    vals += [0.1, 0.2, 0.3, 1 / 3, 2 / 3, 1e22, 1e23, 1e-22, 1e-23, 123456.789e-17]
    for k in range(-30, 31):
        p = 10.0**k
        vals += [p, np.nextafter(p, 0), np.nextafter(p, np.inf), 0.5 * p, 9.999999 * p]
    texts = []
    for v in vals:
        for style in STYLES:
            texts += [fmt(v, style), fmt(-v, style)]
    texts += ["9007199254740993", "9007199254740992", "9007199254740991", "1" * 18, "1" * 19]
    texts += ["0." + "0" * 30 + "1", "1" + "0" * 22, "1" + "0" * 23, "4.35072358e-19"]
    texts += ["0.0000000000000000000000012345", "123456789012345678e-22", "1e22", "1e-22"]
    block = "".join(f"{t}, {t} \n" for t in texts).encode()
    assert check(block, ",", 2, (0, 1), compiled_loop)
    assert check(block, ",", 2, (0, 1), fastparse.parse_loop)


@pytest.mark.parametrize(
    "block",
    [
        b"1,2,3\n4,5\n",  # ragged: short
        b"1,2,3\n4,5,6,7\n",  # ragged: long
        b"1,2,3\n4,5,6,\n",  # a trailing separator
        b"1.2.3,2,3\n",
        b"1e,2,3\n",
        b"-,2,3\n",
        b",2,3\n",  # an empty used cell
        b"abc,2,3\n",
        b'"1",2,3\n',  # quoted
        b'1,"x,y",3\n',  # a quoted separator in a skipped cell
        b"1,2,3\n\n4,5,6\n",  # a blank line
        b"1,2,3\n4,5\x00,6\n",  # NUL
        b"1,\x00,3\n",  # NUL in a skipped cell
        b"1\r,2,3\n",  # CR not at the end of the line
        b"1,2,3",  # no newline at the end
        b"nan,2,3\n",
        b"inf,2,3\n",
        b"1,caf\xc3\xa9,3\n",  # non-ASCII in a skipped cell
        b"0x1p3,2,3\n",
        b"1 2,2,3\n",
    ],
)
def test_malformed_blocks_fall_back(compiled_loop, block):
    layout = Layout(",", 3, (0, 2))
    for loop in (compiled_loop, fastparse.parse_loop):
        assert parse_plain(block, layout, max(block.count(b"\n"), 1), loop) is None


def test_layouts_the_fast_path_does_not_take():
    assert not Layout(" ", 3, (0, 1)).usable  # blank-separated: runs of blanks
    assert not Layout("µ", 3, (0, 1)).usable  # not one ASCII byte
    assert not Layout(",", 3, (0, 0)).usable  # one column used twice
    assert not Layout(".", 3, (0, 1)).usable  # a byte of a number
    assert not Layout(",", 3, (0, 3)).usable  # beyond the header
    assert Layout("\t", 3, (2, 0)).usable


def read(path, chunk_rows: int):
    """(chunks' arrays, error message or None, warnings) of reading ``path``."""
    reader = open_table(path, chunk_rows=chunk_rows)
    got, error = [], None
    try:
        for c in reader:
            got.append((c.t_s, c.accel_mps2, c.gyro_radps, c.lines))
    except DataError as exc:
        error = str(exc)
    return got, error, list(reader.warnings)


GOOD = "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps,note\n"


def rows(n: int, style: str = "f6", end: str = "\n", note: str = "ok") -> list[str]:
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        vals = [k * 0.01 + 1e-6 * k % 7, *rng.normal(0, 3, 6)]
        out.append(",".join(fmt(v, style) for v in vals) + "," + note + end)
    return out


FILES = {
    "plain": GOOD + "".join(rows(300)),
    "repr-crlf": GOOD.replace("\n", "\r\n") + "".join(rows(300, "repr", "\r\n")),
    "text-last": GOOD + "".join(rows(300, note="a b")),
    "cut-last": GOOD + "".join(rows(300)) + "3.01,1,2",
    "ragged": GOOD + "".join(rows(150)) + "1.5,1,2\n" + "".join(rows(150)),
    "1.2.3": GOOD + "".join(rows(200)) + "9.99,1.2.3,1,1,1,1,1,x\n",
    "1e": GOOD + "".join(rows(200)) + "9.99,1e,1,1,1,1,1,x\n",
    "minus": GOOD + "".join(rows(200)) + "9.99,-,1,1,1,1,1,x\n",
    "empty": GOOD + "".join(rows(200)) + "9.99,,1,1,1,1,1,x\n",
    "text": GOOD + "".join(rows(200)) + "9.99,abc,1,1,1,1,1,x\n",
    "quoted": GOOD + "".join(rows(200)) + '9.99,"1",1,1,1,1,1,x\n',
    "blank": GOOD + "".join(rows(100)) + "\n" + "".join(rows(100)),
    "nul": GOOD + "".join(rows(200)) + "9.99,1\x00,1,1,1,1,1,x\n",
    "nul-padding": GOOD + "".join(rows(200)) + "\x00" * 40 + "\n",
    "nan": GOOD + "".join(rows(200)) + "9.99,nan,1,1,1,1,1,x\n",
    "backwards": GOOD + "".join(rows(200)) + "0.5,1,1,1,1,1,1,x\n",
    "huge": GOOD + "".join(rows(200)) + "9.99,1e300,1,1,1,1,1,x\n",
}


@pytest.mark.parametrize("name", sorted(FILES))
def test_reader_is_the_same_with_and_without_the_fast_path(
    compiled_loop, tmp_path, monkeypatch, name
):
    """Chunks, file lines, the error's ``file:line: what`` and the warnings: the same
    whether blocks go through the compiled parser or loadtxt (and the line loop)."""
    path = tmp_path / f"{name}.csv"
    path.write_bytes(FILES[name].encode())
    calls = []
    real = fastparse.parse_plain

    def spy(*a, **kw):
        out = real(*a, **kw)
        calls.append(out is not None)
        return out

    monkeypatch.setattr("imu_tui.io.csvblocks.parse_plain", spy)
    for chunk_rows in (7, 64, 1000):  # (1000: the whole file in one block)
        fast = read(path, chunk_rows)
        with monkeypatch.context() as m:
            m.setattr(fastparse, "kernel", lambda: None)
            slow = read(path, chunk_rows)
        assert fast[1:] == slow[1:]
        assert len(fast[0]) == len(slow[0])
        for a, b in zip(fast[0], slow[0], strict=True):
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)
    assert any(calls), "the compiled parser took no block"
    if name in ("plain", "repr-crlf", "text-last", "cut-last"):
        assert slow[1] is None
    else:
        assert slow[1] is not None or slow[2]  # an error, or a warning (padding)


def test_runs_without_numba_loaded_keep_loadtxt_and_never_import_it(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text(FILES["plain"])
    code = textwrap.dedent(
        f"""
        import sys
        from imu_tui import jit
        from imu_tui.io import fastparse
        from imu_tui.io.table import open_table
        assert sum(len(c) for c in open_table({str(path)!r}, chunk_rows=50)) == 300
        assert fastparse.kernel() is None and "numba" not in sys.modules
        import numba
        jit.use_compiled(False)  # a short --batch file: the uncompiled loops
        assert fastparse.kernel() is None
        jit.use_compiled(True)
        assert (fastparse.kernel() is not None) == (jit.numba_available())
        print("ok")
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
