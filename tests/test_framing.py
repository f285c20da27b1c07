"""Line framing: CRLF/LF, bounded length, independent of how bytes are chunked."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.io.framing import LineFramer

MAX = 32


def reference_lines(data: bytes, max_line: int) -> tuple[list[bytes], int]:
    """Slow, obvious reference: split the complete stream on b"\\n"."""
    pieces = data.split(b"\n")
    complete, tail = pieces[:-1], pieces[-1]
    out, errors = [], 0
    for raw in complete:
        if len(raw) > max_line:
            errors += 1
            continue
        line = raw[:-1] if raw.endswith(b"\r") else raw
        if line:
            out.append(line)
    if len(tail) > max_line:
        errors += 1
    return out, errors


def feed_chunked(data: bytes, cuts: list[int], max_line: int = MAX) -> tuple[list[bytes], int]:
    framer = LineFramer(max_line)
    out: list[bytes] = []
    bounds = [0, *sorted(c % (len(data) + 1) for c in cuts), len(data)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        out.extend(framer.feed(data[a:b]))
        assert framer.pending <= max_line
    return out, framer.errors


def test_crlf_and_lf_and_empty_lines():
    framer = LineFramer()
    lines = framer.feed(b"A: 1 2 3\r\nB\n\r\n\nC\r")
    assert lines == [b"A: 1 2 3", b"B"]
    assert framer.pending == 2
    assert framer.feed(b"\n") == [b"C"]
    assert framer.lines == 3 and framer.errors == 0


def test_overlong_line_is_cut_counted_and_memory_bounded():
    framer = LineFramer(max_line=4096)
    megabyte = bytes(np.random.default_rng(1).integers(0, 256, 1 << 20, dtype=np.uint8))
    megabyte = megabyte.replace(b"\n", b"x")
    for i in range(0, len(megabyte), 1000):
        assert framer.feed(megabyte[i : i + 1000]) == []
        assert framer.pending <= 4096
    assert framer.errors == 1
    # the stream recovers at the next newline: the rest of the long line is dropped
    assert framer.feed(b"tail of it\nA: 1 2 3\r\n") == [b"A: 1 2 3"]
    assert framer.errors == 1


def test_line_of_exactly_max_is_kept():
    framer = LineFramer(max_line=8)
    assert framer.feed(b"12345678\n123456789\n") == [b"12345678"]
    assert framer.errors == 1


def test_nul_and_non_utf8_bytes_pass_through():
    framer = LineFramer()
    assert framer.feed(b"\x00\xff\xfe\r\n") == [b"\x00\xff\xfe"]


def test_reset_drops_partial_line():
    framer = LineFramer()
    framer.feed(b"A: 1 2")
    assert framer.reset() == 6
    assert framer.feed(b"B\n") == [b"B"]


lines_alphabet = st.sampled_from([b"A", b"1", b" ", b"\r", b"\n", b"\x00", b"\xff", b"\r\n"])


@settings(max_examples=300, deadline=None)
@given(
    data=st.lists(lines_alphabet, max_size=200).map(b"".join),
    cuts=st.lists(st.integers(min_value=0, max_value=10_000), max_size=20),
)
def test_framing_does_not_depend_on_chunking(data, cuts):
    whole = feed_chunked(data, [])
    chunked = feed_chunked(data, cuts)
    assert chunked == whole
    assert whole == reference_lines(data, MAX)


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=400), cuts=st.lists(st.integers(0, 400), max_size=10))
def test_arbitrary_bytes_never_raise_and_match_reference(data, cuts):
    assert feed_chunked(data, cuts) == reference_lines(data, MAX)
