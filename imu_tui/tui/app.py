"""The imu-tui Textual app: connection, calibration and filter panels, live plots.

Data flow (one direction, threads talk only through messages)::

    Source (serial / demo / replay) --reader thread (Feeder)--> Engine (Pipeline)
        --> Recorder (CSV) --> DataBatch message (~every 100 ms) --> RingTable
        --> timer (3 Hz default, ≤ 10) --> LivePlots.redraw (decimated to the plot width)

``run(args)`` is the ``imu-tui`` TUI mode (no mode flag, ``--port``, ``--demo``,
``--replay``).
"""

from __future__ import annotations

import argparse
import functools
import math
import time
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Any

from textual import on
from textual.app import App, ComposeResult, ScreenStackError, SystemCommand
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.widgets import (
    Button,
    Checkbox,
    ContentSwitcher,
    Footer,
    Input,
    Select,
    TabbedContent,
    TabPane,
)

from imu_tui.errors import DataError, UsageError
from imu_tui.tui.buffers import RingTable
from imu_tui.tui.capture import StaticCapture
from imu_tui.tui.engine import FILTERS, MODEL_ERRORS, Engine, FilterSettings, series_names
from imu_tui.tui.insview import ins_view
from imu_tui.tui.messages import DataBatch, Seeked, SourceProblem, SourceStatus
from imu_tui.tui.problems import ERROR, HINT, WARNING, Problems
from imu_tui.tui.recorder import Recorder
from imu_tui.tui.screens.help import HelpScreen
from imu_tui.tui.screens.log import LogScreen
from imu_tui.tui.screens.wizard import WizardScreen
from imu_tui.tui.session import Feeder
from imu_tui.tui.sources import make_source
from imu_tui.tui.widgets.calibration import CalibrationPanel
from imu_tui.tui.widgets.connection import ConnectionPanel
from imu_tui.tui.widgets.filters import WINDOWS_S, FilterPanel
from imu_tui.tui.widgets.plots import LivePlots
from imu_tui.tui.widgets.rawpanel import RawPanel, encode_line
from imu_tui.tui.widgets.rawplots import RAW_COLUMNS, RawPlots, raw_series
from imu_tui.tui.widgets.status import StatusBar, link_text
from imu_tui.tui.zuptview import zupt_view

USER_ERRORS = (DataError, UsageError, ValueError, OSError)
DIALOG_KEPT = 50  # sent lines and board messages kept for the Raw tab
START_ROWS = 1 << 14  # plot-buffer rows at start: 164 s at 100 Hz
BUFFER_MARGIN = 1.1  # the buffers hold the longest window plus 10 %
MAX_ROWS = int(1666 * 120 * BUFFER_MARGIN)  # the longest window at the fastest rate
STEP_S = 0.1  # s of a replay the step key releases
TARE_S = 2.0  # s of stillness a tare captures
PARSE_QUIET_S = 5.0  # a parse-error message goes after this long without a new one, s


def _while_mounted(method: Any) -> Any:
    """Skip a timer tick or a late message that arrives while the app shuts down
    (its widgets and screens are going then; the reader thread has already
    written every sample to the recording)."""

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        if not self.is_running:
            return None
        try:
            return method(self, *args, **kwargs)
        except (NoMatches, ScreenStackError):
            if self.is_running and self._main.query("#plots"):  # the layout is there
                raise
            return None

    return wrapper


