"""``--record`` end to end against ``--emulate``, in subprocesses: exact data, clean
stops, kill -9 safety, reconnects, and the messages for a bad port or a silent device."""

import json
import os
import select
import signal
import subprocess
import sys
import time
import tty

import numpy as np
import pytest

from imu_tui.io.table import open_table
from imu_tui.simulation import SensorModel, Simulator

CMD = [sys.executable, "-m", "imu_tui"]


def start_emulator(*extra: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [*CMD, "--emulate", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    ready, _, _ = select.select([proc.stdout], [], [], 30)
    if not ready:
        proc.kill()
        raise AssertionError("emulator printed no URL within 30 s")
    return proc, proc.stdout.readline().strip()


def finish(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    return err


def rows_in(path, n: int, timeout: float = 30.0) -> None:
    """Wait until the CSV on disk holds at least n data rows."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_bytes().count(b"\n") > n:
            return
        time.sleep(0.02)
    raise AssertionError(f"{path} did not reach {n} rows")


def read_all(path):
    reader = open_table(str(path), extras=True)  # also the raw counts
    chunks = list(reader)
    raw = np.concatenate([c.accel_raw for c in chunks])
    t = np.concatenate([c.t_s for c in chunks])
    a = np.concatenate([c.accel_mps2 for c in chunks])
    return reader, raw, t, a


def expected(n: int, rate: float, seed: int, profile: str = "minimu9v5"):
    return Simulator("bench", rate, seed, sensor=SensorModel(profile=profile)).next(n)


def test_record_against_emulator_is_exact(tmp_path):
    out = tmp_path / "cap.csv"
    emu, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "500", "--seed", "7")
    try:
        rec = subprocess.run(
            [*CMD, "--record", str(out), "--port", url, "--duration", "1.5"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        finish(emu)
    assert rec.returncode == 0, rec.stderr
    assert "recorded" in rec.stderr and "Traceback" not in rec.stderr
    reader, raw, t, a = read_all(out)
    n = len(raw)
    assert n > 100 and reader.warnings == []
    ref = expected(n, 500.0, 7)
    np.testing.assert_array_equal(raw, ref.accel_raw)  # every line, in order, none lost
    np.testing.assert_allclose(a, ref.accel_mps2, rtol=1e-8)
    assert np.all(np.diff(t) > 0) and t[0] >= 0
    meta = json.loads(out.with_name("cap.csv.meta.json").read_text())
    assert meta["sensor"] == "minimu9v5:accel=2g,gyro=245dps" and meta["port"] == url
    assert meta["baud"] == 115200 and meta["samples"] == n and meta["start_utc"].endswith("+00:00")
    assert meta["line_format"] == "lsm6"


def test_kill_9_leaves_a_readable_file(tmp_path):
    out = tmp_path / "killed.csv"
    emu, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "1000", "--seed", "1")
    rec = subprocess.Popen([*CMD, "--record", str(out), "--port", url, "-q"])
    try:
        rows_in(out, 300)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=20)
    finally:
        if rec.poll() is None:
            rec.kill()
        finish(emu)
    assert rec.returncode == -signal.SIGKILL
    reader, raw, t, _ = read_all(out)  # a cut last line is dropped with a warning
    assert len(raw) >= 300
    np.testing.assert_array_equal(raw, expected(len(raw), 1000.0, 1).accel_raw)
    assert np.all(np.diff(t) > 0)
    assert json.loads(out.with_name("killed.csv.meta.json").read_text())["sensor"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_stop_cleanly(tmp_path, sig):
    out = tmp_path / "stopped.csv"
    emu, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "500")
    rec = subprocess.Popen(
        [*CMD, "--record", str(out), "--port", url], stderr=subprocess.PIPE, text=True
    )
    try:
        rows_in(out, 100)
        rec.send_signal(sig)
        _, err = rec.communicate(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
        finish(emu)
    assert rec.returncode == 0, err
    _, raw, _, _ = read_all(out)
    meta = json.loads(out.with_name("stopped.csv.meta.json").read_text())
    assert meta["samples"] == len(raw) >= 100  # the final sidecar: closed properly
    assert f"recorded {len(raw)} samples" in err


def record_dropped_link(out, rate: float = 400.0, seed: int = 9):
    """``--record`` 2 s from an emulator that drops the link once after 0.5 s:
    (the record run, the emulator's stderr)."""
    emu, url = start_emulator(
        "--listen", "127.0.0.1:0", "--rate", f"{rate:g}", "--drop-after", "0.5", "--seed", str(seed)
    )
    try:
        rec = subprocess.run(
            [*CMD, "--record", str(out), "--port", url, "--duration", "2"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        emu_err = finish(emu)
    return rec, emu_err


def test_record_survives_a_dropped_link(tmp_path):
    out = tmp_path / "dropped.csv"
    rec, emu_err = record_dropped_link(out)
    assert rec.returncode == 0, rec.stderr
    assert "1 reconnects" in rec.stderr, (rec.stderr, emu_err)
    _, raw, t, _ = read_all(out)
    np.testing.assert_array_equal(raw, expected(len(raw), 400.0, 9).accel_raw)
    assert np.all(np.diff(t) > 0)


def test_missing_port_is_one_line_exit_1(tmp_path):
    out = tmp_path / "never.csv"
    proc = subprocess.run(
        [*CMD, "--record", str(out), "--port", "/dev/ttyNO_SUCH_BOARD"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip().count("\n") == 0 and "no such port" in proc.stderr
    assert not out.exists()


def test_unwritable_output_is_refused_before_opening(tmp_path):
    proc = subprocess.run(
        [*CMD, "--record", str(tmp_path / "no" / "dir.csv"), "--port", "loop://"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1 and "cannot write: no directory" in proc.stderr


def test_silent_device_says_so(tmp_path):
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        proc = subprocess.run(
            [*CMD, "--record", str(tmp_path / "s.csv"), "--port", os.ttyname(slave)]
            + ["--duration", "0.5"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        os.close(master)
        os.close(slave)
    assert proc.returncode == 1
    assert "no data lines in" in proc.stderr and "0 lines" in proc.stderr
    assert not (tmp_path / "s.csv").exists()


def test_device_messages_are_shown_not_recorded(tmp_path):
    master, slave = os.openpty()
    tty.setraw(slave)
    out = tmp_path / "m.csv"
    rec = subprocess.Popen(
        [*CMD, "--record", str(out), "--port", os.ttyname(slave), "--duration", "1.5"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 30
        while not out.exists() and time.monotonic() < deadline:  # the port is open once
            os.write(master, b"Pololu MinIMU-9 + Arduino AHRS\r\n!ANG:0.00,0.00,0.00\r\n")
            os.write(master, b"!ANG:1.00,2.00,3.00,AN:1,2,3,4,5,256,7,8,9\r\n")
            time.sleep(0.05)
        _, err = rec.communicate(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
        os.close(master)
        os.close(slave)
    assert rec.returncode == 0, err
    assert "device: Pololu MinIMU-9 + Arduino AHRS" in err
    _, raw, _, a = read_all(out)
    assert np.all(raw == [4, 5, 256])
    np.testing.assert_allclose(a[:, 2], 9.80665)  # 256 counts per g (minimu9-ahrs)
    meta = json.loads(out.with_name("m.csv.meta.json").read_text())
    assert meta["sensor"] == "minimu9-ahrs" and meta["line_format"] == "ahrs"


def test_live_status_line_on_a_terminal(tmp_path):
    emu, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "200")
    master, slave = os.openpty()
    rec = subprocess.Popen(
        [*CMD, "--record", str(tmp_path / "st.csv"), "--port", url], stderr=slave
    )
    os.close(slave)
    seen = b""
    try:
        deadline = time.monotonic() + 30
        while b"lines/s" not in seen and time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                seen += os.read(master, 4096)
        rec.send_signal(signal.SIGTERM)
        rec.wait(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
        os.close(master)
        finish(emu)
    assert b"\rrecording " in seen and b"samples" in seen and b"streaming" in seen
    assert rec.returncode == 0


@pytest.mark.parametrize(
    ("extra", "what"),
    [(["--sensor", "minimu9v7"], "unknown sensor profile"), (["--baud", "0"], "baud")],
)
def test_bad_record_options_exit_2(tmp_path, extra, what):
    proc = subprocess.run(
        [*CMD, "--record", str(tmp_path / "x.csv"), "--port", "loop://", *extra],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and what in proc.stderr and "Traceback" not in proc.stderr
