"""Pilot tests of the TUI against a board served over a local TCP socket.

The "board" is the project's emulator (the simulator's stream printed as the
Pololu LSM6 sketch prints it, ``A: ax ay az    G: gx gy gz``) served on
127.0.0.1 in a thread; the app reads it through pyserial's ``socket://`` (the
real serial path). Stopping the server is an unplug; starting it again on the
same port is a re-plug.
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from imu_tui.cli import build_parser
from imu_tui.simulation import Motion, Simulator
from imu_tui.tui.app import ImuApp
from imu_tui.tui.demo import EmulatorServer
from imu_tui.tui.screens.wizard import WizardScreen
from imu_tui.tui.sources import REPLAY_CHUNK_ROWS
from imu_tui.tui.widgets.plots import CountingPlot
from imu_tui.tui.widgets.status import StatusBar

DEADLINE_S = 20.0


def _args(*argv: str):
    return build_parser().parse_args(list(argv))


async def wait_for(pilot, predicate, what: str, timeout: float = DEADLINE_S) -> None:
    """Poll the app (letting it run) until predicate() is true."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await pilot.pause(0.05)


async def press(pilot, *keys: str) -> None:
    """Press keys one by one through the app's own key path, each handled before
    the next. (Pilot.press waits for the process to go idle, which a streaming
    app never is: up to 2 s per key.)"""
    for key in keys:
        handled = asyncio.Event()
        pilot.app.simulate_key(key)
        pilot.app.call_later(handled.set)  # runs after the key on the app's queue
        await asyncio.wait_for(handled.wait(), DEADLINE_S)
        await pilot.pause(0.05)  # and what the key posted to widgets


async def settled(pilot, value, what: str, quiet_s: float = 0.3) -> None:
    """Poll until value() stays the same for ``quiet_s`` s (batches in flight
    when a key took effect have arrived); fails if it never does."""
    deadline = time.monotonic() + DEADLINE_S
    last, since = value(), time.monotonic()
    while time.monotonic() - since < quiet_s:
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what} to settle")
        await pilot.pause(0.05)
        now = value()
        if now != last:
            last, since = now, time.monotonic()


def status_text(app) -> str:
    return str(app.query_one(StatusBar).render())


def stop_and_go_server(seed: int) -> EmulatorServer:
    """A started emulator of the bench with a short rest, short strokes and 2.5-3 s
    stops: moving and still within seconds."""
    motion = Motion(rest_s=1.0, stop_s=(2.5, 3.0), stroke_speed_mps=(0.3, 0.4))
    sim = Simulator("bench", 100.0, seed, motion=motion)
    return EmulatorServer(rate_hz=100.0, seed=seed, simulator=sim).start()


@pytest.fixture
def server():
    srv = EmulatorServer(rate_hz=100.0).start()
    yield srv
    srv.stop()


async def test_connects_over_socket_and_plots_update(server, tmp_path):
    app = ImuApp(_args("--port", server.url), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: len(app.table) > 120, "estimates in the plot buffer")
        plot = app.query_one("#plot-velocity", CountingPlot)
        frames = getattr(plot, "rendered", 0)
        redraws = app.redraws
        await wait_for(pilot, lambda: app.redraws >= redraws + 2, "two more redraws")
        await wait_for(pilot, lambda: getattr(plot, "rendered", 0) > frames, "a new frame")
        assert "streaming" in status_text(app)
        for col in ("v_meas_x_mps", "v_kf_x_mps", "v_afkf1_x_mps", "lambda_afkf2_y"):
            assert np.isfinite(app.table.column(col)).all(), col
        assert np.all(app.table.column("lambda_afkf1_x") >= 1.0)
        # one message per batch, never per sample
        assert app.samples_seen > 2 * app.batches_seen
        await press(pilot, "a")
        assert app.settings.axis == "y"
        lower = app.query_one("#plot-lambda", CountingPlot)
        before = getattr(lower, "rendered", 0)
        await press(pilot, "n")  # the bottom plot shows NIS now
        assert app.lower_plot == "nis"
        await wait_for(pilot, lambda: getattr(lower, "rendered", 0) > before, "the NIS plot")
        await press(pilot, "x")
        assert app.window_s == 30.0 and app.query_one("#window").value == 30
        # the raw lines as the board printed them
        app.query_one("#show-raw").value = True
        raw = app.query_one("#raw-lines")
        await wait_for(pilot, lambda: raw.display and "A:" in str(raw.render()), "raw lines")


