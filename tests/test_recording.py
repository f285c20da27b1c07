"""RecordingWriter: the contract's header and sidecar, exact round trips through
the table reader (hypothesis), atomic writing, and kill -9 survival."""

from __future__ import annotations

import datetime as dt
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from imu_tui.io.recording import RECORDING_COLUMNS, TRUTH_COLUMNS, RecordingWriter, sidecar_path
from imu_tui.io.table import open_table

CONTRACT_HEADER = (
    "t_s,seq,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw,"
    "ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps"
)


def rows(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.001, 0.02, n))
    seq = np.arange(n)
    a_raw = rng.integers(-32768, 32768, (n, 3))
    g_raw = rng.integers(-32768, 32768, (n, 3))
    return t, seq, a_raw, g_raw, rng.normal(0, 10, (n, 3)), rng.normal(0, 1, (n, 3))


def test_header_and_sidecar(tmp_path):
    path = tmp_path / "r.csv"
    meta = {"sensor": "minimu9v5", "port": "/dev/ttyACM0", "baud": 115200, "extra": 1}
    w = RecordingWriter(path, meta)
    assert sidecar_path(path).exists()  # written at once: a killed run still has it
    w.write(*rows(10))
    w.close()
    assert path.read_text().splitlines()[0] == CONTRACT_HEADER == ",".join(RECORDING_COLUMNS)
    side = json.loads((tmp_path / "r.csv.meta.json").read_text())
    for key in ("format_version", "tool_version", "sensor", "port", "baud", "start_utc"):
        assert side[key] is not None, key
    assert side["calibration"] is None and side["extra"] == 1 and side["samples"] == 10
    start = dt.datetime.fromisoformat(side["start_utc"])
    assert start.utcoffset() == dt.timedelta(0)
    assert abs((dt.datetime.now(dt.UTC) - start).total_seconds()) < 60


def test_truth_columns_and_integer_counts(tmp_path):
    path = tmp_path / "r.csv"
    t, seq, a_raw, g_raw, a, g = rows(5)
    with RecordingWriter(path, {}, truth=True, flush_interval_s=None) as w:
        w.write(t, seq, a_raw, g_raw, a, g, np.ones((5, 6)))
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(RECORDING_COLUMNS + TRUTH_COLUMNS)
    cells = lines[1].split(",")
    assert len(cells) == 20
    assert cells[2] == str(a_raw[0, 0]) and "." not in "".join(cells[1:8])
    assert cells[14:] == ["1"] * 6


