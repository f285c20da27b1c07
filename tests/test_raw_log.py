"""Raw serial logs (the lines as a board printed them) read like recordings:
every line format, from the emulator's own line formatting of a seeded
simulator run, compared with the equivalent CSV; garbage counted, not fatal;
the command line's one-line errors; the real pololu log (skipped when absent)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imu_tui.errors import DataError
from imu_tui.io.emulator import AHRS_BANNER, FORMAT_PROFILE, LineFormatter
from imu_tui.io.parsers import LineParser, parse_line
from imu_tui.io.profiles import get_profile
from imu_tui.io.table import open_table
from imu_tui.simulation import SensorModel, Simulator

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
POLOLU = DATA / "pololu-minimu9v5-raw" / "data_polulu.txt"
RATE = 100.0
FORMATS = ("lsm6", "lsm303", "ahrs", "csv", "plotter")


def sim_chunk(fmt: str, n: int, seed: int = 3):
    profile = FORMAT_PROFILE.get(fmt, "si")
    sim = Simulator("bench", RATE, seed, sensor=SensorModel(profile=profile))
    return sim.next(n)


def device_lines(fmt: str, chunk) -> list[bytes]:
    """CRLF lines as the board of ``fmt`` prints them (plotter: label:value pairs)."""
    if fmt == "plotter":
        a, w = chunk.accel_mps2, chunk.gyro_radps
        return [
            b"ax:%.6f,ay:%.6f,az:%.6f,gx:%.6f,gy:%.6f,gz:%.6f\r\n" % (*a[i], *w[i])
            for i in range(len(chunk))
        ]
    lines = LineFormatter(fmt, RATE, seed=1).lines(chunk)
    return ([AHRS_BANNER] if fmt == "ahrs" else []) + lines


def equivalent_csv(fmt: str, lines: list[bytes], path: Path) -> tuple[Path, str | None]:
    """The CSV a recorder would have written from the same lines: t_s = k / RATE, the
    printed values as ``*_raw`` columns (or SI columns for plain numbers / plotter).
    Returns (path, the --sensor it needs)."""
    parsed = [parse_line(line.rstrip(b"\r\n")) for line in lines]
    parsed = [p for p in parsed if p.kind == "data"]
    n = len(parsed)
    t = [repr(k / RATE) for k in range(n)]
    fmt_cells = "%.6f" if fmt in ("csv", "plotter") else "%d"
    if fmt in ("csv", "plotter"):
        names, sensor = ["ax_mps2", "ay_mps2", "az_mps2", "gx_radps", "gy_radps", "gz_radps"], None
    else:
        names, sensor = ["ax_raw", "ay_raw", "az_raw", "gx_raw", "gy_raw", "gz_raw"], None
        sensor = FORMAT_PROFILE[fmt]
    has_gyro = parsed[0].gyro is not None
    rows = []
    for k, p in enumerate(parsed):
        cells = [fmt_cells % v for v in p.accel]
        if has_gyro:
            cells += [fmt_cells % v for v in p.gyro]
        rows.append(",".join([t[k], *cells]))
    header = ",".join(["t_s", *names[: 6 if has_gyro else 3]])
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path, sensor


def cli(*args: str) -> subprocess.CompletedProcess:
    """``imu-tui`` as a user runs it (a subprocess)."""
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *args], capture_output=True, text=True, timeout=120
    )


# -- the reader ------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("chunk_rows", [7, 65536])
def test_each_line_format_reads_like_the_equivalent_csv(tmp_path, fmt, chunk_rows):
    lines = device_lines(fmt, sim_chunk(fmt, 500))
    log = tmp_path / "log.txt"
    log.write_bytes(b"".join(lines))
    csv, sensor = equivalent_csv(fmt, lines, tmp_path / "rec.csv")
    reader = open_table(log, rate_hz=RATE, chunk_rows=chunk_rows)
    got = reader.read_all()
    want = open_table(csv, sensor=sensor).read_all()
    assert reader.columns["format"] == fmt and reader.columns["raw_log"] is True
    assert len(got) == 500 and reader.rows == 500
    np.testing.assert_array_equal(got.t_s, want.t_s)
    np.testing.assert_array_equal(got.accel_mps2, want.accel_mps2)
    np.testing.assert_array_equal(got.gyro_radps, want.gyro_radps)  # NaN for lsm303
    banner = 1 if fmt == "ahrs" else 0
    np.testing.assert_array_equal(got.lines, np.arange(1, 501) + banner)
    if fmt == "ahrs":  # the banner is a device message, reported with its line
        assert reader.warnings == [
            f"{log}:1: 1 device message(s) skipped (first: {AHRS_BANNER.decode().strip()!r})"
        ]
    else:
        assert reader.warnings == []
    if fmt in ("lsm6", "lsm303", "ahrs"):
        prof = get_profile(FORMAT_PROFILE[fmt])
        assert reader.sensor == prof and reader.columns["accel"] == "raw"
        np.testing.assert_array_equal(got.accel_raw, want.accel_raw)


def test_chunks_are_bounded_and_continue_each_other(tmp_path):
    lines = device_lines("lsm6", sim_chunk("lsm6", 1000))
    log = tmp_path / "log.txt"
    log.write_bytes(b"".join(lines))
    chunks = list(open_table(log, rate_hz=RATE, chunk_rows=64))
    assert len(chunks) > 10 and max(len(c) for c in chunks) <= 2 * 64
    t = np.concatenate([c.t_s for c in chunks])
    np.testing.assert_array_equal(t, np.arange(1000) / RATE)
    assert [c.first_line for c in chunks] == [int(c.lines[0]) for c in chunks]


def garbage_between(lines: list[bytes], fmt: str, seed: int = 0) -> tuple[list[bytes], list[int]]:
    """Insert 20 bad lines (random bytes with NUL/0xFF, cut lines, text of another
    format) and device messages; returns (lines, 1-based file lines of the bad ones)."""
    rng = np.random.default_rng(seed)
    out = list(lines)
    spots = sorted(rng.choice(np.arange(5, len(lines)), 25, replace=False), reverse=True)
    for j, i in enumerate(spots):
        kind = j % 5
        if kind == 0:
            junk = bytes(rng.integers(0, 256, 30, dtype=np.uint8)).replace(b"\n", b"")
            bad = junk + b"\x00\xff\r\n"
        elif kind == 1:  # a cut line (plotter: a label without its value)
            cut = lines[i][: len(lines[i]) // 2] if fmt != "plotter" else b"ax:0.1,ay"
            bad = cut + b"\r\n"
        elif kind == 2:
            bad = b"!ANG:1.0,2.0\r\n" if fmt != "ahrs" else b"A: 1 2 3    G: 4 5 6\r\n"
        elif kind == 3:
            bad = b"x" * 5000 + b"\r\n"  # longer than the framer takes
        else:
            bad = b"Failed to detect and initialize IMU!\r\n"  # a device message
        if kind < 3:  # (the test's own check) a line the stream's parser rejects
            parser = LineParser(fmt)
            parser.parse(lines[-1].rstrip(b"\r\n"))
            assert parser.parse(bad.rstrip(b"\r\n")).kind == "error", bad
        out.insert(i, bad)
    bad_lines = [k + 1 for k, line in enumerate(out) if line not in lines and b"Failed" not in line]
    return out, bad_lines


@pytest.mark.parametrize("fmt", FORMATS)
def test_garbage_between_lines_is_counted_not_fatal(tmp_path, fmt):
    clean = device_lines(fmt, sim_chunk(fmt, 400))
    dirty, bad_lines = garbage_between(clean, fmt)
    (tmp_path / "clean.txt").write_bytes(b"".join(clean))
    (tmp_path / "dirty.txt").write_bytes(b"".join(dirty))
    want = open_table(tmp_path / "clean.txt", rate_hz=RATE).read_all()
    reader = open_table(tmp_path / "dirty.txt", rate_hz=RATE, chunk_rows=50)
    got = reader.read_all()
    np.testing.assert_array_equal(got.accel_mps2, want.accel_mps2)  # nothing lost
    np.testing.assert_array_equal(got.t_s, want.t_s)  # bad lines take no time slot
    assert reader.malformed == 20 and len(bad_lines) == 20
    assert reader.messages == 5 + (1 if fmt == "ahrs" else 0)
    bad = [w for w in reader.warnings if "malformed" in w]
    assert bad == [bad[0]] and bad[0].startswith(f"{tmp_path / 'dirty.txt'}:{bad_lines[0]}: 20 ")


def test_plain_numbers_with_a_time_column_seconds_or_milliseconds(tmp_path):
    rng = np.random.default_rng(5)
    a = rng.normal(0, 1, (50, 3))
    t_ms = np.cumsum(rng.integers(8, 13, 50))  # millis() with jitter
    ms = "".join(f"{t_ms[k]},{a[k, 0]:.5f},{a[k, 1]:.5f},{a[k, 2]:.5f}\n" for k in range(50))
    s = "".join(
        f"{t_ms[k] / 1000:.3f}\t{a[k, 0]:.5f}\t{a[k, 1]:.5f}\t{a[k, 2]:.5f}\n" for k in range(50)
    )
    for name, text, unit in (("ms.txt", ms, "t_ms"), ("s.txt", s, "t_s")):
        path = tmp_path / name
        path.write_text(text)
        reader = open_table(path)
        data = reader.read_all()
        assert reader.columns["time"] == unit and reader.columns["accel"] == "mps2"
        np.testing.assert_allclose(data.t_s, t_ms / 1000.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(data.accel_mps2, np.round(a, 5), rtol=0, atol=1e-12)
        # an explicit --rate wins over the lines' own time column, with a warning
        reader = open_table(path, rate_hz=200.0)
        np.testing.assert_allclose(reader.read_all().t_s, np.arange(50) / 200.0, rtol=0, atol=0)
        assert reader.columns["time"] is None
        assert any("--rate 200 Hz used" in w for w in reader.warnings)


def test_a_line_whose_time_does_not_increase_is_malformed(tmp_path):
    text = "10,0,0,9.8\n20,0,0,9.8\n15,0,0,9.8\n30,0,0,9.8\n"
    path = tmp_path / "log.txt"
    path.write_text(text)
    reader = open_table(path)
    data = reader.read_all()
    np.testing.assert_array_equal(data.t_s, [0.01, 0.02, 0.03])
    assert data.lines.tolist() == [1, 2, 4] and reader.malformed == 1
    assert reader.warnings[0].startswith(f"{path}:3: 1 malformed line(s) skipped (first: time")


def test_raw_log_errors(tmp_path):
    only_messages = tmp_path / "boot.txt"
    only_messages.write_bytes(AHRS_BANNER + b"Failed to detect and initialize IMU!\r\n")
    with pytest.raises(DataError, match="no data line"):
        open_table(only_messages, rate_hz=RATE)
    lsm6 = tmp_path / "lsm6.txt"
    lsm6.write_bytes(b"".join(device_lines("lsm6", sim_chunk("lsm6", 5))))
    with pytest.raises(DataError) as info:
        open_table(lsm6)
    assert (
        str(info.value)
        == f"{lsm6}: raw serial log of lsm6 lines without a time column: give --rate HZ"
    )
    l3g = tmp_path / "l3g.txt"
    l3g.write_bytes(b"".join(LineFormatter("l3g", RATE).lines(sim_chunk("l3g", 5))))
    with pytest.raises(DataError, match="no acceleration"):
        open_table(l3g, rate_hz=RATE)
    five = tmp_path / "five.txt"
    five.write_text("1 2 3 4 5\n" * 3)
    with pytest.raises(DataError, match="no line fits a device line format"):
        open_table(five, rate_hz=RATE).read_all()


# -- the command line ------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["lsm6", "ahrs", "csv"])
def test_batch_on_a_log_prints_what_batch_on_the_csv_prints(tmp_path, fmt):
    lines = device_lines(fmt, sim_chunk(fmt, 1500))
    log = tmp_path / "log.txt"
    log.write_bytes(b"".join(lines))
    csv, sensor = equivalent_csv(fmt, lines, tmp_path / "rec.csv")
    common = ["--filter", "kf,afkf1", "--json"]
    a = cli("--batch", str(log), "--rate", "100", "--out", str(tmp_path / "a.csv"), *common)
    extra = ["--sensor", sensor] if sensor else []
    b = cli("--batch", str(csv), *extra, "--out", str(tmp_path / "b.csv"), *common)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    sa, sb = json.loads(a.stdout), json.loads(b.stdout)
    assert sa["samples"] == sb["samples"] == 1500
    assert sa["results"] == sb["results"]


def test_batch_on_a_garbled_log_warns_and_exits_0(tmp_path):
    dirty, bad_lines = garbage_between(device_lines("lsm6", sim_chunk("lsm6", 600)), "lsm6")
    log = tmp_path / "log.txt"
    log.write_bytes(b"".join(dirty))
    proc = cli("--batch", str(log), "--rate", "100", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["samples"] == 600
    first = f"{log}:{bad_lines[0]}: 20 malformed line(s) skipped"
    assert any(w.startswith(first) for w in summary["warnings"]), summary["warnings"]


def test_batch_on_a_log_without_data_exits_1_naming_the_file(tmp_path):
    log = tmp_path / "log.txt"
    log.write_bytes(AHRS_BANNER + b"Failed to detect and initialize IMU!\r\n" + b"\xff\xfe\x00\r\n")
    out = tmp_path / "est.csv"
    proc = cli("--batch", str(log), "--rate", "100", "--out", str(out))
    assert proc.returncode == 1
    assert proc.stderr.strip() == (
        f"imu-tui: {log}: no data line in a raw serial log (3 lines: 2 device message(s), "
        "1 malformed: 1 × non-UTF-8 bytes)"
    )
    assert not out.exists()


# -- the real log ----------------------------------------------------------------


@pytest.fixture
def pololu() -> Path:
    if not POLOLU.exists():
        pytest.skip(f"{POLOLU} not present (third-party data lives outside the project)")
    return POLOLU


def test_real_pololu_log_reads_with_rate_and_sensor(pololu):
    ref = np.loadtxt(pololu)  # 11 columns: acc, gyr, mag (counts), t_accgyr_ms, t_mag_ms
    profile = "minimu9v5:accel=2g,gyro=125dps"  # the log's own scale factors (SOURCE.md)
    reader = open_table(pololu, rate_hz=143.0, sensor=profile, chunk_rows=500)
    data = reader.read_all()
    assert len(data) == 3653 and reader.columns["format"] == "csv"
    np.testing.assert_array_equal(data.accel_raw, ref[:, 0:3])
    np.testing.assert_array_equal(data.gyro_raw, ref[:, 3:6])
    prof = get_profile(profile)
    np.testing.assert_array_equal(data.accel_mps2, prof.accel_to_si(ref[:, 0:3]))
    np.testing.assert_array_equal(data.t_s, np.arange(3653) / 143.0)
    assert np.linalg.norm(data.accel_mps2[:100].mean(axis=0)) == pytest.approx(9.81, abs=0.1)
    assert any("columns 10-11 ignored" in w for w in reader.warnings)


def test_real_pololu_log_on_the_command_line(pololu, tmp_path):
    proc = cli("--batch", str(pololu), "--rate", "143", "--sensor", "minimu9v5", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["samples"] == 3653
    proc = cli("--batch", str(pololu), "--rate", "143")  # counts taken for m/s^2: refused
    assert proc.returncode == 1
    assert proc.stderr.startswith(f"imu-tui: {pololu}:1: integers with median |a| = ")
    assert "give --sensor PROFILE" in proc.stderr


def test_emulator_corruption_every_line_is_accounted_for(tmp_path):
    from imu_tui.io.emulator import corrupt

    clean = device_lines("lsm6", sim_chunk("lsm6", 2000))
    dirty, hit = corrupt(clean, 0.05, np.random.default_rng(11))
    log = tmp_path / "log.txt"
    log.write_bytes(b"".join(dirty))
    reader = open_table(log, rate_hz=RATE, chunk_rows=256)
    data = reader.read_all()
    non_blank = sum(1 for line in dirty if line[:-1].removesuffix(b"\r"))
    assert 50 < hit < 150
    assert len(data) + reader.malformed + reader.messages == non_blank
    assert len(data) >= 2000 - hit and reader.malformed > hit // 2
    # every line the corruption left alone is delivered, with its own file line
    kept = [k for k in range(2000) if dirty[k] == clean[k]]
    want = open_table(_write(tmp_path / "clean.txt", clean), rate_hz=RATE).read_all()
    rows = {int(line): i for i, line in enumerate(data.lines)}
    got = np.array([data.accel_raw[rows[k + 1]] for k in kept])
    np.testing.assert_array_equal(got, want.accel_raw[kept])


def _write(path: Path, lines: list[bytes]) -> Path:
    path.write_bytes(b"".join(lines))
    return path


def test_gzip_log_reads_the_same(tmp_path):
    import gzip

    lines = device_lines("lsm6", sim_chunk("lsm6", 300))
    plain = open_table(_write(tmp_path / "log.txt", lines), rate_hz=RATE).read_all()
    gz = tmp_path / "log.txt.gz"
    gz.write_bytes(gzip.compress(b"".join(lines)))
    data = open_table(gz, rate_hz=RATE).read_all()
    np.testing.assert_array_equal(data.accel_mps2, plain.accel_mps2)
    np.testing.assert_array_equal(data.t_s, plain.t_s)


def test_a_capture_starting_inside_a_line_does_not_set_the_format(tmp_path):
    # `cat /dev/ttyACM0` started in the middle of an lsm6 line: its tail is 3 numbers,
    # which alone would read as a plain-number (csv) line
    lines = device_lines("lsm6", sim_chunk("lsm6", 100))
    cut = lines[0][lines[0].index(b"G:") + 2 :]
    assert parse_line(cut.rstrip(b"\r\n")).fmt == "csv"
    reader = open_table(_write(tmp_path / "log.txt", [cut, *lines[1:]]), rate_hz=RATE)
    data = reader.read_all()
    assert reader.columns["format"] == "lsm6" and len(data) == 99 and reader.malformed == 1
    assert data.lines[0] == 2 and reader.warnings[0].startswith(f"{tmp_path / 'log.txt'}:1: 1 ")


def test_tui_replay_source_replays_a_raw_log(tmp_path):
    """The TUI's replay reads a raw log like a recording (through open_table)."""
    import time

    from imu_tui.tui.sources import ReplaySource

    dirty, _ = garbage_between(device_lines("lsm6", sim_chunk("lsm6", 600)), "lsm6")
    log = _write(tmp_path / "log.txt", dirty)
    want = open_table(log, rate_hz=RATE).read_all()
    src = ReplaySource(str(log), speed=200.0, rate_hz=RATE)
    src.start()
    got, deadline = [], time.monotonic() + 30.0
    while src.stats.state == "streaming" and time.monotonic() < deadline:
        batch = src.read_batch(timeout=0.05)
        if len(batch.t_s):
            got.append(batch)
    assert src.stats.state == "finished", src.stats.last_error
    np.testing.assert_array_equal(np.concatenate([b.accel_mps2 for b in got]), want.accel_mps2)
    np.testing.assert_array_equal(np.concatenate([b.accel_raw for b in got]), want.accel_raw)
    assert any("20 malformed" in w for w in src.warnings)
