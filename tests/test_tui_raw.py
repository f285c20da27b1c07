"""The raw view and the send line, against boards served on local TCP sockets
(the emulator, or a small echoing board here), read through pyserial's
``socket://`` as a device would be."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest
from test_tui_app import _args, press, status_text, wait_for  # (tests/ is on sys.path)

from imu_tui.io.emulator import LineFormatter
from imu_tui.simulation import Simulator
from imu_tui.tui.app import ImuApp
from imu_tui.tui.demo import EmulatorServer
from imu_tui.tui.widgets.plots import CountingPlot


class EchoBoard:
    """A board on 127.0.0.1 that prints LSM6 lines at 100 Hz, keeps every byte it
    receives, and answers each received line with ``echo <line>``."""

    def __init__(self) -> None:
        self.received = bytearray()
        self._srv = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self._srv.getsockname()[1]}"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        conn, _ = self._srv.accept()
        conn.settimeout(0.05)
        sim, fmt = Simulator("bench", rate_hz=100.0, seed=1), LineFormatter("lsm6", 100.0)
        pending = b""
        with conn:
            while not self._stop.is_set():
                try:
                    conn.sendall(b"".join(fmt.lines(sim.next(5))))
                except OSError:  # the app disconnected
                    return
                try:
                    data = conn.recv(4096)
                except TimeoutError:
                    data = b""
                if data:
                    self.received += data
                    pending += data
                    while b"\n" in pending:
                        line, pending = pending.split(b"\n", 1)
                        conn.sendall(b"echo " + line.strip() + b"\r\n")

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self._srv.close()


async def test_send_line_reaches_the_board_with_its_ending_and_shows_in_the_raw_lines(tmp_path):
    board = EchoBoard()
    app = ImuApp(_args("--port", board.url), recordings=tmp_path, list_ports=list, redraw_hz=2)
    try:
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: app.samples_seen > 20, "samples")
            await press(pilot, "s")  # the Raw tab's send line, focused
            line = app.query_one("#send-line")
            assert app.focused is line and app.view == "raw"
            app.query_one("#line-ending").value = "CRLF"
            line.value = "hello"
            await press(pilot, "enter")
            await wait_for(pilot, lambda: bytes(board.received) == b"hello\r\n", "the bytes")
            assert line.value == ""
            dialog = app.query_one("#dialog")
            await wait_for(pilot, lambda: "← echo hello" in str(dialog.render()), "the answer")
            assert "→ hello␍⏎" in str(dialog.render())
            # no ending: the bytes as typed
            app.query_one("#line-ending").value = "none"
            line.value = "AT"
            await press(pilot, "enter")
            await wait_for(pilot, lambda: bytes(board.received).endswith(b"AT"), "AT")
            assert bytes(board.received) == b"hello\r\nAT"
            # nothing to send to: said so, nothing written
            await press(pilot, "escape", "c")
            assert not app.connected
            line.value = "lost"
            line.focus()
            await press(pilot, "enter")
            assert "not connected" in status_text(app)
            assert bytes(board.received) == b"hello\r\nAT"
    finally:
        board.stop()


async def test_raw_view_plots_what_arrived_at_1666_hz(tmp_path):
    srv = EmulatorServer("static", rate_hz=1666.0, seed=4).start()
    args = _args("--port", srv.url, "--raw")
    app = ImuApp(args, recordings=tmp_path, list_ports=list, redraw_hz=2)
    try:
        async with app.run_test(size=(80, 24)) as pilot:
            assert app.view == "raw" and app.query_one("#tabs").active == "tab-raw"
            await press(pilot, "r")
            await wait_for(pilot, lambda: app.recorder.rows > 5000, "3 s recorded")
            await press(pilot, "r")
            await wait_for(pilot, lambda: app.raw.total >= app.recorder.rows, "the raw rows")
            # the buffers hold the longest window at this rate
            assert app.raw.capacity == app.table.capacity == app.buffer_rows
            assert (
                app.buffer_rows >= 0.95 * 1666 * 120 and app.engine.history_rows == app.buffer_rows
            )
            plot = app.query_one("#plot-accel", CountingPlot)
            await wait_for(pilot, lambda: getattr(plot, "rendered", 0) > 1, "raw frames")
            # the buffer holds the recorded samples, as recorded (float32 in the buffer)
            rec = np.genfromtxt(app.recorder.path, delimiter=",", names=True)
            t = app.raw.t
            n = rec.shape[0]
            # the recording's clock starts at its first row: find that row in the buffer
            # by its samples (20 in a row, every accel and gyro value)
            head = np.column_stack([rec[c][:20] for c in ("ax_mps2", "ay_mps2", "gz_radps")])
            cols = np.column_stack([app.raw.column(c) for c in ("ax", "ay", "gz")])
            starts = [
                k
                for k in range(len(t) - n + 1)
                if np.allclose(cols[k : k + 20], head, rtol=1e-6, atol=1e-9)
            ]
            assert len(starts) == 1, starts
            i = starts[0]
            np.testing.assert_allclose(t[i : i + n] - t[i], rec["t_s"] - rec["t_s"][0], atol=2e-6)
            for col in ("ax", "ay", "az", "gx", "gy", "gz"):
                csv = rec[f"{col}_mps2" if col[0] == "a" else f"{col}_radps"]
                np.testing.assert_allclose(app.raw.column(col)[i : i + n], csv, rtol=1e-6)
            a = np.column_stack([rec[f"a{c}_mps2"] for c in "xyz"])
            norm = app.raw.column("a_norm")[i : i + n]
            np.testing.assert_allclose(norm, np.linalg.norm(a, axis=1), rtol=1e-6)
            # the board lies still, flat: |a| is what its (uncalibrated) sensor reads of g
            sensor = srv.sim.sensor
            at_rest = sensor.accel_matrix() @ np.array([0.0, 0.0, 9.80665]) + sensor.vec(
                "bias_mps2"
            )
            assert float(np.median(norm)) == pytest.approx(np.linalg.norm(at_rest), abs=0.02)
            legend = str(app.query_one("#legend-accel").render())
            assert all(name in legend for name in ("ax", "ay", "az", "|a|"))
            assert "gz" in str(app.query_one("#legend-gyro").render())
            await press(pilot, "v")  # back to the estimates
            assert app.view == "estimates" and app.query_one("#views").current == "plots"
            vel = app.query_one("#plot-velocity", CountingPlot)
            await wait_for(pilot, lambda: getattr(vel, "rendered", 0) > 0, "the velocity plot")
    finally:
        srv.stop()
