"""SerialSource against real pyserial transports: loop://, a pty pair, a local TCP server."""

import errno
import os
import socket
import subprocess
import sys
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest
import serial

from imu_tui.errors import DataError
from imu_tui.io.serial_source import (
    SampleBatch,
    SerialSource,
    _by_id_links,
    describe_open_error,
    list_ports,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
POLOLU_LOG = DATA / "pololu-minimu9v5-raw" / "data_polulu.txt"


def lsm6_line(i: int) -> bytes:
    a = (i, -2 * i, 16393 + i % 7)
    g = (i % 100, -(i % 50), 3)
    return b"A: %6d %6d %6d    G: %6d %6d %6d\r\n" % (*a, *g)


def wait_until(cond, timeout: float = 10.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def collect(src: SerialSource, n: int, timeout: float = 10.0) -> list[SampleBatch]:
    batches: list[SampleBatch] = []
    deadline = time.monotonic() + timeout
    while sum(len(b) for b in batches) < n and time.monotonic() < deadline:
        batches.append(src.read_batch(0.05))
    return batches


def concat(batches, name):
    return np.concatenate([getattr(b, name) for b in batches])


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    fds = {"master": master, "slave": slave}
    yield path, fds
    for fd in fds.values():
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass


def test_loop_url_round_trip_with_profile_from_format():
    src = SerialSource("loop://")
    src.start()
    try:
        src.write(b"Failed to detect and initialize IMU!\r\n")
        src.write(b"".join(lsm6_line(i) for i in range(100)))
        batches = collect(src, 100)
    finally:
        src.stop()
    accel = concat(batches, "accel_raw")
    assert accel.shape == (100, 3)
    np.testing.assert_array_equal(accel[:, 0], np.arange(100))
    np.testing.assert_array_equal(concat(batches, "seq"), np.arange(1, 101))  # line 0: message
    assert any("Failed to detect" in m for b in batches for m in b.messages)
    st = src.stats
    assert (st.fmt, st.sensor, st.samples, st.device_messages) == (
        "lsm6",
        "minimu9v5:accel=2g,gyro=245dps",
        100,
        1,
    )
    assert st.state == "closed"
    a_si = concat(batches, "accel_mps2")
    assert a_si[0, 2] == pytest.approx(16393 * 0.061e-3 * 9.80665)
    assert np.all(np.diff(concat(batches, "t_s")) > 0)


def test_pty_stream_then_unplug_keeps_what_was_received(pty_pair):
    path, fds = pty_pair
    src = SerialSource(path, baud=9600)
    src.start()
    try:
        os.write(fds["master"], b"".join(lsm6_line(i) for i in range(500)))
        os.write(fds["master"], b"A:   1   2")  # a partial line when the cable goes
        batches = collect(src, 500)
        assert sum(len(b) for b in batches) == 500
        wait_until(lambda: src._framer.pending == 10, what="the partial line")
        os.close(fds["master"])  # the real unplug error (EIO) on the slave side
        fds["master"] = None
        os.close(fds["slave"])
        fds["slave"] = None
        wait_until(lambda: src.stats.state == "lost", what="state lost")
        st = src.stats
        assert "link lost" in (st.last_error or "") or "no such port" in (st.last_error or "")
        assert st.retry_in_s is not None and st.retry_in_s > 0
        assert st.parse_errors == 1  # the partial line, counted
    finally:
        src.stop()
    accel = concat(batches, "accel_raw")
    np.testing.assert_array_equal(accel[:, 0], np.arange(500))
    t = concat(batches, "t_s")
    assert np.all(np.diff(t) > 0) and t[0] >= 0


def test_pty_garbage_nul_non_utf8_and_a_megabyte_line(pty_pair):
    path, fds = pty_pair
    rng = np.random.default_rng(4)
    src = SerialSource(path, max_line=4096)
    src.start()
    try:
        noise = bytes(rng.integers(0, 256, 20_000, dtype=np.uint8)).replace(b"\n", b"")
        os.write(fds["master"], lsm6_line(0) + b"\x00\x00\xff\xfe\r\n")
        for i in range(0, len(noise), 4096):
            os.write(fds["master"], noise[i : i + 4096])
        os.write(fds["master"], b"\n")
        big = b"7" * (1 << 20)
        for i in range(0, len(big), 1 << 14):
            os.write(fds["master"], big[i : i + (1 << 14)])
        os.write(fds["master"], b"\r\n" + b"".join(lsm6_line(i) for i in range(1, 11)))
        batches = collect(src, 11)
        wait_until(lambda: src.stats.bytes >= 1 << 20, what="all bytes")
    finally:
        src.stop()
    st = src.stats
    np.testing.assert_array_equal(concat(batches, "accel_raw")[:, 0], np.arange(11))
    assert st.samples == 11
    assert st.parse_errors >= 3  # NUL/non-UTF-8 line, 20 kB noise (overlong), 1 MB line
    assert src._framer.pending == 0  # nothing of the long line held


def test_port_missing_says_so():
    src = SerialSource("/dev/ttyDOES_NOT_EXIST0")
    with pytest.raises(DataError, match="no such port.*--list-ports"):
        src.start()
    assert src.stats.state == "closed"


def test_port_busy_says_so(pty_pair):
    path, _ = pty_pair
    holder = serial.Serial(path, exclusive=True)
    try:
        with pytest.raises(DataError, match="port busy"):
            SerialSource(path).start()
    finally:
        holder.close()


def test_permission_and_refused_messages():
    # pyserial raises SerialException(errno, text) for a device we may not open
    exc = serial.SerialException(errno.EACCES, "could not open port /dev/ttyACM0: [Errno 13]")
    msg = describe_open_error("/dev/ttyACM0", exc)
    assert "permission denied" in msg and "sudo usermod -aG dialout $USER" in msg
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(DataError, match="connection refused"):
        SerialSource(f"socket://127.0.0.1:{port}").start()


class LineServer:
    """A local TCP 'device' that can be stopped and restarted on the same port."""

    def __init__(self, port: int = 0):
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        self.client = None
        self.accepted = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        try:
            self.client, _ = self.sock.accept()
            self.accepted.set()
        except OSError:
            pass

    def send(self, data: bytes):
        assert self.accepted.wait(10), "no client connected"
        self.client.sendall(data)

    def stop(self):
        if self.client is not None:
            self.client.close()
        self.sock.close()


def test_socket_server_restart_reconnects_and_loses_nothing():
    server = LineServer()
    src = SerialSource(f"socket://127.0.0.1:{server.port}")
    src.start()
    batches = []
    try:
        server.send(b"".join(lsm6_line(i) for i in range(300)))
        batches += collect(src, 300)
        server.stop()  # device gone
        wait_until(lambda: src.stats.state == "lost", what="state lost")
        server = LineServer(server.port)  # device back
        wait_until(lambda: src.stats.state == "streaming", what="reconnect")
        server.send(b"".join(lsm6_line(i) for i in range(300, 600)))
        batches += collect(src, 300)
        st = src.stats
    finally:
        src.stop()
        server.stop()
    assert st.reconnects == 1 and st.samples == 600 and st.dropped == 0
    np.testing.assert_array_equal(concat(batches, "accel_raw")[:, 0], np.arange(600))
    assert np.all(np.diff(concat(batches, "t_s")) > 0)


def test_full_queue_counts_dropped():
    src = SerialSource("loop://", max_queue=10)
    src.start()
    try:
        src.write(b"".join(lsm6_line(i) for i in range(50)))
        wait_until(lambda: src.stats.lines == 50, what="50 lines")
        batch = src.read_batch(0.05)
    finally:
        src.stop()
    assert len(batch) == 10 and src.stats.dropped == 40
    assert "queue full" in src.stats.last_error


def test_silent_device_and_garbage_only_device_are_reported(pty_pair):
    path, fds = pty_pair
    src = SerialSource(path, silent_after_s=0.2)
    src.start()
    try:
        wait_until(lambda: src.stats.warning is not None, what="silence warning")
        assert "printed nothing" in src.stats.warning
        os.write(fds["master"], b"\xf0\x9f\xff\r\n" * 50)  # what a wrong baud rate looks like
        wait_until(lambda: src.stats.parse_errors == 50, what="50 bad lines")
        # a board at the wrong baud rate keeps printing garbage: keep writing it until the
        # warning shows (a single burst leaves only a silent_after_s window for it before
        # "printed nothing" applies again, which a loaded machine can miss)
        deadline = time.monotonic() + 10.0
        while "no data lines" not in (src.stats.warning or ""):
            assert time.monotonic() < deadline, "timed out waiting for the no-data warning"
            os.write(fds["master"], b"\xf0\x9f\xff\r\n" * 2)
            time.sleep(0.02)
        assert "--baud" in src.stats.warning
    finally:
        src.stop()


@pytest.mark.skipif(not POLOLU_LOG.exists(), reason=f"shared data absent: {POLOLU_LOG}")
def test_real_log_through_a_pty_gives_one_g(pty_pair):
    path, fds = pty_pair
    src = SerialSource(path, sensor="minimu9v5:accel=2g,gyro=125dps")
    src.start()
    try:
        blob = POLOLU_LOG.read_bytes().replace(b"\n", b"\r\n") + b"\r\n"
        for i in range(0, len(blob), 4096):
            os.write(fds["master"], blob[i : i + 4096])
        batches = collect(src, 3653)
    finally:
        src.stop()
    accel = concat(batches, "accel_mps2")
    assert accel.shape == (3653, 3) and src.stats.parse_errors == 0
    assert np.linalg.norm(accel[:100].mean(axis=0)) == pytest.approx(9.81, abs=0.1)


def test_by_id_links_map_devices_to_stable_names(tmp_path):
    dev = tmp_path / "ttyACM7"
    dev.write_text("")
    by_id = tmp_path / "by-id"
    by_id.mkdir()
    (by_id / "usb-Pololu_Corporation_MinIMU-9-if00").symlink_to(dev)
    links = _by_id_links(str(by_id))
    assert links == {str(dev.resolve()): str(by_id / "usb-Pololu_Corporation_MinIMU-9-if00")}


def test_list_ports_command_runs_without_hardware():
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--list-ports"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    ports = list_ports()
    if ports:
        assert ports[0].device in proc.stdout
    else:
        assert "no serial ports found" in proc.stderr


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # pyserial's rfc2217 uses setDaemon
def test_rfc2217_url_through_a_local_telnet_server():
    """rfc2217:// against pyserial's own RFC 2217 PortManager on a local socket."""
    import serial.rfc2217

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    go, done = threading.Event(), threading.Event()
    blob = b"".join(lsm6_line(i) for i in range(200))

    def serve():
        conn, _ = srv.accept()
        conn.settimeout(0.05)
        lock = threading.Lock()

        class Out:
            def write(self, data):
                with lock:
                    conn.sendall(data)

        out = Out()
        manager = serial.rfc2217.PortManager(serial.serial_for_url("loop://"), out)
        sent = False
        while not done.is_set():
            try:
                data = conn.recv(1024)
            except TimeoutError:
                data = None
            if data == b"":
                break
            if data:
                for _ in manager.filter(data):  # negotiation; the client sends no data
                    pass
            if go.is_set() and not sent:
                out.write(b"".join(manager.escape(blob)))
                sent = True
        conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    src = SerialSource(f"rfc2217://127.0.0.1:{srv.getsockname()[1]}", baud=9600)
    try:
        src.start()  # returns once the port is open (negotiated, input purged)
        go.set()
        batches = collect(src, 200)
    finally:
        src.stop()
        done.set()
        thread.join(timeout=10)
        srv.close()
    np.testing.assert_array_equal(concat(batches, "accel_raw")[:, 0], np.arange(200))
    assert src.stats.parse_errors == 0


def test_start_with_retry_waits_for_the_device():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    src = SerialSource(f"socket://127.0.0.1:{port}")
    src.start(retry=True)  # nothing listens yet: no exception, keeps trying
    server = None
    try:
        st = src.stats
        assert st.state == "connecting" and "connection refused" in st.last_error
        server = LineServer(port)
        wait_until(lambda: src.stats.state == "streaming", what="first connect")
        server.send(b"".join(lsm6_line(i) for i in range(50)))
        batches = collect(src, 50)
        st = src.stats
    finally:
        src.stop()
        if server is not None:
            server.stop()
    assert st.samples == 50 and st.reconnects == 0
    np.testing.assert_array_equal(concat(batches, "accel_raw")[:, 0], np.arange(50))
