"""Other tools' CSV headers: spellings, units from the header or the data,
``--columns`` / ``--units`` / ``--time-unit``, ISO 8601 time, EuRoC files."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.errors import DataError, UsageError
from imu_tui.io.columns import map_columns, recognise
from imu_tui.io.profiles import STANDARD_GRAVITY, get_profile
from imu_tui.io.table import TableReader, open_table

DEG = math.pi / 180.0
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "name, what, axis, unit",
    [
        ("Time (s)", "time", 0, "s"),
        ("timestamp", "time", 0, None),
        ("#timestamp [ns]", "time", 0, "ns"),
        ("Time since start in ms", "time", 0, "ms"),
        ("timestamp_us", "time", 0, "us"),
        ("millis", "time", 0, "ms"),
        ("AccX", "accel", 0, None),
        ("acc_y", "accel", 1, None),
        ("Accelerometer X (g)", "accel", 0, "g"),
        ("ACCELEROMETER Z (m/s²)", "accel", 2, "m/s^2"),
        ("a_RS_S_x [m s^-2]", "accel", 0, "m/s^2"),
        ("accel_z_mg", "accel", 2, "mg"),
        ("AccY [counts]", "accel", 1, "counts"),
        ("Gyroscope X (deg/s)", "gyro", 0, "deg/s"),
        ("gyr_x", "gyro", 0, None),
        ("w_RS_S_z [rad s^-1]", "gyro", 2, "rad/s"),
        ("GyroY (°/s)", "gyro", 1, "deg/s"),
        ("gyro_z_mdps", "gyro", 2, "mdeg/s"),
        ("MagX", "mag", 0, None),
        ("temp", "temp", 0, None),
        ("Temperature (C)", "temp", 0, None),
        ("date", "date", 0, None),
    ],
)
def test_recognised_spellings(name, what, axis, unit):
    r = recognise(name)
    assert r is not None and (r.what, r.axis, r.unit) == (what, axis, unit)


@pytest.mark.parametrize("name", ["speed", "deltaVelX", "notes", "", "state", "qw"])
def test_other_names_are_not_recognised(name):
    assert recognise(name) is None


_PREFIXES = {"accel": ["acc", "Acc", "accel", "Accelerometer", "a"], "gyro": ["gyr", "Gyro", "w"]}
_UNITS = {
    "accel": [("g", "g"), ("m/s^2", "m/s^2"), ("mg", "mg")],
    "gyro": [("deg/s", "deg/s"), ("rad/s", "rad/s"), ("dps", "deg/s")],
}


@st.composite
def spelled(draw, what: str):
    prefix = draw(st.sampled_from(_PREFIXES[what]))
    sep = draw(st.sampled_from(["", "_", " "]))
    upper = draw(st.booleans())
    written, unit = draw(st.sampled_from(_UNITS[what]))
    style = draw(st.sampled_from(["({})", "[{}]", " ({})"]))
    names = [f"{prefix}{sep}{a.upper() if upper else a}{style.format(written)}" for a in "xyz"]
    return names, unit


@settings(max_examples=150, deadline=None)
@given(
    accel=spelled("accel"),
    gyro=spelled("gyro"),
    junk=st.lists(st.sampled_from(["notes", "speed", "qw", "state"]), max_size=3),
    order=st.randoms(use_true_random=False),
)
def test_hypothesis_any_spelling_and_order_maps_to_the_right_columns(accel, gyro, junk, order):
    (a_names, a_unit), (g_names, g_unit) = accel, gyro
    header = ["Time (ms)", *a_names, *g_names, *junk]
    order.shuffle(header)
    m = map_columns(header)
    assert m.units == {"time": "ms", "accel": a_unit, "gyro": g_unit} and m.unknown == []
    for c in m.cols:
        want = {"time": ["Time (ms)"], "accel": a_names, "gyro": g_names}[c.kind]
        assert header[c.index] == want[c.axis]
    assert [c.kind for c in m.cols] == ["time"] + ["accel"] * 3 + ["gyro"] * 3


def foot_imu_text(n: int, header: bool, seed: int = 1) -> tuple[str, np.ndarray, np.ndarray]:
    """A foot-IMU maker's CSV: 204.8 Hz with 1 ms jitter on a 2.5 ms clock (so some
    stamps repeat), columns t, gyro (deg/s), acc (g). Returns (text, true t (s), rows)."""
    rng = np.random.default_rng(seed)
    t_true = np.maximum.accumulate(np.arange(n) / 204.8 + rng.normal(0, 0.001, n))
    t_true -= t_true[0]
    t = np.round(np.floor(t_true / 0.0025) * 0.0025, 4)
    gyro = rng.normal(0, 20, (n, 3))
    acc = rng.normal(0, 0.05, (n, 3)) + [0, 0, 1]
    rows = np.column_stack([t, gyro, acc])
    head = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),"
    head += "Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n"
    body = "".join(",".join(f"{v:.6g}" for v in r) + "\n" for r in rows)
    return (head if header else "") + body, t_true, rows


def test_foot_imu_header_quantised_clock_is_read_with_repeats_counted(tmp_path):
    text, _, _ = foot_imu_text(2000, header=True)
    r = open_table(write(tmp_path / "foot.csv", text))
    rows = np.loadtxt(tmp_path / "foot.csv", delimiter=",", skiprows=1)  # as written
    d = r.read_all()
    assert r.mapping_note == (
        "t=Time (s) [s], ax..az=Accelerometer X..Z (g) [g], gx..gz=Gyroscope X..Z (deg/s) [deg/s]"
    )
    np.testing.assert_allclose(d.accel_mps2, rows[:, 4:7] * STANDARD_GRAVITY, rtol=1e-12)
    np.testing.assert_allclose(d.gyro_radps, rows[:, 1:4] * DEG, rtol=1e-12)
    assert np.all(np.diff(d.t_s) > 0)
    stamps = rows[:, 0]
    repeats = int(np.sum(np.diff(stamps) == 0))
    assert repeats > 0 and r.time_stats["repeats"] == repeats
    assert any(f"{repeats} repeated time stamp(s)" in w for w in r.warnings)
    # the distinct stamps are kept as written; the rate comes out right
    first_of_run = np.concatenate([[True], np.diff(stamps) > 0])
    np.testing.assert_array_equal(d.t_s[first_of_run], stamps[first_of_run])
    assert (len(d) - 1) / (d.t_s[-1] - d.t_s[0]) == pytest.approx(204.8, rel=2e-3)


def test_foot_imu_without_header_needs_and_takes_columns(tmp_path):
    text, _, _ = foot_imu_text(500, header=False)
    path = write(tmp_path / "foot.csv", text)
    rows = np.loadtxt(path, delimiter=",")
    cols = "t=1,gx=2,gy=3,gz=4,ax=5,ay=6,az=7"
    r = open_table(path, columns=cols, units="accel=g,gyro=deg/s", time_unit="s")
    d = r.read_all()
    assert len(d) == 500 and d.lines[0] == 1  # the first line is data
    np.testing.assert_allclose(d.accel_mps2, rows[:, 4:7] * STANDARD_GRAVITY, rtol=1e-5)
    np.testing.assert_allclose(d.gyro_radps, rows[:, 1:4] * DEG, rtol=1e-5)
    assert d.t_s[0] == 0 and np.all(np.diff(d.t_s) > 0)
    assert r.mapping_note.startswith("t=1 [s], ax..az=5..7 [g], gx..gz=2..4 [deg/s]")


def test_headerless_raw_log_time_is_seconds_when_any_voting_line_has_a_decimal(tmp_path):
    text, _, _ = foot_imu_text(300, header=False)
    r = open_table(write(tmp_path / "foot.txt", text.replace(",", " ")))
    d = r.read_all()
    assert text.startswith("0,") and r.columns["time"] == "t_s"
    assert d.t_s[-1] == pytest.approx(299 / 204.8, abs=0.003)


def test_euroc_imu0_data_reads_as_is(tmp_path):
    rng = np.random.default_rng(7)
    n = 400
    t_ns = 1403636579758555392 + np.arange(n) * 5_000_000
    w = rng.normal(0, 0.1, (n, 3))
    a = rng.normal(0, 0.1, (n, 3)) + [9.8, 0, 0]
    head = "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    head += "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n"
    body = "".join(
        f"{t_ns[k]}," + ",".join(repr(float(v)) for v in [*w[k], *a[k]]) + "\n" for k in range(n)
    )
    r = open_table(write(tmp_path / "data.csv", head + body))
    d = r.read_all()
    assert r.columns == {
        "time": "#timestamp [ns]",
        "accel": "mps2",
        "gyro": "radps",
        "truth": False,
    }
    np.testing.assert_array_equal(d.gyro_radps, w)
    np.testing.assert_array_equal(d.accel_mps2, a)
    # epoch-like stamps are taken relative to the first (float64 keeps 256 ns there)
    np.testing.assert_allclose(d.t_s, np.arange(n) * 0.005, rtol=0, atol=1e-6)


def test_unknown_layout_lists_the_columns_and_the_columns_form(tmp_path):
    path = write(tmp_path / "a.csv", "when,foo,bar,baz\n1,2,3,4\n")
    with pytest.raises(DataError) as info:
        open_table(path, rate_hz=100)
    msg = str(info.value)
    assert msg.startswith(f"{path}:1: no acceleration column")
    assert "found when, foo, bar, baz" in msg and "--columns t=NAME,ax=NAME" in msg
    r = open_table(path, columns="t=when,ax=foo,ay=bar,az=baz", units="accel=m/s2")
    assert r.read_all().accel_mps2.tolist() == [[2, 3, 4]]
    path = write(tmp_path / "b.csv", "foo,AccX,AccY,AccZ\n1,0,0,9.8\n")
    with pytest.raises(DataError, match=r"no time column .*--rate HZ or --columns t=NAME"):
        open_table(path)


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"columns": "t=nope,ax=AccX"}, "--columns: no column 'nope'; found"),
        ({"columns": "q=AccX"}, "--columns: unknown key 'q'"),
        ({"columns": "t"}, "--columns: 't' is not key=value"),
        ({"columns": "ax=9"}, "--columns: column 9 is beyond the 4 columns"),
        ({"units": "accel=furlongs"}, "--units: accel=furlongs is not a unit of accel"),
        ({"units": "speed=g"}, "--units: unknown key 'speed'"),
        ({"time_unit": "weeks"}, "time=weeks is not a unit of time"),
    ],
)
def test_bad_column_options_are_usage_errors(tmp_path, kw, words):
    path = write(tmp_path / "a.csv", "Time,AccX,AccY,AccZ\n0,0,0,9.8\n")
    with pytest.raises(UsageError, match=words):
        open_table(path, **kw)


def test_units_options_override_and_complete_the_header(tmp_path):
    path = write(tmp_path / "a.csv", "timestamp,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n")
    path.write_text(path.read_text() + "0,0,0,1,1,0,0\n10,0,0,1,1,0,0\n")
    r = open_table(path, units="accel=g,gyro=rad/s", time_unit="ms")
    d = r.read_all()
    assert d.t_s.tolist() == [0, 0.01] and d.accel_mps2[0, 2] == STANDARD_GRAVITY
    assert d.gyro_radps[0, 0] == 1.0 and r.columns["gyro"] == "radps"
    path2 = write(tmp_path / "b.csv", "t_s,ax_g\n0,1\n1,1\n")  # a recording's own names too
    assert open_table(path2, units="accel=m/s^2").read_all().accel_mps2[0, 0] == 1.0


@pytest.mark.parametrize(
    "az, unit, scale",
    [("1.0", "g", STANDARD_GRAVITY), ("9.81", "m/s^2", 1.0)],
)
def test_a_unitless_acceleration_is_settled_from_its_magnitude(tmp_path, az, unit, scale):
    path = write(tmp_path / "a.csv", f"Time,AccX,AccY,AccZ\n0,0,0,{az}\n0.01,0,0,{az}\n")
    r = open_table(path)
    assert r.mapping.units["accel"] == unit and f"accel unit {unit}: median |a|" in r.mapping_note
    assert r.read_all().accel_mps2[0, 2] == pytest.approx(float(az) * scale)


def test_unitless_counts_need_a_sensor_profile(tmp_path):
    path = write(tmp_path / "a.csv", "time,AccX,AccY,AccZ,GyroX,GyroY,GyroZ\n")
    path.write_text(path.read_text() + "0,120,-40,16500,131,0,-262\n0.01,110,-30,16390,0,0,0\n")
    with pytest.raises(DataError, match=r"reads like raw counts \(median \|a\| = 1.6\d+e\+04\)"):
        open_table(path)
    d = open_table(path, sensor="mpu6050").read_all()
    prof = get_profile("mpu6050")
    np.testing.assert_allclose(d.accel_mps2[0], prof.accel_to_si(np.array([120, -40, 16500])))
    np.testing.assert_allclose(d.gyro_radps[0], [DEG, 0, -2 * DEG])


def test_counts_out_of_range_and_a_wrong_shift_warn(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,ax_raw,ay_raw,az_raw\n0,0,0,16384\n0.01,0,0,16400\n")
    r = open_table(
        path, sensor="minimu9v2"
    )  # left-aligned 12-bit: 16384 >> 4 = 1024 counts of 1 mg
    r.read_all()
    assert r.warnings == []
    shifted = write(tmp_path / "b.csv", "t_s,ax_raw,ay_raw,az_raw\n0,0,0,1000\n0.01,0,0,1010\n")
    r = open_table(shifted, sensor="minimu9v2")  # 1 mg/LSB counts shifted again: 1/16 g
    r.read_all()
    assert any("median |a| = 0.0625 g with profile minimu9v2" in w for w in r.warnings)
    assert open_table(shifted, sensor="lsm303").read_all().accel_mps2[0, 2] == pytest.approx(
        STANDARD_GRAVITY
    )
    r = open_table(path, sensor="lsm303")  # already shifted: 16384 mg is out of range
    r.read_all()
    assert any("2 accelerometer count(s) outside -2048..2047" in w for w in r.warnings)
    assert any("median |a| = 16.4 g" in w for w in r.warnings)


def test_iso_8601_time_column(tmp_path):
    text = "datetime,AccX (g),AccY (g),AccZ (g)\n"
    text += "2024-05-01T12:00:00.000Z,0,0,1\n2024-05-01T12:00:00.010Z,0,0,1\n"
    text += "2024-05-01T12:00:00.020Z,0,0,1\n"
    r = open_table(write(tmp_path / "a.csv", text))
    np.testing.assert_allclose(r.read_all().t_s, [0, 0.01, 0.02], atol=1e-6)
    assert r.mapping_note.startswith("t=datetime [ISO 8601]")
    bad = write(tmp_path / "b.csv", "date,AccX (g),AccY (g),AccZ (g)\nyesterday,0,0,1\n")
    with pytest.raises(DataError, match="neither a number nor ISO 8601"):
        open_table(bad)


def test_clock_time_column_and_a_gyro_unit_assumed(tmp_path):
    text = "time,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n"
    text += "".join(f"12:00:{k / 100:06.3f},0,0,1,0.5,0,0\n" for k in range(20))
    r = open_table(write(tmp_path / "a.csv", text))
    d = r.read_all()
    np.testing.assert_allclose(d.t_s, np.arange(20) / 100, atol=1e-9)
    assert d.gyro_radps[0, 0] == pytest.approx(0.5 * DEG)
    assert any("gyro unit of gyr_x is not in the header: read as deg/s" in w for w in r.warnings)


# -- the real files (outside the project) -------------------------------------------


def real(rel: str) -> Path:
    path = DATA / rel
    if not path.exists():
        pytest.skip(f"{path} not present (third-party data lives outside the project)")
    return path


def test_real_android_accel_reads_with_its_header_units():
    path = real("android-car-gps-speed/accel.2020-10-15-21.csv")
    r = open_table(path)
    d = r.read_all()
    assert r.mapping_note.startswith("t=Time since start in ms [ms], ax..az=ACCELEROMETER X..Z")
    assert len(d) > 5000 and np.median(np.linalg.norm(d.accel_mps2, axis=1)) == pytest.approx(
        9.8, abs=0.3
    )


def test_real_ferraris_counts_are_refused_without_a_profile():
    path = real("imucal-ferraris/annotated_session.csv")
    with pytest.raises(DataError, match=r"acc_x .* reads like raw counts \(median \|a\| = 20"):
        open_table(path, rate_hz=204.8)
    r = open_table(real("imucal-ferraris/example_ferraris_session.csv"), rate_hz=102.4)
    assert r.mapping.units == {"accel": "m/s^2", "gyro": "deg/s"}


def logger_file(path: Path, n: int = 300) -> Path:
    """A data logger's LSM303 CSV: a preamble with a rate line, date and clock-time
    columns, counts at 1 mg/LSB (already shifted), CRLF, NUL padding at the end."""
    rng = np.random.default_rng(4)
    a = np.round(rng.normal(0, 20, (n, 3))).astype(int) + [0, 0, 1000]
    text = "LOGGER v2.1 SN 00123\r\nFs,50\r\nstart 2024-01-01\r\n"
    text += "date,time,ax,ay,az,mx,my,mz\r\n"
    text += "".join(
        f"2024-01-01,12:00:{k * 0.02:06.3f},{a[k, 0]},{a[k, 1]},{a[k, 2]},1,2,3\r\n"
        for k in range(n)
    )
    path.write_bytes(text.encode() + b"\x00" * 4096)
    return path


def test_logger_file_with_preamble_clock_times_and_nul_padding(tmp_path):
    path = logger_file(tmp_path / "LOG00001.CSV")
    r = open_table(path, sensor="lsm303")
    d = r.read_all()
    assert len(d) == 300 and d.lines[0] == 5
    np.testing.assert_allclose(d.t_s, np.arange(300) * 0.02, atol=1e-6)
    assert np.median(np.linalg.norm(d.accel_mps2, axis=1)) == pytest.approx(9.81, rel=0.01)
    assert r.mapping_note == (
        "t=time [ISO 8601], ax..az=ax..z [counts] (accel unit counts: median |a| = 998.7)"
    )
    assert any("3 line(s) before the header skipped" in w for w in r.warnings)
    assert any("1 line(s) of NUL bytes only skipped" in w for w in r.warnings)
    with pytest.raises(DataError, match="reads like raw counts"):
        open_table(path)  # counts without a profile are refused, not read as m/s^2


def test_a_preamble_rate_line_gives_the_rate_of_a_table_without_time(tmp_path):
    path = write(tmp_path / "a.csv", "Fs,100\nAccX (g),AccY (g),AccZ (g)\n0,0,1\n0,0,1\n0,0,1\n")
    r = open_table(path)
    np.testing.assert_allclose(r.read_all().t_s, [0, 0.01, 0.02])
    assert any("rate 100 Hz from the file's own rate line" in w for w in r.warnings)


def test_command_line_takes_columns_units_and_time_unit(tmp_path):
    from imu_tui.batch import table_options
    from imu_tui.cli import build_parser

    args = build_parser().parse_args(
        ["--batch", "f.csv", "--columns", "t=1,ax=2", "--units", "accel=g", "--time-unit", "ms"]
    )
    assert table_options(args) == {
        "rate_hz": None,
        "sensor": None,
        "columns": "t=1,ax=2",
        "units": "accel=g",
        "time_unit": "ms",
    }


def test_headerless_t_gyro_acc_log_read_in_the_wrong_order_warns(tmp_path):
    text, _, _ = foot_imu_text(300, header=False)
    r = open_table(write(tmp_path / "foot.txt", text.replace(",", " ")))
    r.read_all()  # t, a, g assumed: the gyro (deg/s) is read as m/s^2
    (w,) = [w for w in r.warnings if "not about 1 g" in w]
    assert "--columns t=..,ax=.." in w and "--units accel=g" in w
    ok = open_table(write(tmp_path / "acc.txt", "0 0 0 9.8\n0.01 0 0 9.81\n"))
    ok.read_all()
    assert ok.warnings == []


def cli(*args: str) -> subprocess.CompletedProcess:
    """``imu-tui`` as a user runs it (a subprocess)."""
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *args], capture_output=True, text=True, timeout=120
    )


def test_batch_command_line_on_other_tools_files(tmp_path):
    text, _, _ = foot_imu_text(3000, header=True)
    path = write(tmp_path / "foot.csv", text)
    proc = cli("--batch", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["samples"] == 3000 and summary["rate_hz"] == pytest.approx(204.8, rel=2e-3)
    assert any("repeated time stamp(s)" in w for w in summary["warnings"])
    bad = write(tmp_path / "b.csv", "when,foo,bar\n1,2,3\n")
    proc = cli("--batch", str(bad), "--rate", "100")
    assert proc.returncode == 1 and "found when, foo, bar" in proc.stderr
    assert "--columns t=NAME" in proc.stderr


# -- review 2: headers that were read as device lines, --columns checks ------------------

FERRARIS = "imucal-ferraris/example_ferraris_session.csv"
GAITMAP = "gaitmap-foot-imu-mocap/imu_sample.csv"
POLOLU_LOG = "pololu-minimu9v5-raw/data_polulu.txt"


def same_data(a, b) -> None:
    """Two readers' data are the same samples (accel, gyro, time)."""
    da, db = a.read_all(), b.read_all()
    assert len(da) == len(db) > 0
    np.testing.assert_array_equal(da.accel_mps2, db.accel_mps2)
    np.testing.assert_array_equal(da.gyro_radps, db.gyro_radps)
    np.testing.assert_array_equal(da.t_s, db.t_s)