finite = st.floats(-1e4, 1e4, allow_nan=False, width=64)  # the reader's physical limits
rates = st.floats(-1e3, 1e3, allow_nan=False, width=64)  # rad/s


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 60),
    a=hnp.arrays(np.float64, (60, 3), elements=finite),
    g=hnp.arrays(np.float64, (60, 3), elements=rates),
    raw=hnp.arrays(np.int64, (60, 6), elements=st.integers(-(2**31), 2**31 - 1)),
    steps=hnp.arrays(np.float64, 60, elements=st.floats(1e-6, 10.0)),
    truth=hnp.arrays(np.float64, (60, 6), elements=finite),
)
def test_round_trip_through_the_reader(tmp_path_factory, n, a, g, raw, steps, truth):
    path = tmp_path_factory.mktemp("rt") / "r.csv"
    t = np.round(np.cumsum(steps[:n]), 6)  # t_s is written to the microsecond
    t = t[np.concatenate([[True], np.diff(t) > 0])]
    n = len(t)
    with RecordingWriter(path, {"sensor": "si"}, truth=True, flush_interval_s=None) as w:
        w.write(t, np.arange(n), raw[:n, :3], raw[:n, 3:], a[:n], g[:n], truth[:n])
    data = open_table(path, chunk_rows=16, extras=True).read_all()
    np.testing.assert_allclose(data.t_s, t, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(data.seq, np.arange(n))
    np.testing.assert_array_equal(data.accel_raw, raw[:n, :3])  # counts exactly
    np.testing.assert_array_equal(data.gyro_raw, raw[:n, 3:])
    np.testing.assert_allclose(data.accel_mps2, a[:n], rtol=5e-9, atol=1e-300)
    np.testing.assert_allclose(data.gyro_radps, g[:n], rtol=5e-9, atol=1e-300)
    np.testing.assert_allclose(data.accel_true_mps2, truth[:n, :3], rtol=5e-9, atol=1e-300)
    np.testing.assert_allclose(data.vel_true_mps, truth[:n, 3:], rtol=5e-9, atol=1e-300)


def test_nan_gyro_of_a_profile_without_gyro_reads_back(tmp_path):
    path = tmp_path / "r.csv"
    t, seq, a_raw, g_raw, a, g = rows(4)
    with RecordingWriter(path, {"sensor": "analog"}, flush_interval_s=None) as w:
        w.write(t, seq, a_raw, np.zeros((4, 3), int), a, np.full((4, 3), np.nan))
    data = open_table(path).read_all()
    assert np.isnan(data.gyro_radps).all()
    np.testing.assert_allclose(data.accel_mps2, a, rtol=5e-9)


def test_float_raw_values_for_the_si_profile(tmp_path):
    path = tmp_path / "r.csv"
    t, seq, _, _, a, g = rows(4)
    with RecordingWriter(path, {"sensor": "si"}, flush_interval_s=None) as w:
        w.write(t, seq, a, g, a, g)
    data = open_table(path, extras=True).read_all()
    np.testing.assert_allclose(data.accel_raw, a, rtol=5e-9)


def test_shape_errors_name_the_argument(tmp_path):
    w = RecordingWriter(tmp_path / "r.csv", {}, flush_interval_s=None)
    t, seq, a_raw, g_raw, a, g = rows(4)
    with pytest.raises(ValueError, match="accel_mps2"):
        w.write(t, seq, a_raw, g_raw, a[:3], g)
    with pytest.raises(ValueError, match="truth"):
        w.write(t, seq, a_raw, g_raw, a, g, np.zeros((4, 6)))
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write(t, seq, a_raw, g_raw, a, g)
    with pytest.raises(ValueError, match="flush_interval_s"):
        RecordingWriter(tmp_path / "x.csv", {}, flush_interval_s=0)


def test_atomic_writer_leaves_nothing_on_error_and_renames_on_close(tmp_path):
    path = tmp_path / "r.csv"
    with pytest.raises(RuntimeError):
        with RecordingWriter(path, {}, atomic=True, flush_interval_s=None) as w:
            w.write(*rows(100))
            assert not path.exists()
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    with RecordingWriter(path, {}, atomic=True, flush_interval_s=None) as w:
        w.write(*rows(100))
        assert not path.exists() and not sidecar_path(path).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.csv.meta.json"]
    assert len(open_table(path).read_all()) == 100


def test_rows_reach_the_file_without_close_within_the_interval(tmp_path):
    path = tmp_path / "r.csv"
    w = RecordingWriter(path, {}, flush_interval_s=0.2)
    w.write(*rows(50))
    deadline = time.monotonic() + 5.0
    while path.read_text().count("\n") < 51 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert path.read_text().count("\n") == 51  # flushed by the background thread
    w.close()


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from imu_tui.io.recording import RecordingWriter
    w = RecordingWriter(sys.argv[1], {"sensor": "minimu9v5"}, flush_interval_s=FLUSH)
    t0 = time.monotonic()
    seq = 0
    last = 0.0
    while last < 2.0:
        now = time.monotonic() - t0
        n = 1  # 50 rows/s of ~45 bytes: the 8 KiB buffers alone would hold > 3 s
        t = now + np.arange(n) * 1e-5
        a = np.tile([0.1, 0.2, 9.8], (n, 1))
        w.write(t, np.arange(seq, seq + n), np.zeros((n, 3), int), np.zeros((n, 3), int),
                a, np.zeros((n, 3)))
        seq += n
        last = float(t[-1])
        print(f"{last:.6f}", flush=True)
        time.sleep(0.02)
    print("stop", flush=True)
    while True:  # never closes: the parent kills it
        time.sleep(0.1)
    """
)


@pytest.mark.parametrize("wait_s", [0.0, 0.8])
def test_kill_9_loses_at_most_half_a_second(tmp_path, wait_s):
    path = tmp_path / "rec.csv"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD.replace("FLUSH", "0.5"), str(path)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        last = None
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.strip() == "stop":
                break
            last = float(line)
        assert last is not None and last >= 2.0
        if wait_s:
            deadline = time.monotonic() + wait_s
            while time.monotonic() < deadline:
                time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    data = open_table(path, extras=True).read_all()
    assert data.t_s[-1] >= last - 0.5, (data.t_s[-1], last)  # at most 0.5 s lost
    if wait_s:
        assert data.t_s[-1] == pytest.approx(last, abs=1e-6)  # all of it, after a flush
    np.testing.assert_array_equal(data.seq, np.arange(len(data)))
    assert json.loads(sidecar_path(path).read_text())["sensor"] == "minimu9v5"