class ImuApp(App[int]):
    """The TUI.

    Args:
        args: the parsed command line (``imu_tui.cli.build_parser``).
        connect: connect at start to what ``args`` names (``--port``/``--demo``/``--replay``).
        redraw_hz: plot redraw rate, Hz (≤ 10).
        recordings: folder for the record key.
        list_ports: function returning the serial ports (default pyserial's list).
    """

    CSS_PATH = "app.tcss"
    AUTO_FOCUS = None  # no field focused at start: the single-letter keys work at once
    TITLE = "imu-tui"
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (60, "-normal"), (110, "-wide")]
    VERTICAL_BREAKPOINTS = [(0, "-short"), (18, "-medium"), (30, "-tall")]
    # the footer shows the first ones (what a bench session needs); ? lists them all
    BINDINGS = [
        Binding("question_mark,f1", "help", "help", key_display="?"),
        Binding("c", "connect", "connect"),
        Binding("r", "record", "rec"),
        Binding("t", "tare", "tare"),
        Binding("v", "view", "raw"),
        Binding("e", "model_error", "model err"),
        Binding("l", "log", "log"),
        Binding("q", "quit", "quit"),
        Binding("ctrl+p", "command_palette", "palette"),
        Binding("b", "capture", "bias", show=False),
        Binding("g", "capture_gyro", "gyro bias", show=False),
        Binding("w", "wizard", "wizard", show=False),
        Binding("f", "filters", "filters", show=False),
        Binding("a", "axis", "axis", show=False),
        Binding("z", "reset", "reset", show=False),
        Binding("p", "pause", "pause", show=False),
        Binding("s", "send_line", "send", show=False),
        Binding("x", "window", "window", show=False),
        Binding("n", "lower_plot", "λ/NIS", show=False),
        Binding("left", "seek(-10)", "-10 s", show=False),
        Binding("right", "seek(10)", "+10 s", show=False),
        Binding("full_stop", "step", "step", show=False, key_display="."),
        Binding("left_square_bracket", "speed(0.5)", "slower", show=False, key_display="["),
        Binding("right_square_bracket", "speed(2)", "faster", show=False, key_display="]"),
        Binding("ctrl+c", "quit", "quit", show=False, priority=True),
        Binding("escape", "unfocus", "leave field", show=False),
        Binding("1", "tab('tab-link')", "link tab", show=False),
        Binding("2", "tab('tab-cal')", "calib tab", show=False),
        Binding("3", "tab('tab-filter')", "filter tab", show=False),
        Binding("4", "tab('tab-raw')", "raw tab", show=False),
    ]

    def __init__(
        self,
        args: argparse.Namespace,
        connect: bool = True,
        redraw_hz: float = 3.0,
        recordings: str | Path = "recordings",
        list_ports: Any = None,
    ):
        super().__init__()
        if not 0 < redraw_hz <= 10:
            raise ValueError(f"redraw_hz must be in (0, 10] Hz, got {redraw_hz}")
        self.args = args
        self.engine = Engine(args)
        self.settings = self.engine.settings
        self.recorder = Recorder(recordings)
        # rows of the plot buffers and the what-if input: grown to the rate seen
        self.buffer_rows = START_ROWS
        self.engine.history_rows = START_ROWS
        self._t_first: float | None = None
        self._rows_since_first = 0
        self.table = self._new_table()
        self.raw = RingTable(RAW_COLUMNS, START_ROWS)  # the raw view's samples, SI
        self.view = "raw" if getattr(args, "raw", False) else "estimates"
        self.dialog: deque[str] = deque(maxlen=DIALOG_KEPT)  # sent lines, board messages
        self.feeder: Feeder | None = None
        self.source: Any = None
        self.redraw_hz = redraw_hz
        self.window_s = float(WINDOWS_S[0])
        self.paused = False
        # the bottom plot: "lambda", "nis", "bias" (zupt, ins) or "track" (ins)
        self.lower_plot = "track" if self.settings.model == "ins" else "lambda"
        self.samples_seen = 0  # samples that reached the UI (every DataBatch)
        self.batches_seen = 0
        self.redraws = 0
        self.capture: StaticCapture | None = None
        self._stepped = False  # a replay step waits to be drawn
        self._taring = False  # the capture running is a tare (bias, then zero velocities)
        self.stats: Any = None
        self._connect_at_start = connect
        self._dirty = False
        self._list_ports = list_ports
        self._wizard: WizardScreen | None = None
        self._main: Any = self
        self._last_state = ""
        self.problems = Problems()
        self._parse_errors, self._parse_at = 0, 0.0  # parse errors seen, when they last grew
        self.wizard_capture_s = 2.0  # s per pose in the six-position wizard
        self.zupt: Any = None  # the last ZuptView shown (zupt model), else None
        self.ins: Any = None  # the last InsView shown (ins model), else None

    def _new_table(self) -> RingTable:
        """An empty plot buffer with the columns of the running filters and model."""
        s = self.settings
        return RingTable(series_names(s.filters, self.engine.axes, s.model), self.buffer_rows)

    def _size_buffers(self, t_s: Any) -> None:
        """Rows for the longest window at the rate seen (times ``BUFFER_MARGIN``,
        at most ``MAX_ROWS``): the plot buffers and the what-if input grow to it
        (doubling at least, so they grow a few times only)."""
        if self._t_first is None:
            self._t_first = float(t_s[0])
        span = float(t_s[-1]) - self._t_first
        if span < 1.0:
            return
        rate = self._rows_since_first / span
        rows = min(MAX_ROWS, int(math.ceil(rate * max(WINDOWS_S) * BUFFER_MARGIN)))
        if rows > self.buffer_rows:
            # at least double each time: a few copies while the rate estimate settles
            rows = min(MAX_ROWS, max(rows, 2 * self.buffer_rows))
            self.buffer_rows = rows
            self.table.resize(rows)
            self.raw.resize(rows)
            self.engine.history_rows = rows

    # -- layout --------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        a = self.args
        with Horizontal(id="main"):
            with Vertical(id="side"):
                first = "tab-raw" if self.view == "raw" else "tab-link"
                with TabbedContent(id="tabs", initial=first):
                    with TabPane("Link", id="tab-link"):
                        yield ConnectionPanel(
                            url=a.port or "", baud=a.baud, sensor=a.sensor, id="connection"
                        )
                    with TabPane("Calib", id="tab-cal"):
                        yield CalibrationPanel(
                            cal_path=a.calibration or "CAL.json", id="calibration"
                        )
                    with TabPane("Filter", id="tab-filter"):
                        yield FilterPanel(
                            self.settings, self.engine.axes, a.model_error, id="filters"
                        )
                    with TabPane("Raw", id="tab-raw"):
                        yield RawPanel(id="rawpanel")
            initial = "raw-plots" if self.view == "raw" else "plots"
            with ContentSwitcher(initial=initial, id="views"):
                yield LivePlots(id="plots")
                yield RawPlots(id="raw-plots")
        yield StatusBar(id="status")
        # the palette key as a plain footer key: docked right, it let one character
        # of the clipped keys show beside it
        yield Footer(compact=True, show_command_palette=False)

    def on_mount(self) -> None:
        self._main = self.screen  # the panels live here, under any modal screen
        self.set_interval(1.0 / self.redraw_hz, self._tick)
        self._refresh_ports()
        self._main.query_one(CalibrationPanel).show(self.engine.calibration)
        if self.engine.calibration is not None:
            self._main.query_one("#cal-apply", Checkbox).value = self.engine.apply_calibration
        self._status(link="disconnected")
        if self._connect_at_start and (a := self.args) and (a.port or a.demo or a.replay):
            self._start(make_source(a))
            if a.demo and not a.replay and self.engine.calibration is None:
                # the demo's bench lies still for its first 3 s: tare there, so the
                # first screen shows no drift of an uncalibrated board
                self.action_tare()
        self._redraw()

    # -- the source ----------------------------------------------------------------
    def _start(self, source: Any) -> None:
        if source is None:
            return
        self._stop()
        self.source = source
        self.table.clear()
        self.raw.clear()
        self._t_first, self._rows_since_first = None, 0
        self.engine.configure(self.settings)
        self.feeder = Feeder(source, self.engine, self.post_message, self.recorder)
        self._last_state = ""
        self._clear("link", "device", "source", "input", "pipeline")
        self.feeder.start()
        if self.engine.calibration is None and not (self.args.demo or self.args.replay):
            self._problem(
                "uncalibrated: the velocity drifts; hold the board still and press t (tare)",
                "tare-hint",
                HINT,
            )
        self._main.query_one(ConnectionPanel).set_connected(True)
        self._status(link=f"connecting {getattr(source, 'label', '')}".strip())

    def _stop(self) -> None:
        if self.feeder is not None:
            self.feeder.stop(timeout=1.0)
            self.feeder = None
        self._set_connected(False)
        if self.capture is not None:  # no more samples will come for it
            self.capture = None
            self.problems.set("capture", "bias capture cancelled: the link closed")
        self.problems.clear("link", "device", "capture-wait")
        if self.is_running:
            self._show_messages()

    def _set_connected(self, connected: bool) -> None:
        try:
            self._main.query_one(ConnectionPanel).set_connected(connected)
        except NoMatches:  # shutting down
            pass

    @property
    def connected(self) -> bool:
        return self.feeder is not None and self.feeder.alive

    @_while_mounted
    def on_data_batch(self, msg: DataBatch) -> None:
        n = int(msg.batch.t_s.shape[0])
        self.samples_seen += n
        self.batches_seen += 1
        if n:
            self._rows_since_first += n
            self._size_buffers(msg.batch.t_s)
            self.raw.append(msg.batch.t_s, raw_series(msg.batch))
            if self.view == "raw":
                self._dirty = True
        est = msg.estimates
        if est is not None and msg.generation == self.engine.generation and len(est.t_s):
            self.table.append(est.t_s, est.series)
            self._dirty = True
            if self.problems.has("pipeline"):  # this batch went through
                self._clear("pipeline")
        if self.capture is not None:
            self._feed_capture(msg.batch)
        if self._wizard is not None:
            self._wizard.feed(
                msg.batch.t_s, msg.batch.accel_mps2, getattr(msg.batch, "gyro_radps", None)
            )

    @_while_mounted
    def on_source_status(self, msg: SourceStatus) -> None:
        self.stats = msg.stats
        state = getattr(msg.stats, "state", "")
        label = getattr(self.source, "label", "")
        text = link_text(msg.stats)
        panel = self._main.query_one(ConnectionPanel)
        panel.show_state(f"{label}\n{text}".strip())
        panel.show_raw(msg.raw_lines)
        raw_panel = self._main.query_one(RawPanel)
        raw_panel.show_raw(msg.raw_lines)
        if msg.messages:
            self.dialog.extend(f"← {m}" for m in msg.messages)
            raw_panel.show_dialog(list(self.dialog))
        err = getattr(msg.stats, "last_error", None)
        if state == "lost":
            err = err or "no data"
            self._problem(err if "link lost" in err else f"link lost: {err}", cause="link")
        elif state == "connecting" and err:  # refused or missing at start: retrying
            self._problem(err, cause="link")
        elif state == "streaming" and self.problems.has("link"):
            self.problems.clear("link")
            n = getattr(msg.stats, "reconnects", 0)
            self._note(f"link back (reconnects: {n})" if n else "connected")
        warning = getattr(msg.stats, "warning", None)
        self._problem(warning if warning and state == "streaming" else "", "device", WARNING)
        errors, now = getattr(msg.stats, "parse_errors", 0), time.monotonic()
        if errors != self._parse_errors:
            self._parse_errors, self._parse_at = errors, now
        elif self.problems.has("parse") and now - self._parse_at > PARSE_QUIET_S:
            self._clear("parse")  # no unreadable line for a while
        self._last_state = state
        for m in msg.messages[-1:]:
            self._note(f"device: {m}")
        self._status(replay=self._replay_text())
        rec = msg.recording
        rec_text = f"● REC {Path(rec[0]).name} {rec[1]} rows" if rec else self._saved_text()
        self._status(link=text, recording=rec_text)
        if self.feeder is not None and not self.feeder.alive:
            self._set_connected(False)

    def _replay_text(self) -> str:
        """Replay: position / total, speed, the file's own rate (else "")."""
        src = self.source
        if not hasattr(src, "seek"):
            return ""
        mark = "⏸" if src.paused else "▶"
        return (
            f"{mark} {src.position_s:.1f} / {src.total_s:.1f} s ×{src.speed:g}"
            f" · file {src.file_rate_hz:.0f} Hz"
        )

    @_while_mounted
    def on_seeked(self, msg: Seeked) -> None:
        """A replay went back: the filters restarted there; so do the plots."""
        self.table.clear()
        self.raw.clear()
        self._t_first, self._rows_since_first = None, 0
        self._note(f"replay at {msg.position_s:.1f} s: the filters restart there")
        self._status(replay=self._replay_text())
        self._redraw()

    def _replay(self) -> Any:
        """The running replay source, or None (with a message)."""
        src = self.source
        if hasattr(src, "seek") and self.feeder is not None and self.feeder.alive:
            return src
        self._problem("seek, step and speed are for a replay (--replay FILE)", "replay", HINT)
        return None

    def action_seek(self, seconds: float) -> None:
        """Replay: ±seconds (forward: the rows between go through the filters at once;
        back: the filters restart there)."""
        src = self._replay()
        if src is None:
            return
        if seconds >= 0:
            src.seek(seconds)
        else:
            self.feeder.seek_back(-seconds)
        self._status(replay=self._replay_text())

    def action_step(self) -> None:
        """Replay: the next 0.1 s (use it paused)."""
        src = self._replay()
        if src is not None:
            src.step(STEP_S)
            self._stepped = True  # draw the step even while paused

    def action_speed(self, factor: float) -> None:
        """Replay: speed × factor, live (1/64 to 64)."""
        src = self._replay()
        if src is None:
            return
        speed = min(64.0, max(1.0 / 64, src.speed * factor))
        src.set_speed(speed)
        self._note(f"replay speed ×{speed:g}")
        self._status(replay=self._replay_text())

    @_while_mounted
    def on_source_problem(self, msg: SourceProblem) -> None:
        if msg.cause == "link" and self._last_state == "streaming":
            return  # an old open error that arrives after the link came up
        self._problem(msg.text, msg.cause, WARNING if msg.cause == "parse" else ERROR)
        if msg.fatal:
            self._set_connected(False)

    # -- drawing -------------------------------------------------------------------
    @_while_mounted
    def _tick(self) -> None:
        if self._dirty and (not self.paused or self._stepped):
            self._stepped = False
            self._redraw(full=False)

    def _redraw(self, full: bool = True) -> None:
        """Rebuild the plots; on timer ticks (``full`` False) the bottom plot only
        every other tick (it costs as much as the top one and moves slower)."""
        self._dirty = False
        self.redraws += 1
        s = self.settings
        if self.view == "raw":
            # one plot a tick, in turn (each at half the timer's rate; noise is costly
            # to draw in braille)
            upper, lower = full or self.redraws % 2 == 1, full or self.redraws % 2 == 0
            plots = self._main.query_one(RawPlots)
            plots.redraw(self.raw, self.window_s, draw_upper=upper, draw_lower=lower)
            self._show_model_view()
            return
        spec = MODEL_ERRORS.get(s.error) or (self.args.model_error if s.error == "custom" else None)
        note = f"[{spec}]" if spec else ""
        self._main.query_one(LivePlots).redraw(
            self.table,
            s.axis,
            s.filters,
            self.window_s,
            note,
            lower=self.lower_plot,
            draw_lower=full or self.redraws % 2 == 0,
            nav=s.model == "ins",
        )
        self._show_model_view()

    def _show_model_view(self) -> None:
        """The zupt indicator (stillness, bias) or the ins readout (stance, attitude,
        position), or nothing, in the filter panel and the status bar."""
        s = self.settings
        zupt = ins = None
        if s.model == "zupt":
            zupt = zupt_view(self.table, s.axis, s.filters, self.window_s)
        elif s.model == "ins":
            ins = ins_view(self.table, s.filters, self.window_s)
        self.zupt, self.ins = zupt, ins
        panel = self._main.query_one(FilterPanel)
        panel.show_zupt(zupt)
        panel.show_ins(ins)
        self._status(
            zupt=zupt.line() if zupt is not None else "",
            ins=ins.line() if ins is not None else "",
        )

    def _status(self, **parts: str) -> None:
        self._main.query_one(StatusBar).set(**parts)

    def _problem(self, text: str, cause: str = "input", level: int = ERROR) -> None:
        """Make ``text`` the current problem of ``cause`` ("" clears it): the message
        row shows the most important current one (``problems.Problems``)."""
        self.problems.set(cause, text, level)
        self._show_messages()

    def _note(self, text: str, cause: str = "note") -> None:
        """A passing note for the message row (shown while no problem is current)."""
        self.problems.note(text, cause)
        self._show_messages()

    def _clear(self, *causes: str) -> None:
        """Their causes went away: forget those problems."""
        self.problems.clear(*causes)
        self._show_messages()

    def _show_messages(self) -> None:
        text, level = self.problems.row()
        try:
            self._status(message=text, level=level)
        except NoMatches:  # shutting down
            pass

    def _saved_text(self) -> str:
        if self.recorder.path is None:
            return ""
        return f"saved {self.recorder.path.name} ({self.recorder.rows} rows)"

    # -- settings ------------------------------------------------------------------
    def apply_settings(self, new: FilterSettings) -> bool:
        """Use new filter settings (rebuild the pipeline if more than the axis changed;
        ``ins`` runs without a model error, on the nav frame's x, y, z)."""
        old = self.settings
        panel = self._main.query_one(FilterPanel)
        if new.model == "ins" and new.error != "none":
            new = replace(new, error="none")
            self._note("model error: none with ins")
        if new == old:
            panel.show(old, self.engine.axes)  # undo what the panel shows, if it differs
            self._clear("input")  # the fields hold valid values again
            return True
        rerun: Any = None
        changed = replace(new, axis=old.axis) != old
        if changed:
            try:  # a what-if: the new filters over the buffered input, then live
                rerun, _ = self.engine.rerun(new)
            except USER_ERRORS as exc:
                self._problem(str(exc))
                panel.show(old, self.engine.axes)
                return False
        self._clear("input", "pipeline")
        if new.axis not in self.engine.axes:  # z of the nav frame, back on x,y
            new = replace(new, axis=self.engine.axes[0])
        self.settings = new
        if changed:
            self.table = self._new_table()  # (the columns may differ)
            if rerun is not None and len(rerun.t_s):
                self.table.append(rerun.t_s, rerun.series)
                self._note(f"what-if: re-ran {len(rerun.t_s)} samples with the new settings")
        if new.model == "ins" and old.model != "ins":
            self.lower_plot = "track"
        elif self.lower_plot not in self._lower_plots():
            self.lower_plot = "lambda"
        panel.show(new, self.engine.axes)
        self._redraw()
        return True

    def _lower_plots(self) -> list[str]:
        """What the bottom plot can show with the running model, in ``n``'s order."""
        model = self.settings.model
        first = ["track"] if model == "ins" else []
        return first + ["lambda", "nis"] + (["bias"] if model in ("zupt", "ins") else [])

    @on(Checkbox.Changed, "#filters Checkbox")
    @on(Select.Changed, "#filters Select")
    @on(Input.Submitted, "#filters Input")
    def _filters_changed(self, event: Any) -> None:
        panel = self._main.query_one(FilterPanel)
        if getattr(event, "control", None) is not None and event.control.id == "window":
            self.window_s = panel.window_s
            self._redraw()
            return
        try:
            new = panel.read(self.settings)
        except ValueError as exc:
            self._problem(str(exc))
            return
        self.apply_settings(new)

    # -- actions (keys, buttons, command palette) ------------------------------------
    def action_connect(self) -> None:
        """Connect to the URL / port of the Link tab, or disconnect."""
        if self.connected:
            self._stop()
            self._status(link="disconnected")
            return
        panel = self._main.query_one(ConnectionPanel)
        port = self._main.query_one("#ports", Select).value
        url = panel.url or (port if isinstance(port, str) else "")
        if not url and not (self.args.demo or self.args.replay):
            self._problem("no port: type a URL or pick a port in the Link tab")
            return
        try:
            args = argparse.Namespace(**vars(self.args))
            args.baud, args.sensor = panel.baud, panel.sensor
            self._start(make_source(args, url=url or None))
        except USER_ERRORS as exc:
            self._problem(str(exc))

    def action_record(self) -> None:
        """Start or stop writing a recording."""
        if self.recorder.active:
            path, rows = self.recorder.stop()
            self._status(recording=f"saved {path.name} ({rows} rows)")
            self._note(f"saved {path} ({rows} rows)", cause="record")
            return
        if self.args.replay:
            self._problem("recording is for live sources; this is a replay")
            return
        src = self.source
        profile = getattr(src, "profile", None)
        meta = {
            "sensor": getattr(self.stats, "sensor", None)
            or getattr(profile, "name", None)
            or self.args.sensor,
            "port": getattr(src, "url", None) or getattr(src, "label", None),
            "baud": self.args.baud,
        }
        cal = self.engine.calibration if self.engine.apply_calibration else None
        self.recorder.calibration = cal
        try:
            path = self.recorder.start(meta)
        except USER_ERRORS as exc:
            self._problem(f"cannot record: {exc}", cause="record")
            return
        self._clear("record")
        self._note(f"recording to {path}", cause="record")
        self._status(recording=f"● REC {path.name} 0 rows")

    def action_tare(self) -> None:
        """Tare: a TARE_S bias capture (board still), then the velocities from zero."""
        self.action_capture(seconds=TARE_S)
        if self.capture is not None:
            self._taring = True
            self.problems.clear("tare-hint")  # being done
            self._note(f"tare: hold the board still for {TARE_S:g} s…", cause="capture")

    def action_capture(self, seconds: float | None = None, kind: str = "accel") -> None:
        """Static bias capture (board still, seconds from the Calib tab); ``kind``
        ``"gyro"`` captures the gyro bias only, kept with the calibration in use."""
        self._taring = False
        if seconds is None:
            seconds = self._main.query_one(CalibrationPanel).seconds
        try:
            self.capture = StaticCapture(seconds, kind=kind)
        except ValueError as exc:
            self._problem(str(exc), cause="capture")
            return
        self._clear("capture")
        self._main.query_one(CalibrationPanel).set_progress(0.0)
        if not self.connected:
            self._problem("the capture waits for samples: connect (c)", "capture-wait", HINT)
        what = "gyro bias" if kind == "gyro" else "bias"
        self._note(f"capturing {seconds:g} s for the {what}… (board still)", cause="capture")

    def action_capture_gyro(self) -> None:
        """Gyro bias capture (board still): kept with the calibration in use."""
        self.action_capture(kind="gyro")

    def _feed_capture(self, batch: Any) -> None:
        cap = self.capture
        assert cap is not None
        if self.problems.has("capture-wait"):
            self._clear("capture-wait")
        cap.feed(batch.t_s, batch.accel_mps2, getattr(batch, "gyro_radps", None))
        panel = self._main.query_one(CalibrationPanel)
        panel.set_progress(cap.progress)
        if not cap.done:
            return
        self.capture = None
        try:
            from imu_tui.tui.calfit import fit_bias, fit_gyro_bias

            if cap.kind == "gyro":
                cal = fit_gyro_bias(cap, self.engine.calibration)
            else:
                cal = fit_bias(cap.samples, gravity=self.args.gravity, gyro=cap.gyro_samples)
        except USER_ERRORS as exc:
            what = "tare" if self._taring else "bias capture"
            self._problem(f"{what} refused: {exc}", cause="capture")
            return
        self._clear("capture")
        what = "gyro bias" if cap.kind == "gyro" else "bias"
        how = f"{what} from {cap.samples.shape[0]} samples"
        self._use_calibration(cal, f"tared ({how}), velocities from zero" if self._taring else how)

    def _use_calibration(self, cal: Any, how: str) -> None:
        """Apply ``cal`` (the pipeline restarts: the velocities start from zero)."""
        self.engine.configure(self.settings, calibration=cal, apply_calibration=True)
        self.table.clear()
        self._clear("tare-hint")
        self._main.query_one(CalibrationPanel).show(cal)
        with self.prevent(Checkbox.Changed):
            self._main.query_one("#cal-apply", Checkbox).value = True
        self._note(f"calibration: {how}")

    def action_wizard(self) -> None:
        """Open the six-position wizard."""
        if self._wizard is not None:
            return
        self._wizard = WizardScreen(gravity=self.args.gravity, capture_s=self.wizard_capture_s)

        def done(cal: Any) -> None:
            self._wizard = None
            if cal is not None:
                self._use_calibration(cal, "six-position wizard")

        self.push_screen(self._wizard, done)

    def action_filters(self) -> None:
        """Go to the filter panel."""
        self.action_tab("tab-filter")
        self._main.query_one("#use-kf", Checkbox).focus()

    def action_tab(self, tab: str) -> None:
        self._main.query_one(TabbedContent).active = tab

    @on(TabbedContent.TabActivated, "#tabs")
    def _tab_shown(self, event: TabbedContent.TabActivated) -> None:
        if event.pane.id == "tab-raw" and self.view != "raw":  # the Raw tab: the raw view
            self.action_view()

    def action_view(self) -> None:
        """Plots: the estimates (velocity, λ ...) <-> the raw samples (accel, gyro)."""
        self.view = "estimates" if self.view == "raw" else "raw"
        switcher = self._main.query_one("#views", ContentSwitcher)
        switcher.current = "raw-plots" if self.view == "raw" else "plots"
        self.call_after_refresh(self._redraw)  # once the shown plots have their size

    def action_send_line(self) -> None:
        """Go to the send line of the Raw tab."""
        self.action_tab("tab-raw")
        self._main.query_one("#send-line", Input).focus()

    @on(Input.Submitted, "#send-line")
    def _send(self, event: Input.Submitted) -> None:
        """Send the line with the chosen ending; it shows among the raw lines."""
        panel = self._main.query_one(RawPanel)
        text = event.value
        data = encode_line(text, panel.ending)
        if self.feeder is None or not self.feeder.alive:
            self._problem("not connected: nothing to send to (c connects)", cause="send")
            return
        shown = text + {"LF": "⏎", "CRLF": "␍⏎", "CR": "␍"}.get(panel.ending, "")
        try:
            self.feeder.send(data, shown)
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            self._problem(f"send failed: {exc}", cause="send")
            return
        self.dialog.append(f"→ {shown}")
        panel.show_dialog(list(self.dialog))
        self._clear("send")
        self._note(f"sent {len(data)} bytes: {data!r}")
        event.input.value = ""

    def action_model_error(self) -> None:
        """Cycle the model error: none -> wrong Φ -> Q too small."""
        if self.settings.model == "ins":
            self._problem("model error: for the velocity, joint and zupt models (not ins)")
            return
        keys = list(MODEL_ERRORS)
        i = keys.index(self.settings.error) if self.settings.error in keys else -1
        nxt = keys[(i + 1) % len(keys)]
        self.apply_settings(replace(self.settings, error=nxt))

    def action_axis(self) -> None:
        """Cycle the axis shown."""
        axes = self.engine.axes
        nxt = axes[(axes.index(self.settings.axis) + 1) % len(axes)]
        self.apply_settings(replace(self.settings, axis=nxt))

    def action_window(self) -> None:
        """Cycle the plot window 10 / 30 / 120 s."""
        i = WINDOWS_S.index(int(self.window_s)) if int(self.window_s) in WINDOWS_S else -1
        self.window_s = float(WINDOWS_S[(i + 1) % len(WINDOWS_S)])
        with self.prevent(Select.Changed):
            self._main.query_one("#window", Select).value = int(self.window_s)
        self._redraw()

    def action_lower_plot(self) -> None:
        """Bottom plot: (ins) the x-y track -> λ of the adaptive filters -> NIS of every
        filter -> (zupt, ins) the estimated accelerometer bias -> back to the first."""
        order = self._lower_plots()
        i = order.index(self.lower_plot) if self.lower_plot in order else -1
        self.lower_plot = order[(i + 1) % len(order)]
        self._redraw()

    def action_reset(self) -> None:
        """Zero the velocities (restart the filters and the integration)."""
        self.engine.reset()
        self.table.clear()
        self._redraw()
        self._note("velocities reset")

    def action_pause(self) -> None:
        """Pause/resume: the replay clock, or (live) the plots; data keeps flowing."""
        self.paused = not self.paused
        if self.source is not None and getattr(self.source, "can_pause", False):
            self.source.set_paused(self.paused)
        self._note("paused (p: resume)" if self.paused else "resumed")
        self._status(replay=self._replay_text())
        if not self.paused:
            self._redraw()

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    def action_log(self) -> None:
        """The message history (full text) and the current problems."""
        if not isinstance(self.screen, LogScreen):
            self.push_screen(LogScreen(self.problems.lines(), self.problems.current()))

    def action_unfocus(self) -> None:
        self.set_focus(None)

    async def action_quit(self) -> None:
        self._release_resources()
        self.exit(0)

    def _release_resources(self) -> None:
        self._stop()
        if self.recorder.active:
            self.recorder.stop()

    def on_unmount(self) -> None:
        self._release_resources()

    # -- buttons -------------------------------------------------------------------
    @on(Button.Pressed, "#connect")
    def _b_connect(self) -> None:
        self.action_connect()

    @on(Input.Submitted, "#url")
    def _url_entered(self) -> None:
        """Enter in the URL field connects there (from any other link first)."""
        if self.connected:
            self._stop()
        self.action_connect()
        self.set_focus(None)  # the single-letter keys work again

    @on(Button.Pressed, "#refresh-ports")
    def _refresh_ports(self) -> None:
        try:
            if self._list_ports is not None:
                ports = self._list_ports()
            else:
                from imu_tui.io.serial_source import list_ports

                ports = list_ports()
        except (ImportError, OSError) as exc:
            self._problem(f"cannot list ports: {exc}", cause="ports", level=WARNING)
            return
        self._main.query_one(ConnectionPanel).set_ports(list(ports))

    @on(Button.Pressed, "#capture")
    def _b_capture(self) -> None:
        self.action_capture()

    @on(Button.Pressed, "#capture-gyro")
    def _b_capture_gyro(self) -> None:
        self.action_capture_gyro()

    @on(Button.Pressed, "#wizard")
    def _b_wizard(self) -> None:
        self.action_wizard()

    @on(Button.Pressed, "#reset")
    def _b_reset(self) -> None:
        self.action_reset()

    @on(Button.Pressed, "#cal-save")
    def _b_save(self) -> None:
        cal = self.engine.calibration
        path = self._main.query_one(CalibrationPanel).path
        if cal is None:
            self._problem("no calibration to save yet (capture, wizard or load)")
            return
        try:
            cal.save(path)
        except USER_ERRORS as exc:
            self._problem(f"cannot save {path}: {exc}")
            return
        self._clear("input")
        self._note(f"saved {path}")

    @on(Button.Pressed, "#cal-load")
    def _b_load(self) -> None:
        from imu_tui.pipeline import load_calibration

        path = self._main.query_one(CalibrationPanel).path
        try:
            cal = load_calibration(path)
        except USER_ERRORS as exc:
            self._problem(str(exc))
            return
        self._use_calibration(cal, f"loaded {path}")

    @on(Checkbox.Changed, "#cal-apply")
    def _apply_changed(self, event: Checkbox.Changed) -> None:
        if self.engine.calibration is None:
            if event.value:
                self._problem("no calibration to apply yet")
                with self.prevent(Checkbox.Changed):
                    event.checkbox.value = False
            return
        self.engine.configure(self.settings, apply_calibration=event.value)
        self.table.clear()
        if event.value:
            self._clear("tare-hint")

    # -- command palette -----------------------------------------------------------
    def get_system_commands(self, screen: Screen) -> Any:
        yield from super().get_system_commands(screen)
        for name, title, help_text in (
            ("connect", "Connect / disconnect", "the port or URL of the Link tab"),
            ("record", "Record on / off", "recording CSV + .meta.json in recordings/"),
            ("tare", "Tare", f"{TARE_S:g} s bias capture (board still), then velocities from zero"),
            ("capture", "Capture bias", "bias-only calibration, board still"),
            ("capture_gyro", "Capture gyro bias", "gyro bias, board still; keeps the rest"),
            ("view", "Raw / estimates view", "the plots: raw accel and gyro, or the estimates"),
            ("send_line", "Send a line", "the Raw tab's send line (miniterm-like)"),
            ("log", "Message log", "every problem and note, full text"),
            ("wizard", "Six-position wizard", "bias and scale from six poses"),
            ("filters", "Filter panel", "filters, model, model error, q, r, c, λ cap"),
            ("model_error", "Cycle model error", "none, wrong Φ = 0.9, Q too small ×1e-4"),
            ("axis", "Cycle axis shown", "the plotted axis"),
            ("window", "Cycle plot window", "10 / 30 / 120 s"),
            ("lower_plot", "Track / λ / NIS / bias plot", "bottom plot: ins track, λ, NIS, bias"),
            ("reset", "Reset velocities", "zero the filters and the integration"),
            ("pause", "Pause / resume", "replay clock, or the plots when live"),
            ("help", "Keys and help", "what every key does"),
        ):
            yield SystemCommand(title, help_text, getattr(self, f"action_{name}"))
        for f in FILTERS:
            yield SystemCommand(
                f"Toggle filter {f}", f"run {f} or not", lambda f=f: self._toggle_filter(f)
            )

    def _toggle_filter(self, f: str) -> None:
        cur = self.settings.filters
        new = tuple(x for x in FILTERS if (x in cur) != (x == f))
        if new:
            self.apply_settings(replace(self.settings, filters=new))


def _check_replay(args: argparse.Namespace) -> None:
    """Open the replay file as ``--batch`` would and read its first chunk: a DataError
    (``file:line: what``, exit 1) before the TUI starts."""
    from imu_tui.batch import table_options
    from imu_tui.io.table import open_table

    chunks = iter(open_table(args.replay, **table_options(args)))
    try:
        next(chunks, None)
    finally:
        chunks.close()  # (the reader's generator closes its file)


def run(args: argparse.Namespace) -> int:
    """The TUI mode: returns the exit code (``--out DIR``: where the record key writes)."""
    if args.replay and not Path(args.replay).exists():
        raise DataError.at(args.replay, None, "replay file not found")
    if args.replay:  # a file no reader takes fails here, not in a TUI that waits on it
        _check_replay(args)
    if not math.isfinite(args.speed):
        raise UsageError(f"--speed must be finite, got {args.speed}")
    app = ImuApp(args, recordings=args.out or "recordings")
    try:
        code = app.run()
    finally:  # a SIGINT outside the app's key handling still closes the recording
        app._release_resources()
    return int(code or 0)