def batch_json(*args: str) -> dict:
    proc = cli("--batch", *args, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_pandas_index_header_with_an_empty_first_cell_is_a_header(tmp_path):
    # pandas' to_csv writes ",gyr_x,…" for its index: was read by position as a raw
    # log, the gyro as the accelerometer (median |a| 0.71 m/s^2), exit 0
    src = real(FERRARIS)
    lines = src.read_text().splitlines(keepends=True)
    assert lines[0].startswith("n_samples,gyr_x")
    path = tmp_path / "fer_pd.csv"
    path.write_text("," + lines[0].split(",", 1)[1] + "".join(lines[1:]))
    r = open_table(path, rate_hz=102.4)
    assert isinstance(r, TableReader) and r.mapping.labels["accel"] == ["acc_x", "acc_y", "acc_z"]
    same_data(r, open_table(src, rate_hz=102.4))
    ours, theirs = batch_json(str(path), "--rate", "102.4"), batch_json(str(src), "--rate", "102.4")
    assert ours["results"] == theirs["results"] and ours["samples"] == theirs["samples"]
    assert not any("device message" in w for w in ours["warnings"])
    proc = cli("--batch", str(path))  # no rate: the index is named as such
    assert proc.returncode == 1
    assert "its first column (unnamed: an index) counts samples" in proc.stderr


def test_synthetic_index_column_before_gyro_acc_mag_is_not_read_by_position(tmp_path):
    rng = np.random.default_rng(7)
    n = 400
    acc = rng.normal(0, 0.05, (n, 3)) + [0.0, 0.0, 9.81]
    gyr = rng.normal(0, 2.0, (n, 3))  # deg/s
    mag = rng.normal(30, 1, (n, 3))
    rows = np.column_stack([np.arange(n), gyr, acc, mag])
    head = ",gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
    path = write(
        tmp_path / "pd13.csv", head + "".join(",".join(map(repr, r)) + "\n" for r in rows.tolist())
    )
    d = open_table(path, rate_hz=100.0).read_all()
    np.testing.assert_allclose(d.accel_mps2, acc, rtol=1e-15)
    np.testing.assert_allclose(d.gyro_radps, gyr * DEG, rtol=1e-12)
    assert np.median(np.linalg.norm(d.accel_mps2, axis=1)) == pytest.approx(9.81, abs=0.01)


def test_two_row_header_without_level_names_reads_as_the_named_one(tmp_path):
    src = real(GAITMAP)
    lines = src.read_text().splitlines(keepends=True)
    assert lines[0].startswith("sensor,") and lines[1].startswith("axis,")
    path = tmp_path / "g_noname.csv"
    path.write_text("".join("," + s.split(",", 1)[1] for s in lines[:2]) + "".join(lines[2:]))
    r = open_table(path, rate_hz=204.8)
    assert "under left_sensor (two-row header)" in r.mapping_note
    same_data(r, open_table(src, rate_hz=204.8))
    rest = r.read_all().accel_mps2[:200]  # standing still before the walk
    assert np.median(np.linalg.norm(rest, axis=1)) == pytest.approx(9.8, abs=0.1)
    with pytest.raises(DataError, match="no time column") as info:  # not "no header row"
        open_table(path)
    assert "left_sensor/acc_x, right_sensor/acc_x" in str(info.value)


def test_mocap_positions_are_an_error_listing_the_columns_in_a_folder_batch(tmp_path):
    folder = real(GAITMAP).parent
    proc = cli("--batch", str(folder), "--rate", "204.8", "--json")
    assert proc.returncode == 1  # one file failed
    rows = {Path(j["file"]).name: j for j in map(json.loads, proc.stdout.splitlines())}
    assert rows["imu_sample.csv"]["samples"] == 7928
    err = rows["mocap_sample.csv"]["error"]
    assert err.startswith(f"{folder / 'mocap_sample.csv'}:1: no acceleration column")
    assert "found (unnamed), L_TOE/x, L_TOE/y, L_TOE/z, R_TOE/x" in err
    assert "samples" not in rows["mocap_sample.csv"]


def latin1_ferraris(tmp_path: Path) -> Path:
    src = real(FERRARIS)
    head = "n_samples,gyr_x (°/s),gyr_y (°/s),gyr_z (°/s),acc_x (m/s²),acc_y (m/s²),acc_z (m/s²)\n"
    body = src.read_bytes().split(b"\n", 1)[1]
    path = tmp_path / "fer_l1.csv"
    path.write_bytes(head.encode("latin-1") + body)
    return path


def test_a_cp1252_header_is_read_with_a_note_not_skipped_as_garbled(tmp_path):
    path = latin1_ferraris(tmp_path)
    with pytest.raises(UnicodeDecodeError):
        path.read_bytes().split(b"\n")[0].decode("utf-8")
    r = open_table(path, rate_hz=102.4)
    assert isinstance(r, TableReader)
    assert r.mapping.units == {"accel": "m/s^2", "gyro": "deg/s"}  # from the header's units
    assert r.mapping.labels["gyro"][0] == "gyr_x (°/s)"
    same_data(r, open_table(real(FERRARIS), rate_hz=102.4))
    assert any("not UTF-8: read as Windows-1252" in w for w in r.warnings)
    # the UTF-8 spelling of the same header gives the same numbers, without the note
    utf8 = tmp_path / "fer_u8.csv"
    utf8.write_bytes(path.read_bytes().decode("latin-1").encode("utf-8"))
    u = open_table(utf8, rate_hz=102.4)
    same_data(u, r)
    assert not any("Windows-1252" in w for w in u.warnings)


def test_calibrate_on_a_pandas_header_matches_the_original(tmp_path):
    src = real(FERRARIS)
    lines = src.read_text().splitlines(keepends=True)
    pd = tmp_path / "fer_pd.csv"
    pd.write_text("," + lines[0].split(",", 1)[1] + "".join(lines[1:]))
    outs = []
    for i, path in enumerate((src, pd, latin1_ferraris(tmp_path))):
        out = tmp_path / f"cal{i}.json"
        proc = cli(
            "--calibrate", str(path), "--rate", "102.4", "--gravity", "9.81", "--out", str(out)
        )
        assert proc.returncode == 0, proc.stderr
        cal = json.loads(out.read_text())
        outs.append({k: cal[k] for k in ("accel", "gyro") if k in cal})
    assert outs[0] and outs[1] == outs[0] and outs[2] == outs[0]


def test_a_garbled_first_line_still_starts_a_raw_log(tmp_path):
    # a wrong baud rate at boot: high bytes, a comma, no letters: not a cp1252 header
    log = b"\xf8\xe0\x80\xfe,\x9c\xff\xa7\n" + b"A: 10 20 16400  G: 1 2 3\n" * 60
    path = tmp_path / "boot.txt"
    path.write_bytes(log)
    r = open_table(path, rate_hz=100.0)
    assert not isinstance(r, TableReader) and r.fmt == "lsm6"
    assert len(r.read_all()) == 60


def test_comment_lines_before_a_headerless_table_are_skipped(tmp_path):
    rng = np.random.default_rng(3)
    acc = rng.normal(0, 0.02, (500, 3)) + [0.0, 0.0, 9.81]
    body = "".join(f"{x!r},{y!r},{z!r}\n" for x, y, z in acc.tolist())
    plain = write(tmp_path / "plain.csv", body)
    cmt = write(tmp_path / "cmt2.csv", "# logged by foo\n# rate 100 Hz\n" + body)
    cols = {"ax": "1", "ay": "2", "az": "3"}
    r = open_table(cmt, rate_hz=100.0, columns=cols)
    d = r.read_all()
    np.testing.assert_array_equal(d.accel_mps2, acc)
    assert d.lines[0] == 3  # file lines still count the comments
    same_data(r, open_table(plain, rate_hz=100.0, columns=cols))
    # the comment's rate line gives the rate
    r = open_table(cmt, columns=cols)
    np.testing.assert_allclose(r.read_all().t_s, np.arange(500) / 100.0)
    assert any("rate 100 Hz from the file's own rate line" in w for w in r.warnings)
    a = batch_json(str(cmt), "--rate", "100", "--columns", "ax=1,ay=2,az=3")
    b = batch_json(str(plain), "--rate", "100", "--columns", "ax=1,ay=2,az=3")
    assert a["results"] == b["results"] and a["samples"] == 500


def test_a_hash_line_with_one_name_per_column_stays_the_header(tmp_path):
    path = write(tmp_path / "h.csv", "# t,x,y,z\n0,0,0,9.81\n0.01,0,0,9.8\n0.02,0,0,9.82\n")
    r = open_table(path, columns={"t": "1", "ax": "2", "ay": "3", "az": "4"})
    d = r.read_all()
    np.testing.assert_allclose(d.t_s, [0, 0.01, 0.02])
    np.testing.assert_allclose(d.accel_mps2[:, 2], [9.81, 9.8, 9.82])


def test_allantools_ocxo_file_names_the_first_data_line_not_a_comment(tmp_path):
    path = real("allantools-ocxo-stable32-reference/ocxo_frequency.txt")
    proc = cli("--allan", str(path), "--rate", "1")
    assert proc.returncode == 1
    assert proc.stderr.startswith(f"imu-tui: {path}:4: no header row (the first line is numbers)")
    assert "# AW2015" not in proc.stderr


def test_two_row_header_the_unnamed_quantity_follows_the_named_group(tmp_path):
    src = real(GAITMAP)
    raw = np.loadtxt(src, delimiter=",", skiprows=2)  # n, then (left, right) per axis
    right_acc, right_gyr = raw[:, [2, 4, 6]], raw[:, [8, 10, 12]]
    acc = {f"a{a}": f"right_sensor/acc_{a}" for a in "xyz"}
    gyr = {f"g{a}": f"right_sensor/gyr_{a}" for a in "xyz"}
    notes = (
        "the gyro follows the accelerometer's group",
        "the accelerometer follows the gyro's group",
    )
    for named, note in zip((acc, gyr), notes, strict=True):
        r = open_table(src, rate_hz=204.8, columns=named)
        d = r.read_all()
        np.testing.assert_array_equal(d.accel_mps2, right_acc)
        np.testing.assert_allclose(d.gyro_radps, right_gyr * DEG, rtol=1e-15)
        assert f"under right_sensor (two-row header; {note} right_sensor)" in r.mapping_note
    base = ["--rate", "204.8", "--model", "ins", "--filter", "kf"]
    three = batch_json(str(src), *base, "--columns", ",".join(f"{k}={v}" for k, v in acc.items()))
    six = {**acc, **gyr}
    all6 = batch_json(str(src), *base, "--columns", ",".join(f"{k}={v}" for k, v in six.items()))
    closure = three["model"]["ins"]["kf"]["loop_closure_m"]
    assert closure == all6["model"]["ins"]["kf"]["loop_closure_m"] and closure < 2.0  # not 101 m
    assert three["results"] == all6["results"]


@pytest.mark.parametrize(
    "columns, words",
    [
        ("ax=acc_x,ay=acc_y,az=acc_z", "--columns ax=acc_x: 2 columns are named 'acc_x' "
         "(left_sensor, right_sensor): write GROUP/NAME, e.g. ax=right_sensor/acc_x"),
        ("ax=right_sensor/acc_x,ay=left_sensor/acc_y,az=right_sensor/acc_z",
         "--columns: the accelerometer is under right_sensor, left_sensor: name the gyro too"),
        ("ax=right_sensor/acc_x,ay=right_sensor/acc_y,az=right_sensor/acc_q",
         "--columns az=right_sensor/acc_q: 0 columns are 'acc_q' under 'right_sensor'"),
    ],
)  # fmt: skip
def test_ambiguous_or_mixed_two_row_columns_are_usage_errors(columns, words):
    src = real(GAITMAP)
    proc = cli("--batch", str(src), "--rate", "204.8", "--columns", columns)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"imu-tui: error: {words}" + proc.stderr.split(words)[1].rstrip("\n")
    ]
    with pytest.raises(UsageError, match=words.split(":")[0]):
        open_table(src, rate_hz=204.8, columns=columns)


