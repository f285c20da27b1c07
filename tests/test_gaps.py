"""Gaps: a recording marks where the rows stopped (a reconnect, lost lines) and for
how long; --batch reports them, uses the honest rate and predicts across each gap
in one step."""

from __future__ import annotations

import json
import socket
import subprocess
import threading
import time

import numpy as np
import pytest
from test_record import CMD, record_dropped_link  # (tests/ is on sys.path)

from imu_tui.io import recording
from imu_tui.io.recording import RecordingWriter, sidecar_path
from imu_tui.io.serial_source import SerialSource
from imu_tui.io.sidecar import gap_note
from imu_tui.io.timeline import rate_without_gaps

RATE = 100.0
GAP_S = 11.0


def board_line(i: int) -> bytes:
    return b"A: %6d %6d %6d    G: %6d %6d %6d\r\n" % (i, 0, 16384, 0, 0, 0)


def block(rng, t0: float, n: int, k0: int):
    t = t0 + np.arange(n) / RATE
    a = np.tile([0.05, 0.0, 9.80665], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    g = 0.001 * rng.standard_normal((n, 3))
    z = np.zeros((n, 3))
    return t, np.arange(k0, k0 + n), z, z, a, g


def write_gapped(path, breaks=True):
    """1100 rows at 100 Hz, an 11 s gap (a reconnect), 1100 more rows."""
    rng = np.random.default_rng(3)
    w = RecordingWriter(path)
    w.write(*block(rng, 0.0, 1100, 0))
    w.write(*block(rng, 1099 / RATE + GAP_S, 1100, 1100), breaks=[0] if breaks else None)
    w.close()


def test_source_names_the_first_row_after_each_reconnect():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def serve():
        for part in range(3):  # three connections of 100 lines each, then unplug
            client, _ = server.accept()
            client.sendall(b"".join(board_line(100 * part + i) for i in range(100)))
            time.sleep(0.2)
            client.close()

    threading.Thread(target=serve, daemon=True).start()
    src = SerialSource(f"socket://127.0.0.1:{port}")
    src.start()
    rows, breaks = 0, []
    try:
        deadline = time.monotonic() + 30
        while rows < 300 and time.monotonic() < deadline:
            b = src.read_batch(0.05)
            breaks += [rows + i for i in b.breaks]
            rows += len(b)
    finally:
        src.stop()
        server.close()
    assert rows == 300 and breaks == [100, 200]


def test_writer_marks_reconnects_and_time_gaps_in_the_sidecar(tmp_path):
    path = tmp_path / "rec.csv"
    rng = np.random.default_rng(1)
    w = RecordingWriter(path)
    w.write(*block(rng, 0.0, 500, 0), breaks=[0])  # the very first row follows nothing
    w.write(*block(rng, 4.99 + 2.0, 300, 500))  # 2 s without rows, no reconnect known
    side = json.loads(sidecar_path(path).read_text())  # on disk before close (kill -9)
    assert side["gaps"] == [
        {"row": 500, "line": 502, "t_s": 6.99, "duration_s": 2.0, "reason": "time"}
    ]
    t = 6.99 + 2.99 + 0.01 + np.arange(10) / RATE  # a reconnect too short to see in Δt
    w.write(t, np.arange(800, 810), *block(rng, 0, 10, 0)[2:], breaks=[0])
    w.close()
    side = json.loads(sidecar_path(path).read_text())
    assert [g["row"] for g in side["gaps"]] == [500, 800]
    assert side["gaps"][1]["reason"] == "reconnect"
    assert side["gaps_total"] == 2 and abs(side["gaps_s"] - 2.01) < 1e-9
    assert side["samples"] == 810


def test_writer_without_gaps_writes_no_gap_keys_and_caps_the_list(tmp_path, monkeypatch):
    path = tmp_path / "even.csv"
    rng = np.random.default_rng(2)
    with RecordingWriter(path) as w:
        for k in range(5):
            w.write(*block(rng, k * 1.0, 100, 100 * k))
    assert "gaps" not in json.loads(sidecar_path(path).read_text())
    monkeypatch.setattr(recording, "MAX_GAPS", 3)
    path = tmp_path / "many.csv"
    with RecordingWriter(path) as w:
        for k in range(6):
            w.write(*block(rng, k * 2.0, 100, 100 * k))  # 1 s without rows each time
    side = json.loads(sidecar_path(path).read_text())
    assert len(side["gaps"]) == 3 and side["gaps_total"] == 5


def batch(*args: str):
    proc = subprocess.run(
        [*CMD, "--batch", *map(str, args), "--json"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_batch_reports_the_marked_gap_and_the_honest_rate(tmp_path):
    path = tmp_path / "gap.csv"
    write_gapped(path)
    got = batch(path)
    span = 2199 / RATE + GAP_S - 1 / RATE
    assert abs(got["rate_hz"] - RATE) < 1e-6  # not 2199 / span = 66.7 Hz
    assert abs(got["duration_s"] - span * 2200 / 2199) < 1e-6  # the span stays the span
    w = got["warnings"]
    assert (
        f"{path}:1102: the recording marks 1 gap(s) (1 after a reconnect), longest 11 s" in (w[0])
    )
    assert any("1 gap(s) in time" in x and "predict across each in one step" in x for x in w)
    assert any(f"rate 100 Hz without the gaps' 11 s ({2199 / span:.4g} Hz" in x for x in w)


def test_filters_predict_across_a_gap_in_one_step(tmp_path):
    """The measured velocity's trapezoid spans the gap: v[k] − v[k−1] =
    ½ (a[k−1] + a[k]) Δt with Δt = 11 s (no reset), on x (not the vertical axis)."""
    path = tmp_path / "gap.csv"
    write_gapped(path, breaks=False)
    out = tmp_path / "est.csv"
    batch(path, "--axes", "x", "--out", out)
    est = np.genfromtxt(out, delimiter=",", names=True)
    rec = np.genfromtxt(path, delimiter=",", names=True)
    k = 1100
    dt = rec["t_s"][k] - rec["t_s"][k - 1]
    assert abs(dt - (GAP_S + 0.0)) < 1e-6 + 1 / RATE
    jump = est["v_meas_x_mps"][k] - est["v_meas_x_mps"][k - 1]
    want = 0.5 * (rec["ax_mps2"][k - 1] + rec["ax_mps2"][k]) * dt
    assert abs(jump - want) < 1e-6 * max(1.0, abs(want))
    # the filter's one step over the gap: its estimate moves towards the jumped
    # measurement at that row (a reset would put it back to 0)
    assert abs(est["v_kf_x_mps"][k]) > 0.5 * abs(want)


def test_rate_without_gaps_closed_form():
    stats = {"gaps": 2, "span_s": 30.0, "gaps_s": 20.0}
    assert rate_without_gaps(1003, stats) == (1003 - 1 - 2) / 10.0
    assert rate_without_gaps(2, {"gaps": 1, "span_s": 5.0, "gaps_s": 5.0}) is None


def test_gap_note_ignores_what_the_writer_does_not_write():
    assert gap_note({"gaps": "many"}, "f") is None
    assert gap_note({"gaps": [{"line": "x", "duration_s": 1}]}, "f") is None
    note = gap_note(
        {"gaps": [{"line": 5, "duration_s": 2.5, "reason": "time"}], "gaps_total": 7}, "f"
    )
    assert (
        note
        == "f:5: the recording marks 7 gap(s) (0 after a reconnect), longest 2.5 s before this line"
    )


def test_record_marks_the_reconnect_of_a_dropped_link(tmp_path):
    out = tmp_path / "dropped.csv"
    rec, _ = record_dropped_link(out, rate=200.0, seed=4)
    assert rec.returncode == 0, rec.stderr
    side = json.loads(sidecar_path(out).read_text())
    marks = [g for g in side["gaps"] if g["reason"] == "reconnect"]
    assert len(marks) == 1, side["gaps"]
    t = np.genfromtxt(out, delimiter=",", names=True)["t_s"]
    row = marks[0]["row"]
    assert abs(marks[0]["t_s"] - t[row]) < 1e-9
    assert abs(marks[0]["duration_s"] - (t[row] - t[row - 1])) < 2e-6
    assert marks[0]["duration_s"] > 0.1  # backoff + the board's boot: a real gap
    got = batch(out)
    assert any("after a reconnect" in w for w in got["warnings"])
    assert abs(got["rate_hz"] - 200.0) < 10.0


def test_replay_holds_a_marked_gap_for_one_second_not_eleven(tmp_path):
    from imu_tui.tui.sources import REPLAY_GAP_HOLD_S, ReplaySource

    path = tmp_path / "gap.csv"
    write_gapped(path)
    wall = [0.0]
    src = ReplaySource(str(path), clock=lambda: wall[0])
    src.start()
    got_t, messages, released_at = [], [], {}
    while wall[0] < 30.0 and len(got_t) < 2200:
        b = src.read_batch(0.0)
        if len(b):
            released_at.setdefault(len(got_t) + len(b) > 1100, wall[0])
            got_t += list(b.t_s)
            messages += b.messages
        wall[0] += 0.05
    src.stop()
    t = np.asarray(got_t)
    assert t.size == 2200
    assert abs((t[1100] - t[1099]) - GAP_S) < 1e-6  # the rows keep the file's Δt
    # the row after the gap comes REPLAY_GAP_HOLD_S after the row before, not 11 s
    assert abs(released_at[True] - (1099 / RATE + REPLAY_GAP_HOLD_S)) <= 0.051
    assert messages == [
        f"gap of 11 s in the recording (reconnect) before t={t[1100]:.3f} s: replayed as 1 s"
    ]
    # without the sidecar's mark the replay waits the gap out
    sidecar_path(path).unlink()
    wall[0] = 0.0
    src = ReplaySource(str(path), clock=lambda: wall[0])
    src.start()
    n = 0
    while wall[0] < 1099 / RATE + 5.0:
        n += len(src.read_batch(0.0))
        wall[0] += 0.05
    src.stop()
    assert n == 1100


@pytest.mark.parametrize("unit, warned", [("us", True), ("s", False)])
def test_an_implausible_rate_from_the_time_column_is_warned(tmp_path, unit, warned):
    """bench.csv's seconds read as µs give 1e8 Hz: a warning names the time unit."""
    import subprocess
    import sys
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "recordings" / "bench.csv"
    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--batch", str(src), "--json",
                           "--time-unit", unit], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    hit = [w for w in json.loads(proc.stdout)["warnings"] if "a wrong time unit?" in w]
    assert bool(hit) == warned, hit


def test_clock_times_that_pass_midnight_go_on(tmp_path):
    """HH:MM:SS.fff stamps from 23:59:30 to 00:00:29.99 (an overnight logger): read as
    60 s at 100 Hz with one warning at the line after midnight (it was 'time goes
    backwards'); a real step back in time is still refused."""
    import subprocess
    import sys

    def clock(s):
        s %= 86_400
        return f"{int(s // 3600):02d}:{int(s % 3600 // 60):02d}:{s % 60:06.3f}"

    t0 = 23 * 3600 + 59 * 60 + 30.0
    rows = [f"{clock(t0 + k / 100)},0.01,0.02,9.8" for k in range(6000)]
    path = tmp_path / "midnight.csv"
    path.write_text("time,ax_mps2,ay_mps2,az_mps2\n" + "\n".join(rows) + "\n")
    cmd = [sys.executable, "-m", "imu_tui", "--batch"]
    proc = subprocess.run([*cmd, str(path), "--json"], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["samples"] == 6000 and abs(s["duration_s"] - 60.0) < 1e-6
    assert abs(s["rate_hz"] - 100.0) < 1e-6
    assert [w for w in s["warnings"] if "pass midnight" in w and "midnight.csv:3002:" in w]
    back = tmp_path / "back.csv"
    rows[4000] = f"{clock(t0 + 10)},0.01,0.02,9.8"  # 10 s into the file, at 40 s: a step back
    back.write_text("time,ax_mps2,ay_mps2,az_mps2\n" + "\n".join(rows) + "\n")
    proc = subprocess.run([*cmd, str(back)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1 and "back.csv:4002: time goes backwards" in proc.stderr
