"""The block reader of lsm6 / lsm303 logs (vectorised byte checks, one numpy parse per
run of plain lines) gives exactly what the per-line parser gives: the same rows,
values, line numbers, skipped lines and warnings, whatever odd lines are mixed in."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imu_tui.errors import DataError
from imu_tui.io import rawlog
from imu_tui.io.framing import DEFAULT_MAX_LINE
from imu_tui.io.parsers import parse_line

BLANKS = st.text(alphabet=" \t", max_size=3)
INTS = st.one_of(
    st.integers(-40000, 40000).map(str),
    st.integers(-(10**22), 10**22).map(str),
    st.sampled_from(["-0", "+0", "+17", "007", "-000"]),
)


@st.composite
def device_line(draw, second: str) -> bytes:
    """A plain ``A: … X: …`` line with random blanks and integers."""
    sep = lambda: draw(st.text(alphabet=" \t", min_size=1, max_size=3))  # noqa: E731
    a = [draw(INTS) for _ in range(3)]
    b = [draw(INTS) for _ in range(3)]
    text = (
        draw(BLANKS) + "A:" + draw(BLANKS) + a[0] + sep() + a[1] + sep() + a[2] + sep()
        + second + ":" + draw(BLANKS) + b[0] + sep() + b[1] + sep() + b[2] + draw(BLANKS)
    )  # fmt: skip
    return text.encode() + draw(st.sampled_from([b"\n", b"\r\n"]))


ODD = [
    b"\n", b"\r\n", b"  \n", b"\r\r\n", b"Failed to detect and initialize IMU!\r\n",
    b"A: 1 2 3 G: 4 5\n", b"A: 1 2 3 G: 4 5 6 7\n", b"A:1 2 3 G:4 5 6\n", b"A: 1 2 3G: 4 5 6\n",
    b"A: +-1 2 3 G: 4 5 6\n", b"A: 1- 2 3 G: 4 5 6\n", b"A: - 2 3 G: 4 5 6\n",
    b"A: 1 2 3 G: 4 5 6 A:\n", b"x A: 1 2 3 G: 4 5 6\n", b"A: 1 2 3 M: 4 5 6\n",
    b"A: 1 2 3 G: 4 5 6\x00\n", b"A: 1 2\r3 G: 4 5 6\n", b"A: 1.5 2 3 G: 4 5 6\n",
    b"A: 1 2 3 G: 4 5 6\x0b\n", "A: 1 2 ٣ G: 4 5 6\n".encode(), b"A: 1 2 3 G: 4 5 6 \xff\n",
    b"A: 1e3 2 3 G: 4 5 6\n", b"A: 1 2 3 : 4 5 6\n", b"G: 1 2 3 A: 4 5 6\n", b"3 4 5\n",
    b"A: " + b" " * DEFAULT_MAX_LINE + b"1 2 3 G: 4 5 6\n", b"Fs,100\n", b"A: 1 2 3 G: 4 5 6",
]  # fmt: skip


def read_all(path: Path, per_line: bool, monkeypatch) -> tuple:
    """Everything a reader gives for ``path``: rows, values, lines, warnings, counts,
    and the DataError (if any), with the block reader or the per-line one."""
    with monkeypatch.context() as m:
        if per_line:
            m.setattr(rawlog, "_BLOCK_FORMATS", {})
        try:
            reader = rawlog.RawLogReader(path, rate_hz=100.0, chunk_rows=7)
        except DataError as exc:
            return ("open", str(exc))
        chunks, error = [], None
        try:
            chunks = list(reader)
        except DataError as exc:
            error = str(exc)
    cat = lambda f: np.concatenate([getattr(c, f) for c in chunks]) if chunks else None  # noqa: E731
    return (
        [(f, cat(f)) for f in ("t_s", "accel_raw", "gyro_raw", "accel_mps2", "lines")],
        reader.fmt, reader.warnings, reader.malformed, reader.messages, error,
        [len(c) for c in chunks],
    )  # fmt: skip


def same(a, b) -> None:
    if a[0] == "open" or b[0] == "open":
        assert a == b
        return
    for (name, x), (_, y) in zip(a[0], b[0], strict=True):
        assert (x is None) == (y is None), name
        if x is not None:
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.tobytes() == y.tobytes(), name  # bit for bit (-0.0 too)
    assert a[1:] == b[1:]


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    second=st.sampled_from(["G", "M"]),
    data=st.data(),
)
def test_block_reader_equals_the_per_line_parser(tmp_path_factory, monkeypatch, second, data):
    lines = data.draw(
        st.lists(
            st.one_of(
                device_line(second),
                device_line(second),
                device_line(second),
                st.sampled_from(ODD),
            ),
            min_size=1,
            max_size=40,
        )
    )
    path = tmp_path_factory.mktemp("log") / "log.txt"
    path.write_bytes(b"".join(lines))
    same(read_all(path, False, monkeypatch), read_all(path, True, monkeypatch))


@pytest.mark.parametrize("second", ["G", "M"])
def test_every_odd_line_is_refused_by_the_byte_checks(second):
    """The byte checks accept exactly the ASCII lines the per-line parser reads as data
    (others, e.g. Unicode digits, which Python's float reads, go line by line)."""
    fmt = "lsm6" if second == "G" else "lsm303"
    for line in ODD:
        whole = line if line.endswith(b"\n") else line + b"\n"
        ok = rawlog.regular_lines(whole, ord(second), DEFAULT_MAX_LINE)
        p = parse_line(whole.rstrip(b"\n").removesuffix(b"\r"), fmt)
        plain = len(whole) <= DEFAULT_MAX_LINE and whole.isascii()
        assert bool(ok[0]) == (p.kind == "data" and p.fmt == fmt and plain), line


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(["G", "M"]).flatmap(lambda s: st.tuples(st.just(s), device_line(s))))
def test_plain_lines_are_accepted_and_parsed_alike(case):
    second, line = case
    fmt = "lsm6" if second == "G" else "lsm303"
    assert rawlog.regular_lines(line, ord(second), DEFAULT_MAX_LINE).tolist() == [True]
    p = parse_line(line.rstrip(b"\n").removesuffix(b"\r"), fmt)
    got = rawlog.parse_regular(line)
    other = p.gyro if fmt == "lsm6" else p.mag
    assert got is not None
    assert got.tobytes() == np.array([[*p.accel, *other]]).tobytes()