def test_a_repeated_name_in_a_one_row_header_asks_for_a_position(tmp_path):
    path = write(tmp_path / "d.csv", "t,X,X,Y,Z\n0,1,0,0,9.8\n0.01,1,0,0,9.8\n")
    with pytest.raises(UsageError, match=r"2 columns are named 'X' \(columns 2, 3\): give its "
                       r"position, e.g. ax=3"):  # fmt: skip
        open_table(path, columns={"ax": "X", "ay": "Y", "az": "Z"})
    d = open_table(path, columns={"ax": "3", "ay": "Y", "az": "Z"}).read_all()
    np.testing.assert_allclose(d.accel_mps2[0], [0, 0, 9.8])


@pytest.mark.parametrize(
    "args, words",
    [
        (["--columns", "t=1,ax=2,ay=2,az=2"],
         "--columns: column 2 (ax_mps2) is used for ax, ay, az: each needs a column of its own"),
        (["--columns", "ax=2,ax=3,ay=3,az=4"], "--columns: ax given twice (ax=2, ax=3)"),
        (["--units", "time=ms,time=s"], "--units: time given twice (time=ms, time=s)"),
        (["--units", "time=ms", "--time-unit", "us"],
         "--time-unit us conflicts with --units time=ms: give one"),
        (["--columns", "ax=ax_mps2,ay=ay_mps2,az=az_mps2,gx=ax_mps2,gy=ay_mps2,gz=az_mps2"],
         "--columns: column 2 (ax_mps2) is used for ax, gx: each needs a column of its own"),
        (["--columns", "t=t_s,ax=t_s,ay=ay_mps2,az=az_mps2"],
         "--columns: column 1 (t_s) is used for t, ax: each needs a column of its own"),
    ],
)  # fmt: skip
def test_column_options_that_contradict_themselves_are_usage_errors(tmp_path, args, words):
    rows = "".join(f"{k / 100},0.1,-0.2,9.81\n" for k in range(50))
    path = write(tmp_path / "c4.csv", "t_s,ax_mps2,ay_mps2,az_mps2\n" + rows)
    proc = cli("--batch", str(path), *args)
    assert proc.returncode == 2
    assert proc.stderr == f"imu-tui: error: {words}\n"
    ok = cli("--batch", str(path), "--units", "time=ms", "--time-unit", "ms", "--json")
    assert ok.returncode == 0, ok.stderr  # the same unit twice is no conflict


