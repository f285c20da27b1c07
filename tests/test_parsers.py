"""Device line parsers: every format of interfaces.md, messages, errors, the real log."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.io.framing import LineFramer
from imu_tui.io.parsers import DEFAULT_PROFILE, LineParser, parse_line
from imu_tui.io.profiles import get_profile

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
POLOLU_LOG = DATA / "pololu-minimu9v5-raw" / "data_polulu.txt"


def test_lsm6_sketch_line():
    line = b"A: %6d %6d %6d    G: %6d %6d %6d" % (-123, 456, 16393, 12, -3, 32767)
    p = parse_line(line)
    assert (p.kind, p.fmt) == ("data", "lsm6")
    assert p.accel == (-123, 456, 16393) and p.gyro == (12, -3, 32767)


def test_lsm303_sketch_line_has_mag_no_gyro():
    line = b"A: %6d %6d %6d    M: %6d %6d %6d" % (-160, 240, 16368, -300, 200, -500)
    p = parse_line(line)
    assert (p.kind, p.fmt) == ("data", "lsm303")
    assert p.accel == (-160, 240, 16368) and p.mag == (-300, 200, -500) and p.gyro is None


def test_l3g_sketch_line_gyro_only():
    p = parse_line(b"G X: 188 Y: -10 Z: -47")
    assert (p.kind, p.fmt, p.gyro, p.accel) == ("data", "l3g", (188, -10, -47), None)


def test_ahrs_with_and_without_analogs():
    p = parse_line(b"!ANG:1.23,-4.50,180.00,AN:10,-20,30,4,-5,256,101.00,-2.50,300.00")
    assert (p.kind, p.fmt) == ("data", "ahrs")
    assert p.angles_deg == (1.23, -4.5, 180.0)
    assert p.gyro == (10, -20, 30) and p.accel == (4, -5, 256)
    assert p.mag == (101.0, -2.5, 300.0)
    six = parse_line(b"!ANG:0.00,0.00,0.00,AN:1,2,3,4,5,6")
    assert six.accel == (4, 5, 6) and six.mag is None
    angles = parse_line(b"!ANG:-179.99,0.50,3.00")
    assert angles.kind == "data" and angles.accel is None and angles.angles_deg[0] == -179.99
    assert parse_line(b"!ANG:1,2,3,AN:1,2,3,4").kind == "error"


@pytest.mark.parametrize(
    ("line", "time", "accel", "gyro"),
    [
        (b"0.1,-0.2,9.81", None, (0.1, -0.2, 9.81), None),
        (b"12.5\t0.1\t-0.2\t9.81", 12.5, (0.1, -0.2, 9.81), None),
        (b"1 2 3 4 5 6", None, (1, 2, 3), (4, 5, 6)),
        (b"0.01; 1e-3; 2; 3; -4; 5; 6", 0.01, (1e-3, 2, 3), (-4, 5, 6)),
        (b"  7 , 8 , 9 , 1 , 2 , 3 , 4 , 5 , 6 , 7  ", 7, (8, 9, 1), (2, 3, 4)),
    ],
)
def test_plain_numbers(line, time, accel, gyro):
    p = parse_line(line)
    assert (p.kind, p.fmt, p.time, p.accel, p.gyro) == ("data", "csv", time, accel, gyro)


def test_plotter_pairs_with_partial_axes():
    p = parse_line(b"ax:0.1,ay:-0.2,az:9.8\tgyroX:0.5 gyro_z: -1")
    assert (p.kind, p.fmt) == ("data", "plotter")
    assert p.accel == (0.1, -0.2, 9.8)
    assert p.gyro[0] == 0.5 and np.isnan(p.gyro[1]) and p.gyro[2] == -1
    assert parse_line(b"temperature:25.5").kind == "message"


@pytest.mark.parametrize(
    "line",
    [
        b"Failed to detect and initialize IMU!",
        b"Failed to autodetect gyro type!",
        b"Pololu MinIMU-9 + Arduino AHRS",
        b"SETUP COMPLETE",
    ],
)
def test_banners_and_failures_are_messages(line):
    p = parse_line(line)
    assert p.kind == "message" and p.text == line.decode()


@pytest.mark.parametrize(
    ("line", "what"),
    [
        (b"A:    12    34", "malformed lsm6"),
        (b"\x00\x00\x001", "NUL"),
        (b"\xff\xfeA: 1", "non-UTF-8"),
        (b"1,2", "malformed csv"),
        (b"!ANG:1.0,2.0", "malformed ahrs"),
        (b"#%&/=", "unrecognised"),
        (b"q7#k(", "unrecognised"),
        (b"\x1b[2J", "control"),
    ],
)
def test_errors_say_what(line, what):
    p = parse_line(line)
    assert p.kind == "error" and what in p.text


def test_stream_locks_to_first_format_and_csv_column_count():
    parser = LineParser()
    assert parser.parse(b"Failed to detect and initialize IMU!").kind == "message"
    assert parser.fmt is None
    assert parser.parse(b"A:      1      2      3    G:      4      5      6").kind == "data"
    assert parser.fmt == "lsm6" and parser.default_profile == "minimu9v5"
    other = parser.parse(b"1,2,3")
    assert other.kind == "error" and "csv line in a lsm6 stream" in other.text
    csv = LineParser()
    assert csv.parse(b"1,2,3,4,5,6").kind == "data"
    cut = csv.parse(b"1,2,3")  # a line cut short by a dropped byte
    assert cut.kind == "error" and "3 numbers where the stream has 6" in cut.text
    assert csv.counts == {"data": 1, "message": 0, "error": 1}


def test_default_profiles_exist():
    assert DEFAULT_PROFILE["lsm303"] == "minimu9v2" and DEFAULT_PROFILE["ahrs"] == "minimu9-ahrs"
    for name in DEFAULT_PROFILE.values():
        get_profile(name)
    with pytest.raises(ValueError, match="fmt must be one of"):
        LineParser("nmea")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=120))
def test_garbage_never_raises(data):
    parser = LineParser()
    for line in LineFramer(64).feed(data + b"\n"):
        p = parser.parse(line)
        assert p.kind in ("data", "message", "error")
        if p.kind == "data":
            assert p.accel is not None or p.gyro is not None or p.angles_deg is not None


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(-32768, 32767), min_size=6, max_size=6),
    st.sampled_from(["lsm6", "lsm303"]),
)
def test_sketch_printf_round_trip(values, fmt):
    sep = "G" if fmt == "lsm6" else "M"
    line = ("A: %6d %6d %6d    " + sep + ": %6d %6d %6d") % tuple(values)
    p = LineParser().parse(line.encode())
    assert p.fmt == fmt
    assert p.accel == tuple(values[:3])
    assert (p.gyro if fmt == "lsm6" else p.mag) == tuple(values[3:])


@pytest.mark.skipif(not POLOLU_LOG.exists(), reason=f"shared data absent: {POLOLU_LOG}")
def test_real_minimu9v5_log_gives_one_g_at_rest():
    framer, parser = LineFramer(), LineParser()
    lines = framer.feed(POLOLU_LOG.read_bytes() + b"\n")
    parsed = [parser.parse(line) for line in lines]
    assert len(parsed) == 3653  # SOURCE.md: 3 653 rows
    assert all(p.kind == "data" for p in parsed) and parser.fmt == "csv"
    accel = np.array([p.accel for p in parsed])
    gyro = np.array([p.gyro for p in parsed])
    assert accel[0].tolist() == [16445, -75, 1491]
    # the log's own scale factors (scikit-kinematics): 0.061 mg/LSB, 4.375 mdps/LSB
    profile = get_profile("minimu9v5:accel=2g,gyro=125dps")
    rest = profile.accel_to_si(accel[:100])  # first 0.7 s: board at rest, x up
    g = np.linalg.norm(rest.mean(axis=0))
    assert g == pytest.approx(9.81, abs=0.1)
    assert np.abs(profile.gyro_to_si(gyro[:100]).mean(axis=0)).max() < 0.1  # rad/s at rest
    whole = np.linalg.norm(profile.accel_to_si(accel), axis=1)
    assert np.median(whole) == pytest.approx(9.81, rel=0.05)  # hand rotations, still ~1 g


def test_a_cut_first_csv_line_gives_way_to_the_stream_layout():
    parser = LineParser()
    assert parser.parse(b"9.81,0.001,0.002,0.003").kind == "data"  # read as t, a
    second = parser.parse(b"1.00,0.1,-0.2,9.81,0.001,0.002,0.003")
    assert second.kind == "data" and second.gyro == (0.001, 0.002, 0.003)
    assert parser.relocked == (4, 7) and parser.n_values == 7
    assert parser.parse(b"9.81,0.001,0.002,0.003").kind == "error"  # only once, at the start
    # a second line with fewer numbers, or two lines run together, is an error
    parser = LineParser()
    parser.parse(b"1.00,0.1,-0.2,9.81,0.001,0.002,0.003")
    assert parser.parse(b"0.1,-0.2,9.81").kind == "error" and parser.relocked is None
    parser = LineParser()
    parser.parse(b"0.1,-0.2,9.81,0.001,0.002,0.003")
    merged = b"0.1,-0.2,9.81,0.001,0.002,0.0030.1,-0.2,9.81,0.001,0.002,0.003"
    assert parser.parse(merged).kind == "error" and parser.relocked is None
