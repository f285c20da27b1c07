"""The emulated board: sketch-exact lines, pacing over a pty and TCP, fault injection."""

import select
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from imu_tui.commands.emulate import simulated_emulator
from imu_tui.io.emulator import (
    BackgroundEmulator,
    LineFormatter,
    corrupt,
    serve_client,
)
from imu_tui.io.framing import LineFramer
from imu_tui.io.parsers import LineParser
from imu_tui.io.profiles import STANDARD_GRAVITY
from imu_tui.io.serial_source import SerialSource
from imu_tui.simulation import SensorModel, Simulator

PROFILE = {"lsm6": "minimu9v5", "lsm303": "minimu9v2", "l3g": "minimu9v2", "ahrs": "minimu9-ahrs"}


def start_emulator(*extra: str) -> tuple[subprocess.Popen, str]:
    """Start ``imu-tui --emulate`` and return (process, the URL it prints first)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "imu_tui", "--emulate", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ready, _, _ = select.select([proc.stdout], [], [], 30)
    if not ready:
        proc.kill()
        raise AssertionError("emulator printed no URL within 30 s")
    url = proc.stdout.readline().strip()
    assert url, proc.stderr.read()
    return proc, url


def stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    return err


def collect(src: SerialSource, n: int, timeout: float = 20.0):
    out = []
    deadline = time.monotonic() + timeout
    while sum(len(b) for b in out) < n and time.monotonic() < deadline:
        out.append(src.read_batch(0.05))
    return {k: np.concatenate([getattr(b, k) for b in out]) for k in ("accel_raw", "gyro_raw")}


def sim_stream(fmt: str, n: int, rate: float, seed: int = 0, scenario: str = "bench"):
    profile = PROFILE.get(fmt, "si")
    return Simulator(scenario, rate, seed, sensor=SensorModel(profile=profile)).next(n)


@pytest.mark.parametrize("fmt", ["lsm6", "lsm303", "l3g", "ahrs", "csv"])
def test_formatted_lines_parse_back_to_the_samples(fmt):
    chunk = sim_stream(fmt, 400, 100.0, seed=3)
    formatter = LineFormatter(fmt, 100.0, seed=3)
    blob = b"".join(formatter.lines(chunk))
    assert blob.count(b"\r\n") == 400
    parser = LineParser()
    parsed = [parser.parse(line) for line in LineFramer().feed(blob)]
    assert parser.fmt == fmt and all(p.kind == "data" for p in parsed)
    if fmt == "csv":
        accel = np.array([p.accel for p in parsed])
        np.testing.assert_allclose(accel, chunk.accel_mps2, atol=5e-7)
        np.testing.assert_allclose(np.array([p.gyro for p in parsed]), chunk.gyro_radps, atol=5e-7)
        return
    if fmt != "l3g":
        np.testing.assert_array_equal(np.array([p.accel for p in parsed]), chunk.accel_raw)
    if fmt in ("lsm6", "l3g", "ahrs"):
        np.testing.assert_array_equal(np.array([p.gyro for p in parsed]), chunk.gyro_raw)
    if fmt == "ahrs":
        ang = np.array([p.angles_deg for p in parsed])
        assert np.abs(ang[:, :2]).max() < 15  # flat on the bench; strokes tilt the estimate
    if fmt == "lsm303":
        assert np.all(chunk.accel_raw % 16 == 0)  # left-aligned 12-bit registers


def test_lsm6_line_is_the_sketch_printf():
    chunk = sim_stream("lsm6", 1, 100.0)
    line = LineFormatter("lsm6", 100.0).lines(chunk)[0]
    a, g = chunk.accel_raw[0], chunk.gyro_raw[0]
    assert line == b"A: %6d %6d %6d    G: %6d %6d %6d\r\n" % (*a, *g)


def test_corrupt_counts_and_keeps_crlf():
    rng = np.random.default_rng(11)
    lines = LineFormatter("lsm6", 100.0).lines(sim_stream("lsm6", 2000, 100.0))
    same, zero = corrupt(lines, 0.0, rng)
    assert same == lines and zero == 0
    bad, n = corrupt(lines, 0.25, rng)
    changed = sum(a != b for a, b in zip(lines, bad, strict=True))
    assert changed == n and 400 < n < 600
    assert all(b.endswith(b"\r\n") and b.count(b"\n") == 1 for b in bad)


def test_pty_emulator_streams_the_simulator_exactly():
    proc, path = start_emulator("--pty", "--format", "lsm303", "--rate", "400", "--seed", "5")
    try:
        assert path.startswith("/dev/")
        src = SerialSource(path)
        src.start()
        try:
            got = collect(src, 300)
            st = src.stats
        finally:
            src.stop()
    finally:
        err = stop(proc)
    assert "sent" in err
    assert st.fmt == "lsm303" and st.sensor.startswith("minimu9v2") and st.parse_errors <= 1
    accel = got["accel_raw"]
    assert len(accel) >= 300
    # the pty is opened while the board already prints: find our first line in the stream
    ref = sim_stream("lsm303", 20_000, 400.0, seed=5).accel_raw
    start = np.flatnonzero(np.all(ref == accel[0], axis=1))
    assert start.size, "first sample not found in the simulator stream"
    k = int(start[0])
    np.testing.assert_array_equal(accel, ref[k : k + len(accel)])
    g = np.linalg.norm((accel // 16).mean(axis=0)) * 1e-3 * STANDARD_GRAVITY  # 1 mg/LSB at 2 g
    assert g == pytest.approx(STANDARD_GRAVITY, rel=0.05)


def test_tcp_emulator_drop_and_reconnect_loses_nothing():
    proc, url = start_emulator(
        "--listen", "127.0.0.1:0", "--rate", "500", "--drop-after", "0.4", "--seed", "2"
    )
    try:
        assert url.startswith("socket://127.0.0.1:")
        src = SerialSource(url)
        src.start()
        try:
            deadline = time.monotonic() + 20
            batches = []
            while time.monotonic() < deadline:
                batches.append(src.read_batch(0.05))
                if src.stats.reconnects >= 1 and src.stats.samples > 600:
                    break
            st = src.stats
        finally:
            src.stop()
            batches.append(src.read_batch(0.0))
    finally:
        err = stop(proc)
    assert st.reconnects == 1, err
    accel = np.concatenate([b.accel_raw for b in batches])
    gyro = np.concatenate([b.gyro_raw for b in batches])
    ref = sim_stream("lsm6", len(accel), 500.0, seed=2)
    np.testing.assert_array_equal(accel, ref.accel_raw)  # from sample 0, no gap at the drop
    np.testing.assert_array_equal(gyro, ref.gyro_raw)
    assert "dropping the link" in err and st.parse_errors == 0


def test_garbage_is_counted_never_crashes():
    proc, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "1000", "--garbage", "0.2")
    try:
        src = SerialSource(url)
        src.start()
        try:
            deadline = time.monotonic() + 20
            while src.stats.lines < 1000 and time.monotonic() < deadline:
                src.read_batch(0.05)
            st = src.stats
        finally:
            src.stop()
    finally:
        err = stop(proc)
    assert st.lines >= 1000 and st.state == "streaming" and src.stats.state == "closed"
    assert 0.05 * st.lines < st.parse_errors < 0.3 * st.lines  # most corruptions are caught
    assert st.samples + st.parse_errors <= st.lines + 1
    assert "corrupted" in err


@pytest.mark.parametrize(
    ("args", "what"),
    [
        (["--pty", "--rate", "5000"], "--rate must be in"),
        (["--pty", "--garbage", "2"], "--garbage must be"),
        (["--listen", "nonsense"], "--listen must be HOST:PORT"),
        (["--pty", "--scenario", "moon"], "--scenario must be one of"),
        (["--pty", "--listen", "127.0.0.1:0"], "exactly one of"),
    ],
)
def test_bad_emulator_options_exit_2(args, what):
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--emulate", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and what in proc.stderr and "Traceback" not in proc.stderr


def test_pty_drop_after_gives_the_unplug_error():
    proc, path = start_emulator("--pty", "--rate", "200", "--drop-after", "0.5")
    try:
        src = SerialSource(path)
        src.start()
        try:
            deadline = time.monotonic() + 20
            while src.stats.state != "lost" and time.monotonic() < deadline:
                src.read_batch(0.05)
            st = src.stats
        finally:
            src.stop()
        proc.wait(timeout=20)
    finally:
        stop(proc)
    assert st.state == "lost" and st.samples > 0 and "link lost" in st.last_error
    assert proc.returncode == 0


def test_background_emulator_in_process_is_exact():
    emu = simulated_emulator("lsm6", 300.0, "static", seed=4)
    bg = BackgroundEmulator(emu)
    url = bg.start()
    src = SerialSource(url)
    try:
        src.start()
        got = collect(src, 200)
    finally:
        src.stop()
        bg.stop()
    ref = Simulator("static", 300.0, 4, sensor=SensorModel(profile="minimu9v5")).next(
        len(got["accel_raw"])
    )
    np.testing.assert_array_equal(got["accel_raw"], ref.accel_raw)
    assert emu.stats.clients == 1 and emu.stats.sent >= 200


def test_serve_client_streams_the_exact_lines_on_a_connected_socket():
    emu = simulated_emulator("lsm6", 500.0, "bench", seed=8)
    ours, theirs = socket.socketpair()
    got = bytearray()
    reader_done = threading.Event()

    def read() -> None:
        while True:
            data = theirs.recv(65536)
            if not data:
                break
            got.extend(data)
        reader_done.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    why = serve_client(emu, ours, until=time.monotonic() + 0.6, boot_s=0.0)
    assert reader_done.wait(20) and why == "until"
    assert ours.fileno() == -1  # closed by serve_client: the reader saw the end
    theirs.close()
    n = got.count(b"\n")
    assert n == emu.stats.sent and n > 50
    ref = LineFormatter("lsm6", 500.0, seed=8).lines(sim_stream("lsm6", n, 500.0, seed=8))
    assert bytes(got) == b"".join(ref)


def test_serve_client_reports_a_peer_that_hung_up():
    emu = simulated_emulator("lsm6", 200.0, "static", seed=1)
    ours, theirs = socket.socketpair()
    theirs.close()
    assert serve_client(emu, ours, until=time.monotonic() + 20, boot_s=0.0) == "peer"


def test_background_emulator_unplug_and_replug_on_the_same_port_continues_the_stream():
    emu = simulated_emulator("lsm6", 300.0, "static", seed=4)
    bg = BackgroundEmulator(emu)
    url = bg.start()
    port = bg.port
    got = []
    try:
        for _ in range(2):
            src = SerialSource(url)
            try:
                src.start()
                got.append(collect(src, 100)["accel_raw"])
            finally:
                src.stop()
            bg.stop()  # unplugged: nobody listens on the port
            with pytest.raises(OSError):
                socket.create_connection(("127.0.0.1", port), timeout=5).close()
            assert not bg.running
            assert bg.start() == url and bg.port == port  # plugged back in
    finally:
        bg.stop()
    assert emu.stats.clients == 2 and all(len(g) >= 100 for g in got)
    # the second client's lines continue the first's stream (some lines may
    # have been sent but not read before the unplug): each is a run of the
    # simulator's stream, the second starting after the first
    total = emu.stats.produced
    ref = Simulator("static", 300.0, 4, sensor=SensorModel(profile="minimu9v5")).next(total)
    a = ref.accel_raw
    np.testing.assert_array_equal(got[0], a[: len(got[0])])
    starts = [
        i
        for i in range(len(got[0]), total - len(got[1]) + 1)
        if np.array_equal(a[i : i + len(got[1])], got[1])
    ]
    assert starts, "the replugged stream is not a continuation"


def test_listen_on_a_taken_port_is_exit_1():
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen(1)
    try:
        port = holder.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, "-m", "imu_tui", "--emulate", "--listen", f"127.0.0.1:{port}"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        holder.close()
    assert proc.returncode == 1 and "cannot listen" in proc.stderr