async def test_switching_filters_and_model_error_rebuilds_the_pipeline(tmp_path):
    server = EmulatorServer(rate_hz=100.0, seed=2).start()
    # plots at 2 Hz: less CPU, so the Pilot's key presses find the app idle sooner
    app = ImuApp(_args("--port", server.url), recordings=tmp_path, list_ports=list, redraw_hz=2)
    try:
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_for(pilot, lambda: len(app.table) > 50, "first estimates")
            gen = app.engine.generation
            await press(pilot, "e")  # none -> wrong Φ
            assert app.settings.error == "phi" and app.engine.generation == gen + 1
            assert app.engine._pipe.config.model.error.phi == pytest.approx(0.9)
            await wait_for(pilot, lambda: len(app.table) > 50, "estimates with the wrong model")
            await press(pilot, "e")  # -> Q too small
            assert app.engine._pipe.config.model.error.q == pytest.approx(1e-4)
            # keyboard only: the filter tab, then space on the ffkf checkbox
            await press(pilot, "f")
            assert app.focused.id == "use-kf"
            await press(pilot, "tab", "space")
            all4 = ("kf", "ffkf", "afkf1", "afkf2")
            await wait_for(pilot, lambda: app.settings.filters == all4, "ffkf switched on")
            assert app.engine._pipe.config.labels == ("kf", "ffkf", "afkf1", "afkf2")
            await wait_for(
                pilot,
                lambda: len(app.table) > 50 and np.isfinite(app.table.column("v_ffkf_x_mps")).all(),
                "ffkf estimates",
            )
            # a bad q is refused with a message, the running settings stay
            before = app.settings
            q_input = app.query_one("#set-q")
            q_input.value = "-1"
            q_input.focus()
            await press(pilot, "enter")
            await wait_for(pilot, lambda: "--q" in status_text(app), "the refusal")
            assert app.settings == before
            # the problem stays while its cause does, then goes with it
            await press(pilot, "escape", "z")
            assert "--q" in status_text(app) and "velocities reset" in app.problems.lines()[-1]
            q_input.value = "1"
            q_input.focus()
            await press(pilot, "enter")
            await wait_for(pilot, lambda: "--q" not in status_text(app), "the refusal cleared")
            await wait_for(pilot, lambda: len(app.table) > 0, "estimates after the first reset")
            t_before = float(app.table.t[-1])
            await press(pilot, "escape", "z")  # reset: velocities restart from zero
            assert "velocities reset" in status_text(app)
            await wait_for(pilot, lambda: len(app.table) > 0, "estimates after the reset")
            assert app.table.t[0] > t_before
            assert app.table.column("v_meas_x_mps")[0] == 0.0
    finally:
        server.stop()


async def test_losing_and_regaining_the_link(tmp_path):
    srv = EmulatorServer(rate_hz=100.0).start()
    app = ImuApp(_args("--port", srv.url), recordings=tmp_path, list_ports=list)
    try:
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: app.samples_seen > 100, "samples")
            await press(pilot, "r")  # record across the loss
            await wait_for(pilot, lambda: app.recorder.rows > 50, "rows recorded")
            srv.stop()  # unplug
            await wait_for(pilot, lambda: "lost" in status_text(app), "the loss to show")
            assert "link lost" in status_text(app)
            before = app.samples_seen
            rows = app.recorder.rows
            srv.start()  # plug back in on the same port
            await wait_for(pilot, lambda: app.samples_seen > before + 100, "samples again")
            await wait_for(pilot, lambda: "lost" not in status_text(app), "the loss to clear")
            assert app.recorder.rows > rows
            await press(pilot, "r")
            path = app.recorder.path
            assert path is not None and path.exists()
            lines = path.read_text().splitlines()
            assert len(lines) == 1 + app.recorder.rows
            t = np.array([float(x.split(",")[0]) for x in lines[1:]])
            assert np.all(np.diff(t) > 0)
            meta = json.loads(Path(str(path) + ".meta.json").read_text())
            assert meta["port"] == srv.url
    finally:
        srv.stop()


