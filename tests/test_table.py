"""The table reader: every accepted CSV variant, chunking, and every bad input
case (DataError ``file:line: what``), plus the command line's one-line errors."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from imu_tui.errors import DataError, UsageError
from imu_tui.io import fastparse
from imu_tui.io.profiles import STANDARD_GRAVITY, get_profile
from imu_tui.io.recording import RecordingWriter
from imu_tui.io.table import open_table
from imu_tui.simulation import simulate


def write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, str):
        text = text.encode()
    path.write_bytes(text)
    return path


def numbers_csv(rows: int, seed: int = 0) -> tuple[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(rows) * 0.01
    a = rng.normal(0, 1, (rows, 3))
    cells = [[repr(float(x)) for x in row] for row in a]  # shortest round-tripping text
    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"]
    lines += [f"{t[i]:.6f}," + ",".join(cells[i]) for i in range(rows)]
    return "\n".join(lines) + "\n", np.column_stack([np.round(t, 6), a])


def error_of(path: Path, **kw) -> str:
    with pytest.raises(DataError) as info:
        open_table(path, **kw).read_all()
    return str(info.value)


# -- accepted variants -----------------------------------------------------------


def test_reads_a_recording_exactly(tmp_path):
    text, ref = numbers_csv(500)
    r = open_table(write(tmp_path / "a.csv", text))
    data = r.read_all()
    np.testing.assert_array_equal(data.t_s, np.round(ref[:, 0], 6))
    np.testing.assert_array_equal(data.accel_mps2, ref[:, 1:])  # repr round-trips exactly
    assert np.isnan(data.gyro_radps).all() and data.vel_true_mps is None
    assert data.first_line == 2 and data.lines[-1] == 501
    assert r.columns["time"] == "t_s" and r.columns["accel"] == "mps2"
    assert r.rows == 500 and r.warnings == [] and r.meta == {}


@pytest.mark.parametrize("chunk_rows", [1, 7, 64, 100000])
def test_chunks_concatenate_to_the_whole_file(tmp_path, chunk_rows):
    text, ref = numbers_csv(300, seed=1)
    path = write(tmp_path / "a.csv", text)
    chunks = list(open_table(path, chunk_rows=chunk_rows))
    a = np.concatenate([c.accel_mps2 for c in chunks])
    np.testing.assert_array_equal(a, ref[:, 1:])
    firsts = [c.first_line for c in chunks]
    assert firsts[0] == 2
    assert all(b == a + len(c) for a, b, c in zip(firsts, firsts[1:], chunks, strict=False))
    if chunk_rows < 300:  # bounded: a chunk holds about chunk_rows rows
        assert len(chunks) > 1
        assert max(len(c) for c in chunks) <= 2 * chunk_rows + 1


def test_time_t_and_time_columns_and_ms(tmp_path):
    for name, scale in (("time", 1.0), ("t", 1.0), ("T", 1.0), ("t_ms", 1e-3)):
        path = write(tmp_path / "a.csv", f"{name},ax_mps2\n1,0.5\n3,0.25\n")
        data = open_table(path).read_all()
        np.testing.assert_allclose(data.t_s, np.array([1.0, 3.0]) * scale)


def test_rate_when_there_is_no_time_column(tmp_path):
    path = write(tmp_path / "a.csv", "ax_g,ay_g,az_g\n0,0,1\n0.5,0,1\n0,-0.5,1\n")
    with pytest.raises(DataError, match=r"a\.csv:1: no time column.*--rate"):
        open_table(path)
    data = open_table(path, rate_hz=50).read_all()
    np.testing.assert_allclose(data.t_s, [0.0, 0.02, 0.04])
    # *_g columns are multiplied by the standard gravity 9.80665
    np.testing.assert_array_equal(
        data.accel_mps2, np.array([[0, 0, 1], [0.5, 0, 1], [0, -0.5, 1]]) * STANDARD_GRAVITY
    )


def test_an_explicit_rate_wins_over_the_time_column_with_a_warning(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,ax_mps2\n0,1\n0.5,2\n")
    r = open_table(path, rate_hz=100)
    np.testing.assert_array_equal(r.read_all().t_s, [0, 0.01])
    assert any("--rate 100 Hz used, the time column t_s ignored" in w for w in r.warnings)
    assert r.columns["time"] is None and r.mapping_note.startswith("t=k/100 Hz")


def test_missing_axes_are_nan_and_unknown_columns_are_ignored(tmp_path):
    path = write(tmp_path / "a.csv", "label,t_s,ax_mps2,note\nfoo,0,1.5,bar baz\nqux,1,2.5,x\n")
    data = open_table(path).read_all()
    np.testing.assert_array_equal(data.accel_mps2[:, 0], [1.5, 2.5])
    assert np.isnan(data.accel_mps2[:, 1:]).all()


def test_raw_counts_need_a_sensor_profile(tmp_path):
    path = write(
        tmp_path / "a.csv",
        "t_s,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw\n"
        "0,100,-200,16393,10,0,-5\n0.01,0,0,16000,0,0,0\n",
    )
    msg = error_of(path)
    assert msg.startswith(f"{path}:1:") and "--sensor" in msg
    prof = get_profile("minimu9v5")
    data = open_table(path, sensor="minimu9v5").read_all()
    raw = np.array([[100, -200, 16393], [0, 0, 16000]], dtype=float)
    np.testing.assert_array_equal(data.accel_raw, raw)
    np.testing.assert_array_equal(data.accel_mps2, prof.accel_to_si(raw))
    np.testing.assert_array_equal(data.gyro_radps[0], prof.gyro_to_si(np.array([10, 0, -5.0])))
    with pytest.raises(UsageError, match="--sensor"):
        open_table(path, sensor="nosuch")
    # the sidecar's sensor is used when no --sensor is given
    (tmp_path / "a.csv.meta.json").write_text(json.dumps({"sensor": "minimu9v2"}))
    data = open_table(path).read_all()
    np.testing.assert_array_equal(data.accel_mps2, get_profile("minimu9v2").accel_to_si(raw))


def test_gzip_reads_the_same(tmp_path):
    text, ref = numbers_csv(2000, seed=2)
    plain = write(tmp_path / "a.csv", text)
    gz = tmp_path / "a.csv.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    a = open_table(plain, chunk_rows=100).read_all()
    b = open_table(gz, chunk_rows=100).read_all()
    np.testing.assert_array_equal(a.accel_mps2, b.accel_mps2)
    np.testing.assert_array_equal(a.lines, b.lines)
    (tmp_path / "a.csv.meta.json").write_text(json.dumps({"sensor": "si"}))
    assert open_table(gz).meta == {"sensor": "si"}  # a gzipped recording keeps its sidecar


def test_truncated_gzip_reads_what_is_there_with_a_warning(tmp_path):
    text, ref = numbers_csv(3000, seed=2)
    blob = gzip.compress(text.encode())
    gz = write(tmp_path / "a.csv.gz", blob[: len(blob) // 2])
    r = open_table(gz)
    data = r.read_all()
    assert 0 < len(data) < 3000
    np.testing.assert_array_equal(data.accel_mps2, ref[: len(data), 1:])
    assert r.warnings


def test_crlf_blank_lines_and_a_last_line_without_newline(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,ax_mps2\r\n0,1\r\n\r\n1,2\r\n2,3")
    r = open_table(path)
    data = r.read_all()
    np.testing.assert_array_equal(data.accel_mps2[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(data.lines, [2, 4, 5])
    # the last line is used, but said (it may be cut inside its last cell)
    assert r.warnings == [f"{path}:5: the last line has no newline (cut short?): used as it is"]


def test_truncated_last_line_is_dropped_with_a_warning(tmp_path):
    text, ref = numbers_csv(50)
    path = write(tmp_path / "a.csv", text + "0.500000,0.1,")
    r = open_table(path)
    data = r.read_all()
    np.testing.assert_array_equal(data.accel_mps2, ref[:, 1:])
    assert len(r.warnings) == 1 and f"{path}:52:" in r.warnings[0]


def test_truth_columns(tmp_path):
    path = write(
        tmp_path / "a.csv",
        "t_s,ax_mps2,vx_true_mps,vy_true_mps,ax_true_mps2\n0,1,0.5,0.25,1\n1,2,0.75,0,2\n",
    )
    data = open_table(path).read_all()
    np.testing.assert_array_equal(data.vel_true_mps[:, :2], [[0.5, 0.25], [0.75, 0]])
    assert np.isnan(data.vel_true_mps[:, 2]).all()
    np.testing.assert_array_equal(data.accel_true_mps2[:, 0], [1, 2])


def test_recording_round_trip_and_sidecar(tmp_path):
    rec = simulate("six-position", duration_s=30, rate_hz=50, seed=1)
    path = tmp_path / "r.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5", "port": "loop://"}, truth=True) as w:
        truth = np.hstack([rec.accel_true_mps2, rec.vel_true_mps])
        for lo in range(0, len(rec), 333):
            s = slice(lo, lo + 333)
            w.write(
                rec.t_s[s],
                rec.seq[s],
                rec.accel_raw[s],
                rec.gyro_raw[s],
                rec.accel_mps2[s],
                rec.gyro_radps[s],
                truth[s],
            )
    r = open_table(path, chunk_rows=200, extras=True)
    data = r.read_all()
    assert r.meta["port"] == "loop://" and r.meta["format_version"] == 1
    np.testing.assert_array_equal(data.seq, rec.seq)
    np.testing.assert_array_equal(data.accel_raw, rec.accel_raw)
    np.testing.assert_allclose(data.accel_mps2, rec.accel_mps2, rtol=1e-8)
    np.testing.assert_allclose(data.gyro_radps, rec.gyro_radps, rtol=1e-8)
    np.testing.assert_allclose(data.accel_true_mps2, rec.accel_true_mps2, rtol=1e-8)
    # the SI value read back maps to the same count
    prof = get_profile("minimu9v5")
    np.testing.assert_array_equal(np.rint(data.accel_mps2 / prof.accel_scale), rec.accel_raw)


# -- bad input ------------------------------------------------------------------


def test_missing_file(tmp_path):
    assert error_of(tmp_path / "nope.csv") == f"{tmp_path / 'nope.csv'}: no such file"


def test_directory(tmp_path):
    assert "directory" in error_of(tmp_path)


def test_empty_file(tmp_path):
    assert "empty file" in error_of(write(tmp_path / "a.csv", ""))
    assert "empty file" in error_of(write(tmp_path / "b.csv", "\n\n  \n"))


def test_header_only(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,ax_mps2,ay_mps2\n")
    assert error_of(path) == f"{path}:1: header only: no data rows"


def test_no_acceleration_column(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,speed\n0,1\n")
    msg = error_of(path)
    assert msg.startswith(f"{path}:1: no acceleration column")


def test_another_tools_header_is_not_taken_for_a_raw_log(tmp_path):
    path = write(tmp_path / "a.csv", "Time,AccX,AccY,AccZ\n0.01,0.1,0.2,9.8\n0.02,0.1,0.2,9.8\n")
    r = open_table(path)
    assert r.columns["accel"] == "mps2" and r.read_all().accel_mps2[0].tolist() == [0.1, 0.2, 9.8]
    path = write(tmp_path / "b.csv", "Time,Speed,Heading\n0.01,0.1,0.2\n0.02,0.1,0.2\n")
    assert error_of(path).startswith(f"{path}:1: no acceleration column")


def test_no_header(tmp_path):
    # plain numbers are a raw serial log (tests/test_raw_log.py): they need a rate
    path = write(tmp_path / "a.csv", "0,1,2\n1,2,3\n")
    msg = error_of(path)
    assert msg.startswith(f"{path}: no header row and no time column") and "--rate" in msg
    assert open_table(path, rate_hz=10).read_all().accel_mps2.tolist() == [[0, 1, 2], [1, 2, 3]]
    path = write(tmp_path / "b.csv", "0,1,2,3,4\n1,2,3,4,5\n")  # no device layout either
    assert error_of(path, rate_hz=10).startswith(f"{path}:1: no header row")


def test_text_cell_names_line_and_column(tmp_path):
    text, _ = numbers_csv(200)
    lines = text.splitlines()
    lines[150] = lines[150].split(",")[0] + ",0.1,oops,0.3"
    path = write(tmp_path / "a.csv", "\n".join(lines) + "\n")
    assert error_of(path, chunk_rows=64) == (f"{path}:151: not a number in column ay_mps2: 'oops'")


def test_empty_cell(tmp_path):
    # the time cell is required (an empty data cell is a missing value:
    # tests/test_missing_values.py)
    path = write(tmp_path / "a.csv", "t_s,ax_mps2,ay_mps2\n0,1,2\n,1,2\n")
    assert error_of(path) == f"{path}:3: empty cell in column t_s"


@pytest.mark.parametrize("bad", ["inf", "-inf"])
def test_nan_and_inf_cells(tmp_path, bad):
    path = write(tmp_path / "a.csv", f"t_s,ax_mps2\n0,1\n1,{bad}\n2,3\n")
    msg = error_of(path)
    assert msg.startswith(f"{path}:3: ax_mps2 is ") and "NaN and inf" in msg


def test_nan_time(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,ax_mps2\n0,1\nnan,1\n")
    assert error_of(path).startswith(f"{path}:3: t_s is nan")


def test_binary_file(tmp_path):
    rng = np.random.default_rng(0)
    path = write(tmp_path / "a.bin", rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    assert "binary data" in error_of(path)
    path = write(tmp_path / "b.csv", b"t_s,ax_mps2\n0,1\n1,\x00\x00\x13\n")
    assert error_of(path) == f"{path}:3: binary data (NUL bytes) in a CSV"
    path = write(tmp_path / "c.csv", b"t_s,ax_mps2\n0,1\n1,\xff\xfe\n")
    assert error_of(path) == f"{path}:3: binary data (not UTF-8 text)"


@pytest.mark.parametrize("row, cells", [("1,2,3", 3), ("1", 1)])
def test_ragged_row(tmp_path, row, cells):
    text, _ = numbers_csv(100)
    lines = text.splitlines()
    lines[40] = row  # file line 41
    path = write(tmp_path / "a.csv", "\n".join(lines) + "\n")
    assert error_of(path) == f"{path}:41: ragged row: {cells} cells, the header has 4"


def test_ragged_row_in_an_unused_column(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,ax_mps2,note\n0,1,a\n1,2,b,c\n")
    assert error_of(path) == f"{path}:3: ragged row: 4 cells, the header has 3"


@pytest.mark.parametrize("t_bad, what", [("0.005000", "goes backwards")])
def test_time_must_not_go_backwards(tmp_path, t_bad, what):
    text, _ = numbers_csv(100)
    lines = text.splitlines()
    cells = lines[3].split(",")  # file line 4, t = 0.02
    lines[3] = ",".join([t_bad, *cells[1:]])
    path = write(tmp_path / "a.csv", "\n".join(lines) + "\n")
    msg = error_of(path)
    assert msg.startswith(f"{path}:4: time {what}: t_s=")


def test_time_going_backwards_across_a_chunk_boundary(tmp_path):
    text, _ = numbers_csv(100)
    lines = text.splitlines()
    lines[60] = ",".join(["0.000001", *lines[60].split(",")[1:]])
    path = write(tmp_path / "a.csv", "\n".join(lines) + "\n")
    for chunk_rows in (1, 10, 59, 1000):
        assert error_of(path, chunk_rows=chunk_rows).startswith(f"{path}:61: time goes backwards")


def test_bad_parameters():
    with pytest.raises(ValueError, match="rate_hz"):
        open_table("x.csv", rate_hz=0)
    with pytest.raises(ValueError, match="chunk_rows"):
        open_table("x.csv", chunk_rows=0)


def test_speed_uses_loadtxt_on_blocks(tmp_path, monkeypatch):
    """Without the compiled block parser (no numba in the run), whole blocks go
    through numpy.loadtxt (no per-line Python)."""
    monkeypatch.setattr(fastparse, "kernel", lambda: None)
    text, ref = numbers_csv(5000)
    path = write(tmp_path / "a.csv", text)
    calls = []
    real = np.loadtxt

    def spy(*a, **kw):
        out = real(*a, **kw)
        calls.append(len(out))  # rows parsed by one call
        return out

    monkeypatch.setattr(np, "loadtxt", spy)
    data = open_table(path, chunk_rows=1000).read_all()
    np.testing.assert_array_equal(data.accel_mps2, ref[:, 1:])
    assert len(calls) >= 4 and min(calls[:-1]) > 500
    assert math.isclose(sum(calls), 5000)


def test_extras_are_off_by_default(tmp_path):
    path = write(tmp_path / "a.csv", "t_s,seq,ax_raw,ax_mps2,gx_raw,gx_radps\n0,0,5,0.5,1,0.1\n")
    plain = open_table(path).read_all()
    assert plain.seq is None and plain.accel_raw is None and plain.gyro_raw is None
    full = open_table(path, extras=True).read_all()
    assert full.seq.tolist() == [0] and full.accel_raw[0, 0] == 5 and full.gyro_raw[0, 0] == 1
    np.testing.assert_array_equal(full.accel_mps2, plain.accel_mps2)


def test_ragged_rows_that_balance_each_other_are_still_caught(tmp_path):
    # one row a cell short, another a cell long: the block's separator total is right
    path = write(tmp_path / "a.csv", "t_s,ax_mps2,ay_mps2\n0,1,2\n1,2\n2,3,4,5\n3,1,1\n")
    assert error_of(path) == f"{path}:3: ragged row: 2 cells, the header has 3"
    path = write(tmp_path / "b.csv", "t_s,ax_mps2,ay_mps2\n0,1,2\n1,2,3,4\n2,3\n3,1,1\n")
    assert error_of(path) == f"{path}:3: ragged row: 4 cells, the header has 3"


@pytest.mark.parametrize(
    "first, fmt",
    [("A:  16445    -75   1491    G:    296   -415   -340", "lsm6"), (" 16445 -75 1491", "csv")],
)
def test_raw_serial_logs_are_read_as_such(tmp_path, first, fmt):
    path = write(tmp_path / "log.txt", first + "\n" + first + "\n")
    reader = open_table(path, rate_hz=100.0, sensor="minimu9v5")
    assert reader.columns["raw_log"] and reader.columns["format"] == fmt
    assert len(reader.read_all()) == 2
    path = write(tmp_path / "ahrs.txt", "!ANG:1.0,2.0,3.0\n" * 2)
    assert error_of(path, rate_hz=100.0) == f"{path}: ahrs lines carry no acceleration to " + (
        "read (no ',AN:...' values)"
    )


def test_batch_on_a_bad_row_exits_1_and_writes_no_out_file(tmp_path):
    """The rows before the bad line reach the pipeline (and the estimates writer),
    but the run still fails as a whole: one stderr line, exit 1, no --out file."""
    import subprocess
    import sys

    text, _ = numbers_csv(3000)
    lines = text.splitlines()
    lines[2500] = lines[2500].split(",")[0] + ",0.1,oops,0.3"  # file line 2501
    path = write(tmp_path / "a.csv", "\n".join(lines) + "\n")
    out = tmp_path / "est.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--batch", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1
    assert proc.stderr == f"imu-tui: {path}:2501: not a number in column ay_mps2: 'oops'\n"
    assert not out.exists() and list(tmp_path.iterdir()) == [path]