def test_pololu_log_times_come_from_its_own_millisecond_column():
    path = real(POLOLU_LOG)
    ref = np.loadtxt(path)
    profile = "minimu9v5:accel=2g,gyro=125dps"
    r = open_table(path, sensor=profile)  # no --rate: column 10 is the time
    d = r.read_all()
    assert r.columns["time"] == "t_ms" and r.mapping_note.startswith("csv lines: t=col 10 [t_ms]")
    assert any("pololu-sensors layout" in w and "column 10" in w for w in r.warnings)
    np.testing.assert_array_equal(d.accel_raw, ref[:, 0:3])
    assert d.t_s[-1] - d.t_s[0] == pytest.approx((ref[-1, 9] - ref[0, 9]) / 1000.0, abs=0.01)
    named = open_table(
        path, sensor=profile, columns={"t": "10", "ax": "1", "ay": "2", "az": "3",
                                       "gx": "4", "gy": "5", "gz": "6"})  # fmt: skip
    np.testing.assert_allclose(d.t_s, named.read_all().t_s, atol=1e-9)
    s = batch_json(str(path), "--sensor", "minimu9v5")
    assert s["samples"] == 3653 and s["duration_s"] == pytest.approx(24.415, abs=1e-3)
    assert s["rate_hz"] == pytest.approx(149.6, abs=0.1)  # not the 143 Hz a --rate assumes