async def test_unreachable_port_and_garbage_keep_the_app_up(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        dead = s.getsockname()[1]
    app = ImuApp(
        _args("--port", f"socket://127.0.0.1:{dead}"), recordings=tmp_path, list_ports=list
    )
    async with app.run_test(size=(80, 24)) as pilot:
        # refused at start: retried with backoff, visibly, and cancellable
        await wait_for(pilot, lambda: "refused" in status_text(app), "the open error")
        await wait_for(pilot, lambda: "retrying in" in status_text(app), "the retry")
        assert app.connected and app.samples_seen == 0
        await press(pilot, "c")  # cancel
        assert not app.connected and "retrying" not in status_text(app)
        await press(pilot, "c")  # again, and the board comes up on that port meanwhile
        await wait_for(pilot, lambda: "retrying in" in status_text(app), "the retry again")
        late = EmulatorServer(rate_hz=100.0, port=dead).start()
        try:
            await wait_for(pilot, lambda: app.samples_seen > 20, "samples once it listens")
            # the stale open error has gone with its cause
            await wait_for(pilot, lambda: "refused" not in status_text(app), "the error gone")
            assert "streaming" in status_text(app) and "⚠" not in status_text(app)
            assert any("refused" in line for line in app.problems.lines())  # in the log
        finally:
            late.stop()
        # the same app connects to a board at the wrong baud rate (garbage bytes),
        # Enter in the URL field connecting
        bad = EmulatorServer(garbage=1.0).start()
        try:
            url = app.query_one("#url")
            url.value = bad.url
            url.focus()
            await press(pilot, "enter")
            assert app.focused is None
            await wait_for(
                pilot,
                lambda: app.stats is not None and app.stats.parse_errors > 0,
                "parse errors counted",
            )
            await wait_for(
                pilot, lambda: "baud" in status_text(app).lower(), "a baud hint", timeout=10
            )
            # (a flipped bit can leave a line readable: most are not)
            assert app.stats.parse_errors > app.samples_seen and app.is_running
        finally:
            bad.stop()


async def test_six_position_wizard_on_a_simulated_capture(tmp_path):
    """The wizard on a replayed simulated six-position capture (8 s per pose, ×20)."""
    from imu_tui.io.recording import RecordingWriter
    from imu_tui.simulation import simulate

    rec = simulate("six-position", duration_s=62.0, rate_hz=100.0, seed=4)
    path = tmp_path / "six.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5"}) as w:
        w.write(rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    sensor = Simulator("six-position", seed=4).sensor  # the truth behind the file
    args = _args("--replay", str(path), "--speed", "20")
    app = ImuApp(args, connect=False, recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await press(pilot, "w")  # the wizard first, then start the replay
        assert isinstance(app.screen, WizardScreen)
        wiz = app.screen
        await press(pilot, "escape")
        assert app._wizard is None
        await press(pilot, "w")
        wiz = app.screen
        await press(pilot, "enter")  # before 6/6: stays, and says why
        assert isinstance(app.screen, WizardScreen)
        said = str(wiz.query_one("#wiz-result").render())
        assert "0/6 so far" in said and "+x" in said and "-z" in said, said
        app.action_connect()
        await wait_for(pilot, lambda: wiz.result is not None or wiz.error, "six poses", 30)
        assert wiz.error is None
        text = wiz.result_text()
        assert "residual per pose" in text and all(p in text for p in ("+x", "-y", "+z"))
        await press(pilot, "enter")
        assert not isinstance(app.screen, WizardScreen)
        cal = app.engine.calibration
        assert cal is not None and cal.kind == "six-position"
        np.testing.assert_allclose(cal.bias_array, sensor.vec("bias_mps2"), atol=6e-3)
        assert app.engine.apply_calibration
        assert app.engine._pipe.config.calibration is cal
        cal_path = tmp_path / "cal.json"
        app.query_one("#cal-path").value = str(cal_path)
        app.query_one("#cal-save").press()
        await wait_for(pilot, cal_path.exists, "the calibration file")
        assert json.loads(cal_path.read_text())["kind"] == "six-position"
        # load it back: the same numbers
        app.query_one("#cal-load").press()
        await wait_for(pilot, lambda: app.engine.calibration is not cal, "the loaded calibration")
        np.testing.assert_array_equal(app.engine.calibration.bias_array, cal.bias_array)


async def test_bias_capture_progress_and_apply(tmp_path):
    srv = EmulatorServer("static", rate_hz=100.0, seed=6).start()
    app = ImuApp(_args("--port", srv.url), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: app.samples_seen > 0, "samples")
        app.query_one("#capture-seconds").value = "0.5"
        await press(pilot, "b")
        await wait_for(pilot, lambda: app.capture is None, "the capture to end")
        srv.stop()
        cal = app.engine.calibration
        assert cal is not None and cal.kind == "bias-only"
        assert app.query_one("#capture-progress").percentage == pytest.approx(1.0)
        # flat, +z up: the fit's bias is the reading at rest minus g on z
        g = 9.80665
        sensor = srv.sim.sensor
        at_rest = sensor.accel_matrix() @ np.array([0.0, 0.0, g]) + sensor.vec("bias_mps2")
        np.testing.assert_allclose(cal.bias_array, at_rest - [0, 0, g], atol=0.01)
        app.query_one("#cal-apply").value = False
        await wait_for(
            pilot, lambda: app.engine._pipe.config.calibration is None, "calibration off"
        )


async def test_tiny_terminal_keeps_the_app_up(server, tmp_path):
    app = ImuApp(_args("--port", server.url), recordings=tmp_path, list_ports=list, redraw_hz=2)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_for(pilot, lambda: len(app.table) > 50, "estimates")
        await pilot.resize_terminal(40, 12)
        await wait_for(
            pilot,
            lambda: app.screen.has_class("-narrow") and app.screen.has_class("-short"),
            "the narrow, short layout",
        )
        assert not app.query_one("#side").display or app.query_one("#side").size.width == 0
        n = app.samples_seen
        await wait_for(pilot, lambda: app.samples_seen > n + 50, "data still flowing")
        await press(pilot, "question_mark")
        await pilot.pause(0.1)
        await press(pilot, "escape")
        await pilot.resize_terminal(80, 24)
        await wait_for(pilot, lambda: app.query_one("#side").display, "the side panel back")
        assert app.is_running


async def test_replay_with_pause_and_a_malformed_file(tmp_path, monkeypatch):
    pytest.importorskip("imu_tui.io.table", reason="table reader not built yet")
    from imu_tui.io.recording import RecordingWriter
    from imu_tui.simulation import simulate

    rec = simulate("bench", duration_s=20.0, rate_hz=100.0, seed=5)
    path = tmp_path / "bench.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5"}) as w:
        w.write(rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    lines = path.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad_line = 301  # file line (the header is line 1)
    lines[bad_line - 1] = lines[bad_line - 1].replace(",", ",oops,", 1)
    bad.write_text("\n".join(lines) + "\n")

    class FakeClock:  # real time plus a jump the test makes
        offset = 0.0

        def __call__(self) -> float:
            return time.monotonic() + self.offset

    clock = FakeClock()
    import imu_tui.tui.app as app_module
    from imu_tui.tui.sources import ReplaySource

    def replay_with_fake_clock(args, url=None):
        return ReplaySource(args.replay, speed=args.speed, clock=clock)

    monkeypatch.setattr(app_module, "make_source", replay_with_fake_clock)
    app = ImuApp(_args("--replay", str(path), "--speed", "4"), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await wait_for(pilot, lambda: app.samples_seen > 100, "replayed samples")
        await press(pilot, "p")
        await settled(pilot, lambda: app.samples_seen, "the paused replay")
        n = app.samples_seen
        assert n < 2000  # stopped before the end of the file (5 s at ×4)
        clock.offset += 100.0  # 100 s pass while paused: the replay clock must stand
        await settled(pilot, lambda: app.samples_seen, "the paused replay, 100 s later")
        assert app.samples_seen == n
        await press(pilot, "p")
        await wait_for(pilot, lambda: app.samples_seen == 2000, "the whole file")
        await wait_for(pilot, lambda: "finished" in status_text(app), "the end")

    monkeypatch.undo()
    app = ImuApp(_args("--replay", str(bad), "--speed", "20"), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await wait_for(pilot, lambda: f"bad.csv:{bad_line}" in status_text(app), "file:line")
        assert app.is_running
        # the rows before the bad line's chunk were replayed, none after it
        good = bad_line - 2  # data rows before the bad line
        assert good - REPLAY_CHUNK_ROWS < app.samples_seen <= good


async def test_a_serial_device_that_vanishes(tmp_path):
    """A pty stands for a USB serial device: closing it is an unplug, and its
    /dev/pts path disappears (the port vanishes)."""
    import os
    import threading
    import tty

    from imu_tui.io.emulator import LineFormatter

    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    sim, fmt = Simulator("bench", rate_hz=100.0, seed=8), LineFormatter("lsm6", 100.0)
    stop = threading.Event()

    def board() -> None:
        while not stop.is_set():
            try:
                os.write(master, b"".join(fmt.lines(sim.next(5))))
            except OSError:
                return
            time.sleep(0.05)

    writer = threading.Thread(target=board, daemon=True)
    writer.start()
    from imu_tui.io.serial_source import PortInfo

    ports = [PortInfo(path, description="test board")]
    app = ImuApp(_args(), recordings=tmp_path, list_ports=lambda: ports, redraw_hz=2)
    try:
        async with app.run_test(size=(80, 24)) as pilot:
            await press(pilot, "c")  # nothing chosen yet
            assert "no port" in status_text(app) and not app.connected
            app.query_one("#ports").value = path  # pick it from the list
            await press(pilot, "c")
            await wait_for(pilot, lambda: app.samples_seen > 50, "samples from the pty")
            await press(pilot, "r")
            await wait_for(pilot, lambda: app.recorder.rows > 20, "rows recorded")
            stop.set()
            writer.join(5)
            os.close(slave)
            os.close(master)  # unplugged: the path is gone
            await wait_for(pilot, lambda: "lost" in status_text(app), "the loss to show")
            assert "link lost" in status_text(app) and app.is_running
            rows = app.recorder.rows
            await press(pilot, "r")
            assert app.recorder.path.exists()
            assert len(app.recorder.path.read_text().splitlines()) == 1 + rows
    finally:
        stop.set()


async def test_help_screen_scrolls_by_keyboard(tmp_path):
    app = ImuApp(_args(), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("question_mark")
        box = app.screen.query_one("#help-box")
        assert app.focused is box and box.scroll_y == 0
        await pilot.press("pagedown")
        assert box.scroll_y > 0
        await pilot.press("escape")
        assert app.screen is app._main


async def test_zupt_model_from_the_filter_panel_shows_the_bias(tmp_path):
    from imu_tui.io.recording import RecordingWriter
    from imu_tui.simulation import simulate

    rec = simulate("bench", duration_s=20.0, rate_hz=100.0, seed=9)
    path = tmp_path / "bench.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5"}) as w:
        w.write(rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    app = ImuApp(
        _args("--replay", str(path), "--speed", "5"),
        recordings=tmp_path,
        list_ports=list,
        connect=False,
    )
    async with app.run_test(size=(120, 40)) as pilot:
        app.query_one("#model").value = "zupt"  # as the Select would set it
        await wait_for(pilot, lambda: app.settings.model == "zupt", "the zupt model")
        assert app.engine._pipe.config.model.name == "zupt"
        app.action_connect()
        await press(pilot, "n", "n")
        assert app.lower_plot == "bias"
        await wait_for(pilot, lambda: app.samples_seen >= 2000, "the whole replay")
        bias = app.table.column("bias_afkf1_x_mps2")
        assert np.isfinite(bias).any()
        assert np.isin(app.table.column("still"), [0.0, 1.0]).all()
        await press(pilot, "n")
        assert app.lower_plot == "lambda"
        app.query_one("#model").value = "velocity"
        await wait_for(pilot, lambda: app.settings.model == "velocity", "back to velocity")


async def test_custom_model_error_shows_in_the_filter_panel(tmp_path):
    app = ImuApp(_args("--model-error", "phi=0.8"), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("3")
        assert app.query_one("#model-error").value == "custom"
        await pilot.press("e")  # the presets cycle from there: none first
        assert app.settings.error == "none" and app.engine._pipe.config.model.error.phi == 1.0


async def test_zupt_indicator_turns_still_during_a_stop_of_the_bench_stream(tmp_path):
    from imu_tui.tui.zuptview import MOVING_MARK, STILL_MARK

    srv = stop_and_go_server(3)
    try:
        args = _args("--port", srv.url, "--model", "zupt", "--filter", "kf,afkf1")
        app = ImuApp(args, recordings=tmp_path, list_ports=list, redraw_hz=10.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await press(pilot, "3")  # the filter tab shows the indicator
            info = app.query_one("#zupt-info")
            assert info.display

            def state():
                return None if app.zupt is None else app.zupt.still

            # past the 1 s rest (150 samples at 100 Hz): a stroke, then its stop
            await wait_for(
                pilot,
                lambda: state() is False and app.samples_seen > 150,
                "the indicator: moving (a stroke)",
            )
            assert MOVING_MARK in status_text(app) and MOVING_MARK in str(info.render())
            await wait_for(pilot, lambda: state() is True, "the indicator: still (a stop)")
            view = app.zupt
            assert STILL_MARK in status_text(app) and STILL_MARK in str(info.render())
            assert 0.0 < view.fraction < 1.0  # the window holds a stroke and a stop
            assert set(view.bias_mps2) == {"kf", "afkf1"}
            assert all(np.isfinite(b) and abs(b) < 2.0 for b in view.bias_mps2.values())
            assert f"{view.bias_mps2['kf']:+.4f}" in str(info.render())
            app.query_one("#model").value = "velocity"  # no zupt: no indicator
            await wait_for(pilot, lambda: app.settings.model == "velocity", "the velocity model")
            await wait_for(pilot, lambda: app.zupt is None, "the indicator gone")
            assert not info.display and STILL_MARK not in status_text(app)
    finally:
        srv.stop()


def test_still_band_marks_exactly_the_time_bins_that_hold_a_still_sample():
    from imu_tui.tui.widgets.plots import LivePlots

    class Recorder:
        def scatter(self, x, y, **kw):
            self.x, self.y, self.kw = np.array(x), np.array(y), kw

    t = np.arange(1000) * 0.01  # 10 s at 100 Hz
    still = ((t >= 2.0) & (t < 4.0) | (t >= 7.0) & (t < 8.0)).astype(float)
    still[:50] = np.nan  # not zupt yet: never marked
    p = Recorder()
    LivePlots._shade_still(p, t, still, -0.5, 100)
    width = (t[-1] - t[0]) / 100
    assert p.kw["marker"] == "▁" and np.all(p.y == -0.5)
    # every mark's bin holds a still sample, and every still sample's bin is marked
    for c in p.x:
        near = np.abs(t - c) <= width / 2 + 1e-12
        assert (still[near] == 1).any()
    for ts in t[still == 1]:
        assert np.min(np.abs(p.x - ts)) <= width / 2 + 1e-12
    assert 28 <= len(p.x) <= 32  # 3 s of 9.99 s in 100 bins
    q = Recorder()
    LivePlots._shade_still(q, t, np.zeros_like(t), 0.0, 100)  # nothing still: no band
    assert not hasattr(q, "x")
