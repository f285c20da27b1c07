"""The first data line after a connect is never dropped: 50 connects in a row, over
socket:// (a TCP board that prints a banner then data at 500 Hz the moment a client
connects) and over a pty (a board that starts printing as soon as the port is opened).

pyserial empties the input at ``open()`` (``reset_input_buffer`` / ``tcflush``); a
board that answers the connect at once loses its banner and first lines to that
flush unless ``SerialSource`` keeps them.
"""

import os
import select
import socket
import threading
import time
import tty

from imu_tui.io.serial_source import SerialSource

CONNECTS = 50
RECONNECTS = 20  # through one source's retry loop (pyserial's close waits 0.3 s each)
RATE_HZ = 500.0
BANNER = b"IMU board ready (LSM6DS33 + LIS3MDL)\r\n"


def board_line(i: int) -> bytes:
    """Line i of the board: ax counts = i, so the first sample received names its line."""
    return b"A: %6d %6d %6d    G: %6d %6d %6d\r\n" % (i, 3, 16384, 1, -2, 3)


def stream(write, stop: threading.Event, banner: bool = True) -> None:
    """The board: the banner at once, then lines 0, 1, ... at RATE_HZ until stopped."""
    if banner:
        write(BANNER)
    t0 = time.monotonic()
    i = 0
    while not stop.is_set():
        due = int((time.monotonic() - t0) * RATE_HZ) + 1
        if due > i:
            write(b"".join(board_line(k) for k in range(i, due)))
            i = due
        time.sleep(0.001)


def first_sample(src: SerialSource, timeout: float = 10.0):
    """(ax of the first sample, messages before it) read from a started source."""
    messages: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        b = src.read_batch(0.05)
        messages += b.messages
        if len(b):
            return int(b.accel_raw[0, 0]), messages
    raise AssertionError("no sample within the timeout")


class TcpBoard:
    """A TCP 'board' that streams to each client from the moment it connects."""

    def __init__(self):
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.url = f"socket://127.0.0.1:{self.server.getsockname()[1]}"
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            ready, _, _ = select.select([self.server], [], [], 0.05)
            if not ready:
                continue
            client, _ = self.server.accept()
            client.sendall(BANNER)  # the moment the client is connected
            done = threading.Event()

            def watch(c=client, d=done):  # the client hung up: stop this stream
                try:
                    while c.recv(4096):
                        pass
                except OSError:
                    pass
                d.set()

            threading.Thread(target=watch, daemon=True).start()
            try:
                stream(client.sendall, done, banner=False)
            except OSError:
                pass
            client.close()

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.server.close()


def test_socket_first_line_kept_over_50_connects():
    board = TcpBoard()
    try:
        results = []
        for _ in range(CONNECTS):
            src = SerialSource(board.url)
            src.start()
            try:
                results.append(first_sample(src))
            finally:
                src.stop()
    finally:
        board.close()
    firsts = [ax for ax, _ in results]
    assert firsts == [0] * CONNECTS, f"first data line lost on {sum(f != 0 for f in firsts)}"
    assert all(m[:1] == [BANNER.decode().strip()] for _, m in results)


def test_socket_reconnects_keep_the_first_line_after_each():
    """One source, the link dropped by the board after 0.05 s, RECONNECTS times: after
    each reconnect the stream restarts at line 0 and that line is received."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    url = f"socket://127.0.0.1:{server.getsockname()[1]}"
    src = SerialSource(url)
    got: list[int] = []

    def serve():
        for _ in range(RECONNECTS):
            client, _ = server.accept()
            stop = threading.Event()
            threading.Timer(0.05, stop.set).start()  # 0.05 s of lines, then unplug
            stream(client.sendall, stop)
            client.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    src.start(retry=True)
    try:
        deadline = time.monotonic() + 120
        prev = None
        while (len(got) < RECONNECTS or t.is_alive()) and time.monotonic() < deadline:
            b = src.read_batch(0.05)
            for ax in b.accel_raw[:, 0].astype(int):
                if ax == 0 or prev is None or ax < prev:
                    got.append(int(ax))
                prev = int(ax)
        reconnects = src.stats.reconnects
    finally:
        src.stop()
        server.close()
    assert got == [0] * RECONNECTS and reconnects == RECONNECTS - 1


def test_pty_first_line_kept_over_50_opens():
    """A board behind a pty starts printing the moment the port is opened (the pty
    master sees the slave's open as its hang-up ending)."""
    firsts = []
    for _ in range(CONNECTS):
        master, slave = os.openpty()
        tty.setraw(slave)
        path = os.ttyname(slave)
        os.close(slave)  # nobody holds the port: the master reads hang-up until it is opened
        stop = threading.Event()

        def board(m=master, s=stop):
            poll = select.poll()
            poll.register(m, select.POLLHUP)
            while not s.is_set():  # wait for the open: POLLHUP clears
                if not any(ev & select.POLLHUP for _, ev in poll.poll(0)):
                    break
            stream(lambda data: os.write(m, data), s)

        th = threading.Thread(target=board, daemon=True)
        th.start()
        src = SerialSource(path)
        src.start()
        try:
            firsts.append(first_sample(src)[0])
        finally:
            stop.set()
            th.join(5)
            src.stop()
            os.close(master)
    assert firsts == [0] * CONNECTS, f"first data line lost on {sum(f != 0 for f in firsts)}"


def test_connect_mid_line_of_a_streaming_csv_board_locks_the_right_layout():
    """A TCP bridge that was streaming before the client came: the first bytes start
    inside a line, and the cut line ``9.810,0.001,0.002,0.003`` has 4 numbers
    (t, a) where the stream has 7 (t, a, g). The stream must lock to 7 and the cut
    line must not become a sample."""
    line = b"%d.00,0.100,-0.200,9.810,0.001,0.002,0.003\r\n"
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    url = f"socket://127.0.0.1:{server.getsockname()[1]}"

    read_all = threading.Event()  # the client has what it waits for: the bridge may close

    def serve():
        client, _ = server.accept()
        first = line % 0
        cut = first[first.index(b"9.810") :]  # the bridge forwards from mid-line
        client.sendall(cut + b"".join(line % k for k in range(1, 200)))
        read_all.wait(10)
        client.close()

    threading.Thread(target=serve, daemon=True).start()
    src = SerialSource(url)
    src.start()
    got = []
    try:
        deadline = time.monotonic() + 10
        while sum(len(b) for b in got) < 199 and time.monotonic() < deadline:
            got.append(src.read_batch(0.05))
        st = src.stats
    finally:
        read_all.set()
        src.stop()
        server.close()
    import numpy as np

    accel = np.concatenate([b.accel_raw for b in got])
    gyro = np.concatenate([b.gyro_raw for b in got])
    assert accel.shape[0] == 199, st
    np.testing.assert_allclose(accel, np.tile([0.1, -0.2, 9.81], (199, 1)))
    np.testing.assert_allclose(gyro, np.tile([0.001, 0.002, 0.003], (199, 1)))
    assert st.parse_errors == 1
