"""Fuzz (hypothesis) over the file readers: the CSV table reader, the raw-log reader and
the line parser behind it, a sidecar's gap marks (``--batch`` and ``--replay``): for
any input nothing escapes but the documented errors (``DataError``; ``UsageError``
only for an option), and what is read is finite and in time order."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from imu_tui.errors import DataError, UsageError
from imu_tui.io.framing import LineFramer
from imu_tui.io.parsers import LineParser
from imu_tui.io.sidecar import gap_note, sidecar_path
from imu_tui.io.table import open_table

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

numbers = st.one_of(
    st.integers(-40000, 40000).map(str),
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
    st.sampled_from(["1e308", "-0", ".5", "5.", "+3", "1e-320", "0x10", "1_000"]),
)
cells = st.one_of(
    numbers,
    numbers,
    numbers,
    st.sampled_from(
        ["", " ", "nan", "inf", "abc", '"1,5"', '"x"', '"', "''", "\x00", "é", "12:00:00.5"]
    ),
    st.text(alphabet=' ,;"\t0123456789.-eE:xT\x00', max_size=6),
)
headers = st.sampled_from(
    [
        "t_s,ax_mps2,ay_mps2,az_mps2",
        "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps",
        "Time (s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g),note",
        "timestamp,AccX,AccY,AccZ,GyroX,GyroY,GyroZ",
        '"t_s","ax_mps2","ay_mps2","az_mps2","note, text"',
        "time;acc_x;acc_y;acc_z",
        "sensor,a,a,a\naxis,acc_x,acc_y,acc_z",
        "t_s\tax_g\tay_g\taz_g",
        "",
    ]
)
endings = st.sampled_from(["\n", "\r\n", "\r"])


@st.composite
def tables(draw):
    header = draw(headers)
    sep = ";" if ";" in header else "\t" if "\t" in header else ","
    width = max(header.splitlines()[-1].count(sep) + 1, 1) if header else 4
    good = st.lists(numbers, min_size=width, max_size=width)  # most rows: numbers, no cut
    bad = st.lists(cells, min_size=max(width - 1, 1), max_size=width + 1)
    rows = draw(st.lists(st.one_of(good, good, good, bad), max_size=12))
    end = draw(endings)
    lines = ([header] if header else []) + [sep.join(r) for r in rows]
    text = end.join(lines) + draw(st.sampled_from([end, ""]))
    return text.encode("utf-8", errors="surrogatepass")


raw_lines = st.one_of(
    st.tuples(*[st.integers(-40000, 40000)] * 6).map(
        lambda v: "A: {:6d} {:6d} {:6d}    G: {:6d} {:6d} {:6d}".format(*v)
    ),
    st.tuples(*[st.integers(-4000, 4000)] * 6).map(
        lambda v: "A: {:6d} {:6d} {:6d}    M: {:6d} {:6d} {:6d}".format(*v)
    ),
    st.lists(numbers, min_size=1, max_size=11).map(" ".join),
    st.lists(numbers, min_size=1, max_size=11).map(",".join),
    st.sampled_from(
        [
            "Fs,100",
            "# rate: 100",
            "Pololu MinIMU-9 + Arduino AHRS",
            "Failed to detect",
            "!ANG:1,2,3",
        ]
    ),
    st.text(max_size=30),
)


@st.composite
def raw_logs(draw):
    lines = draw(st.lists(raw_lines, min_size=1, max_size=30))
    garbage = draw(st.binary(max_size=20))
    end = draw(endings)
    body = end.join(lines).encode("utf-8", errors="surrogatepass")
    cut = draw(st.integers(0, len(body)))
    return body[:cut] + garbage + body[cut:] + end.encode()


def read_everything(path: Path, **kw) -> int:
    """Open and read ``path``; assert what comes out is sane; the rows read."""
    try:
        reader = open_table(path, **kw)
        n = 0
        last = -math.inf
        for c in reader:
            t = np.asarray(c.t_s)
            assert not np.isinf(c.accel_mps2).any()
            assert t.shape[0] == c.accel_mps2.shape[0]
            assert (
                np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and (t.size == 0 or t[0] > last)
            )
            last = float(t[-1]) if t.size else last
            n += t.size
        event("rows read" if n else "no rows")
        return n
    except (DataError, UsageError):
        event("documented error")
        return -1


@SETTINGS
@given(data=tables(), rate=st.sampled_from([None, 100.0]))
def test_fuzz_csv_reader_raises_only_documented_errors(data, rate):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "t.csv"
        path.write_bytes(data)
        read_everything(path, rate_hz=rate)
        read_everything(path, rate_hz=rate, columns="t=1,ax=2,ay=3,az=4", units="accel=m/s2")


@SETTINGS
@given(data=st.binary(max_size=300))
def test_fuzz_any_bytes_as_a_table_or_log(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "b.csv"
        path.write_bytes(data)
        read_everything(path)
        read_everything(path, rate_hz=50.0, sensor="minimu9v5")


@SETTINGS
@given(
    data=raw_logs(),
    rate=st.sampled_from([None, 100.0]),
    sensor=st.sampled_from([None, "minimu9v5"]),
)
def test_fuzz_raw_log_reader_raises_only_documented_errors(data, rate, sensor):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.txt"
        path.write_bytes(data)
        read_everything(path, rate_hz=rate, sensor=sensor)


@SETTINGS
@given(data=raw_logs(), cuts=st.lists(st.integers(0, 2000), max_size=8))
def test_fuzz_line_parser_over_any_chunking_never_raises(data, cuts):
    framer, parser = LineFramer(80), LineParser()
    pieces, start = [], 0
    for c in sorted(cuts):
        pieces.append(data[start:c])
        start = max(start, c)
    pieces.append(data[start:])
    for piece in pieces:
        for line in framer.feed(piece):
            p = parser.parse(line)
            assert p.kind in ("data", "message", "error")
            if p.kind == "data":
                for v in (p.accel, p.gyro, p.mag):
                    assert v is None or len(v) == 3


gap_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 10**6) | st.floats() | st.text(max_size=6),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=10,
)
gap_entries = st.fixed_dictionaries(
    {},
    optional={
        "row": gap_values | st.integers(-3, 400),
        "line": gap_values | st.integers(-3, 400),
        "t_s": gap_values,
        "duration_s": gap_values | st.floats(-1e3, 1e3),
        "reason": gap_values | st.sampled_from(["reconnect", "time"]),
    },
)
sidecars = st.fixed_dictionaries(
    {"gaps": st.lists(gap_entries | gap_values, max_size=4) | gap_values},
    optional={"gaps_total": gap_values, "gaps_s": gap_values, "sensor": st.none()},
)


@SETTINGS
@given(meta=sidecars)
def test_fuzz_sidecar_gap_marks_in_batch_and_replay(meta):
    from imu_tui.tui.sources import ReplaySource

    note = gap_note(meta, "f")
    assert note is None or (isinstance(note, str) and "\n" not in note)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "rec.csv"
        t = np.arange(300) / 100.0
        t[150:] += 3.0  # a real gap too
        path.write_text(
            "t_s,ax_mps2,ay_mps2,az_mps2\n" + "".join(f"{x:.6f},0.1,0,9.8\n" for x in t)
        )
        sidecar_path(path).write_text(json.dumps(meta, allow_nan=False) if _finite(meta) else "{}")
        assert read_everything(path) == 300
        clock = [0.0]
        src = ReplaySource(str(path), speed=10.0, clock=lambda: clock[0])
        src.start()
        got = 0
        for _ in range(200):
            b = src.read_batch(0.0)
            got += len(b)
            assert all(isinstance(m, str) for m in b.messages)
            clock[0] += 0.05
        src.stop()
        assert got == 300


def _finite(v) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, list):
        return all(_finite(x) for x in v)
    if isinstance(v, dict):
        return all(_finite(x) for x in v.values())
    return True


def one_line(path: Path, *extra: str) -> str:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--batch", str(path), *extra],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_time_that_never_advances_is_one_line_not_a_traceback(tmp_path):
    """Found by the fuzz: every stamp equal left Δt = 0 rows (a traceback in --batch)."""
    path = tmp_path / "same.csv"
    path.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n" + "5,0,0,9.8\n" * 3)
    assert one_line(path) == (
        f"imu-tui: {path}:2: time does not advance: 3 rows from here all have t = 5 s; "
        "give --rate HZ"
    )
    log = tmp_path / "same.txt"  # a raw log whose device time never moves
    log.write_text("0 0 0 0 0 0 0\n" * 4)
    assert "time does not advance" in one_line(log)


def test_huge_counts_are_one_line_without_runtime_warnings(tmp_path):
    """Found by the fuzz: |a| of 1e200 cells overflowed with a multi-line RuntimeWarning."""
    path = tmp_path / "big.txt"
    path.write_text("".join(f"{k * 10} 1e200 1e200 1e200\n" for k in range(300)))
    assert "median |a| = inf" in one_line(path)