def test_eleven_numbers_without_stamps_suggest_naming_the_time_column(tmp_path):
    rng = np.random.default_rng(5)
    v = rng.normal(0, 1, (100, 11))
    v[:, 2] += 9.8
    path = write(tmp_path / "n11.txt", "".join(" ".join(f"{x:.4f}" for x in r) + "\n" for r in v))
    with pytest.raises(DataError, match=r"need --rate HZ .*--columns t=N,ax=1,ay=2,az=3,gx=4,"
                       r"gy=5,gz=6 \(the pololu-sensors layout: t=10\)"):  # fmt: skip
        open_table(path)
    r = open_table(path, rate_hz=100.0)
    assert any("columns 10-11 ignored (time from --rate)" in w for w in r.warnings)


def test_a_banner_with_an_empty_cell_in_the_middle_still_starts_a_raw_log(tmp_path):
    path = write(tmp_path / "b.txt", "Init,,ok\n" + "A: 10 20 16400  G: 1 2 3\n" * 60)
    r = open_table(path, rate_hz=100.0)
    assert not isinstance(r, TableReader) and len(r.read_all()) == 60


def test_comment_lines_before_a_blank_separated_log_with_columns(tmp_path):
    src = real(POLOLU_LOG)
    path = tmp_path / "pc.txt"
    path.write_bytes(b"# pololu log\n# rate 143\n" + src.read_bytes())
    cols = "t=10,ax=1,ay=2,az=3,gx=4,gy=5,gz=6"
    sensor = "minimu9v5:accel=2g,gyro=125dps"
    r = open_table(path, columns=cols, sensor=sensor)
    assert r.header == [str(i) for i in range(1, 12)]
    same_data(r, open_table(src, columns=cols, sensor=sensor))
    assert r.read_all().lines[0] == 3
