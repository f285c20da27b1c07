"""Receive-time stamps stay strictly increasing and never run ahead of the clock:
under floods faster than the clock, bursts after a pause, a clock reading that goes
back, and a real ``--record`` stopped with SIGSTOP while a socket floods it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_record import rows_in  # (tests/ is on sys.path)
from test_serial_source import LineServer, lsm6_line

from imu_tui.io.serial_source import SerialSource
from imu_tui.io.stamps import MAX_INTERVAL_S, MIN_STEP_S, ReceiveClock

CMD = [sys.executable, "-m", "imu_tui"]


def check_stamps(stamps: np.ndarray, clock_end: float) -> None:
    """Strictly increasing by MIN_STEP_S (to rounding: stamps are reckoned back from the
    clock reading, so a few ulps of the clock, which at 64 s is already 1e-9 of a 10 µs
    step) and none past the clock."""
    assert np.all(stamps <= clock_end)
    rounding = MIN_STEP_S * 1e-9 + 8 * np.spacing(max(clock_end, 1.0))
    assert np.all(np.diff(stamps) >= MIN_STEP_S - rounding)
    assert np.all(stamps > 0)


def test_a_flood_at_one_clock_reading_is_spread_back_never_forward():
    clock = ReceiveClock()
    first = clock.stamp(1000, 0.001)  # 1000 lines, room for 100 at 10 µs
    assert len(first) == 100 and first[-1] == 0.001
    assert len(clock.stamp(900, 0.001)) == 0  # the clock did not move: all wait
    rest = clock.stamp(900, 0.5)
    check_stamps(np.concatenate([first, rest]), 0.5)
    assert len(rest) == 900


def test_a_clock_reading_that_goes_back_stamps_nothing_until_it_passes():
    clock = ReceiveClock()
    a = clock.stamp(3, 2.0)
    assert len(clock.stamp(5, 1.0)) == 0
    b = clock.stamp(5, 2.5)
    check_stamps(np.concatenate([a, b]), 2.5)


def test_a_burst_after_a_silence_is_not_spread_over_the_silence():
    clock = ReceiveClock()
    for k in range(1, 101):  # 100 Hz, one line per read
        clock.stamp(1, k * 0.01)
    burst = clock.stamp(10, 11.0)  # 10 s of silence, then 10 lines at once
    assert burst[0] >= 11.0 - 9 * 2 * 0.01 - 1e-9  # twice the line interval apart at most
    assert clock.interval is not None and clock.interval < 0.1


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 5000), st.floats(-1.0, 20.0, allow_nan=False)),
        min_size=1,
        max_size=60,
    )
)
def test_stamps_under_any_bursts_and_clock_moves(reads):
    """Any burst sizes and clock moves (back, still, pauses): stamps strictly increase,
    never pass the clock reading they were made at, and the interval stays bounded."""
    clock = ReceiveClock()
    now, peak, held, out = 0.0, 0.0, 0, []
    for n, step in reads:
        now = max(0.0, now + step)
        peak = max(peak, now)
        held += n
        got = clock.stamp(held, now)
        held -= len(got)
        assert np.all(got <= now)
        out.append(got)
        if clock.interval is not None:
            assert MIN_STEP_S <= clock.interval <= MAX_INTERVAL_S
    check_stamps(np.concatenate(out), peak)


def test_source_ingest_flood_with_a_fake_clock_stays_behind_it():
    """The reader's own path: 50 000 lines in 64 KiB reads at one clock reading, then
    the clock moves on; every sample is stamped, in order, none past the clock."""
    src = SerialSource("loop://", max_queue=100_000)
    data = b"".join(lsm6_line(i) for i in range(50_000))
    t0 = src.t0  # 0.0 before start(): the fake clock reads seconds since the start
    for i in range(0, len(data), 65536):
        src._ingest(data[i : i + 65536], t0 + 0.2)
    early = src.read_batch(0.0)
    check_stamps(early.t_s, 0.2)
    assert len(early) < 50_000  # the clock had no room for all: the rest waits
    src._ingest(b"", t0 + 2.0)
    late = src.read_batch(0.0)
    t = np.concatenate([early.t_s, late.t_s])
    check_stamps(t, 2.0)
    np.testing.assert_array_equal(np.concatenate([early.seq, late.seq]), np.arange(50_000))
    assert src.stats.dropped == 0


def _flood(server: LineServer, n: int, done: threading.Event, sent: list[int]) -> None:
    """Send n short plain lines (ax,ay,az in m/s^2) as fast as the socket takes them:
    a 64 KiB read then holds about 8000 lines, more than the clock advances for.
    ``sent[0]`` counts the lines handed to the socket."""
    assert server.accepted.wait(120), "the recorder never connected"
    block = 5000
    for i in range(0, n, block):
        server.send(b"0,0,9.8\n" * min(block, n - i))
        sent[0] = i + min(block, n - i)
    done.set()


def test_record_paused_by_sigstop_under_a_flood_keeps_honest_time(tmp_path):
    """A socket floods `--record` as fast as it reads while the recorder is stopped
    (SIGSTOP) for 10 000 more lines: every line is recorded, t_s strictly increases and
    never passes the time the recorder ran, and --batch reads the file."""
    n = 200_000
    server = LineServer()
    out = tmp_path / "flood.csv"
    started = time.monotonic()
    rec = subprocess.Popen(
        [*CMD, "--record", str(out), "--port", f"socket://127.0.0.1:{server.port}", "-q"],
        stderr=subprocess.PIPE,
        text=True,
    )
    done = threading.Event()
    sent = [0]
    try:
        sender = threading.Thread(target=_flood, args=(server, n, done, sent), daemon=True)
        sender.start()
        rows_in(out, 2000, timeout=120)
        rec.send_signal(signal.SIGSTOP)
        # the flood goes on into the socket buffers while the recorder is stopped: wait
        # until 10 000 more lines are in them (a deadline, no fixed pause)
        at_stop = sent[0]
        deadline = time.monotonic() + 60
        while sent[0] < min(at_stop + 10_000, n) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert sent[0] >= min(at_stop + 10_000, n), "the flood stalled while stopped"
        rec.send_signal(signal.SIGCONT)
        assert done.wait(60), "the flood did not finish"
        rows_in(out, n, timeout=60)
        rec.send_signal(signal.SIGTERM)
        _, err = rec.communicate(timeout=30)
        ran_s = time.monotonic() - started
    finally:
        if rec.poll() is None:
            rec.kill()
        server.stop()
    assert rec.returncode == 0, err
    assert "Traceback" not in err
    table = np.loadtxt(out, delimiter=",", skiprows=1, usecols=(0, 1))
    t, seq = table[:, 0], table[:, 1].astype(np.int64)
    np.testing.assert_array_equal(seq, np.arange(n))  # nothing lost
    assert np.all(np.diff(t) > 0)  # strictly increasing at the file's µs
    assert 0 < t[-1] <= ran_s  # never ahead of the clock
    batch = subprocess.run(
        [*CMD, "--batch", str(out), "--json", "-q"], capture_output=True, text=True, timeout=120
    )
    assert batch.returncode == 0, batch.stderr
    assert json.loads(batch.stdout)["samples"] == n
