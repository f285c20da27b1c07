"""Replay: position and total, seek, step and speed changed live, the file's rate."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_tui_app import _args, press, status_text, wait_for  # (tests/ is on sys.path)

from imu_tui.io.recording import RecordingWriter
from imu_tui.simulation import simulate
from imu_tui.tui.sources import ReplaySource

pytest.importorskip("imu_tui.io.table", reason="table reader not built yet")


class FakeClock:
    """A wall clock the test moves."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _recording(tmp_path, seconds: float = 40.0, rate_hz: float = 200.0):
    rec = simulate("bench", duration_s=seconds, rate_hz=rate_hz, seed=5)
    path = tmp_path / "bench.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5"}) as w:
        w.write(rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    return path, rec


def _drain(src: ReplaySource) -> np.ndarray:
    """The times of every row due now."""
    out = []
    while len(b := src.read_batch(timeout=0.0)):
        out.append(b.t_s)
    return np.concatenate(out) if out else np.zeros(0)


def test_seek_step_and_speed_move_the_file_clock(tmp_path):
    path, rec = _recording(tmp_path)
    clock = FakeClock()
    src = ReplaySource(str(path), speed=1.0, clock=clock)
    src.start()
    t_file = rec.t_s - rec.t_s[0]
    assert src.total_s == pytest.approx(t_file[-1])
    assert src.file_rate_hz == pytest.approx(200.0, rel=1e-3)
    clock.t += 2.0  # 2 s at ×1
    t = _drain(src)
    np.testing.assert_allclose(t, t_file[t_file <= 2.0 + 1e-9])
    assert src.position_s == pytest.approx(t[-1])
    src.set_speed(4.0)  # from here 4 file seconds a second
    clock.t += 1.0
    t = _drain(src)
    assert t[0] > 2.0 and t[-1] == pytest.approx(6.0, abs=0.006)
    assert src.stats.line_rate_hz == pytest.approx(800.0, rel=1e-3)
    assert not src.seek(10.0)  # forward: the rows between come at once, in order
    t = _drain(src)
    assert t[0] > 6.0 and t[-1] == pytest.approx(16.0, abs=0.006)
    assert np.all(np.diff(t) > 0)
    src.set_paused(True)
    clock.t += 50.0
    assert len(_drain(src)) == 0 and src.stats.line_rate_hz == 0.0
    src.step(0.1)  # paused: exactly the next 0.1 s
    t = _drain(src)
    assert t[0] > 16.0 and t[-1] <= 16.1 + 1e-9 and len(t) == pytest.approx(20, abs=1)
    assert src.seek(-10.0)  # back: the release restarts at the row there
    t = _drain(src)  # (paused: nothing is due beyond it)
    assert len(t) <= 1 and src.position_s == pytest.approx(6.1, abs=0.006)
    src.set_paused(False)
    clock.t += 0.5
    t = _drain(src)
    assert t[0] == pytest.approx(6.1, abs=0.006) and t[-1] == pytest.approx(8.1, abs=0.006)
    assert src.seek(-100.0)  # clamped to the start
    clock.t += 0.25
    assert _drain(src)[0] == 0.0
    assert not src.seek(1000.0)  # clamped to the end
    t = _drain(src)
    assert t[-1] == pytest.approx(src.total_s)
    src.read_batch(timeout=0.0)
    assert src.stats.state == "finished"
    assert src.seek(-5.0) and src.stats.state == "streaming"  # back from the end


async def test_replay_keys_seek_step_and_change_speed_live(tmp_path):
    from imu_tui.tui.app import ImuApp

    path, _ = _recording(tmp_path, seconds=60.0, rate_hz=100.0)
    app = ImuApp(_args("--replay", str(path), "--speed", "2"), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await wait_for(pilot, lambda: app.source.position_s > 2.0, "2 s replayed")
        await wait_for(pilot, lambda: "/ 60.0 s ×2 · file 100 Hz" in status_text(app), "status")
        await press(pilot, "p")
        await press(pilot, "right")  # +10 s: the filters see every row on the way
        await wait_for(pilot, lambda: app.source.position_s > 12.0, "+10 s")
        await wait_for(pilot, lambda: app.samples_seen == app.engine.history_len, "quiet")
        assert np.all(np.diff(app.table.t) > 0) and app.table.t[0] < 1.0
        here = app.source.position_s
        await press(pilot, "left")  # -10 s: the filters restart there
        await wait_for(pilot, lambda: "filters restart" in status_text(app), "the restart")
        assert app.source.position_s == pytest.approx(here - 10.0, abs=0.02)
        assert len(app.table) == 0 and len(app.raw) == 0
        await press(pilot, "full_stop")  # one step, paused (the raw rows: the filters
        await wait_for(pilot, lambda: len(app.raw) >= 9, "the step's rows")  # hold 1 s)
        assert app.raw.t[0] == pytest.approx(here - 10.0, abs=0.02)
        assert app.raw.t[-1] == pytest.approx(here - 9.9, abs=0.02)
        await press(pilot, "right_square_bracket", "right_square_bracket")
        assert app.source.speed == 8.0 and "×8" in status_text(app)
        await press(pilot, "p")
        start = time.monotonic()
        p0 = app.source.position_s
        await wait_for(pilot, lambda: app.source.position_s > p0 + 8.0, "8 s at ×8")
        assert time.monotonic() - start < 15.0  # (×1 would take 8 s plus load: not asserted tight)


def test_replay_reads_a_headerless_file_with_columns_as_batch_does(tmp_path):
    """--replay takes --columns/--units/--time-unit like --batch (a headerless third-party
    file): the samples released are the table reader's, time in ms converted to s."""
    import argparse

    from imu_tui.tui.sources import make_source

    rng = np.random.default_rng(3)
    n = 300
    t_ms = np.arange(n) * 10.0  # 100 Hz in ms
    a = rng.normal([0.1, -0.2, 9.8], 0.01, (n, 3))
    path = tmp_path / "log.csv"
    np.savetxt(path, np.c_[a, t_ms], delimiter=",", fmt="%.6f")
    args = argparse.Namespace(replay=str(path), speed=1.0, rate=None, sensor=None,
                              columns="ax=1,ay=2,az=3,t=4", units="time=ms",
                              time_unit=None)  # fmt: skip
    wall = [0.0]
    src = make_source(args)
    src._now = lambda: wall[0]
    src.start()
    got_t, got_a = [], []
    while wall[0] < 10.0 and len(got_t) < n:
        b = src.read_batch(0.0)
        if len(b):
            got_t += list(b.t_s)
            got_a.append(np.asarray(b.accel_mps2))
        wall[0] += 0.05
    src.stop()
    assert len(got_t) == n
    np.testing.assert_allclose(np.diff(got_t), 0.01, rtol=1e-9)
    np.testing.assert_allclose(np.vstack(got_a), a, atol=1e-6)


@pytest.mark.parametrize("option", [["--columns", "t=1,ax=2,ay=3,az=4"], ["--time-unit", "ms"]])
def test_reader_options_on_a_live_device_are_usage_errors(option):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--demo", *option],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2
    assert f"{option[0]} applies to a file (--replay)" in proc.stderr


def test_replay_of_a_pipe_is_a_usage_error(tmp_path):
    import os
    import subprocess
    import sys

    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    for target in ("-", str(fifo)):
        proc = subprocess.run([sys.executable, "-m", "imu_tui", "--replay", target],
                              capture_output=True, text=True, timeout=60)  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        assert "a replay seeks in a file" in proc.stderr


def test_replay_of_a_file_no_reader_takes_fails_before_the_tui(tmp_path):
    """A header-only file, a binary one, a folder: exit 1 with `file:line: what`, no TUI."""
    import subprocess
    import sys

    hdr = tmp_path / "hdr.csv"
    hdr.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n")
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\x00\x01\x02binary")
    for target, words in ((hdr, "hdr.csv:1: header only"), (binary, "bin.csv:1: binary"),
                          (tmp_path, "is a directory")):  # fmt: skip
        proc = subprocess.run([sys.executable, "-m", "imu_tui", "--replay", str(target)],
                              capture_output=True, text=True, timeout=60)  # fmt: skip
        assert proc.returncode == 1, proc.stderr
        assert words in proc.stderr and "Traceback" not in proc.stderr
