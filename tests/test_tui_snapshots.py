"""Snapshot tests of the main screens (pytest-textual-snapshot) with seeded data.

The data is a seeded simulated bench run pushed through the app's own engine
and message handlers (no thread, no serial, no clock), and the status comes
from fixed counters, so the screens are the same on every run. Update after a
deliberate change of the layout with ``pytest --snapshot-update`` and look at
the SVGs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imu_tui.cli import build_parser
from imu_tui.simulation import SensorModel, simulate
from imu_tui.tui.app import ImuApp
from imu_tui.tui.messages import DataBatch, SourceStatus
from imu_tui.tui.sources import Batch, Stats

pytest.importorskip("imu_tui.estimation.bank", reason="estimation core not built yet")


def _app(*argv: str) -> ImuApp:
    args = build_parser().parse_args(list(argv))
    return ImuApp(args, connect=False, list_ports=list, recordings="/nonexistent")


#: the walk's foot turns faster than the default ±245 °/s gyro range
WALK_SENSOR = "minimu9v5:accel=4g,gyro=1000dps"


def feed(
    app: ImuApp, seconds: float = 14.0, seed: int = 0, scenario: str = "bench", sensor=None
) -> None:
    """Push a seeded simulated run (bench unless told) through the app as 50 ms
    batches, then fixed status."""
    model = SensorModel(profile=sensor) if sensor else None
    rec = simulate(scenario, duration_s=seconds, rate_hz=100.0, seed=seed, sensor=model)
    n = len(rec.t_s)
    for part in np.array_split(np.arange(n), n // 5):
        b = Batch(
            rec.t_s[part],
            rec.seq[part],
            rec.accel_raw[part],
            rec.gyro_raw[part],
            rec.accel_mps2[part],
            rec.gyro_radps[part],
        )
        est, gen = app.engine.process(b)
        app.on_data_batch(DataBatch(b, est, gen))
    stats = Stats(state="streaming", lines=n, samples=n, line_rate_hz=100.0)
    app.on_source_status(SourceStatus(stats, [], ["A:   412   -301 16980    G: 12 -3 9"], None))
    app._redraw()


async def _fed(pilot) -> None:
    feed(pilot.app)
    await pilot.pause()


def test_main_screen_120x40(snap_compare):
    assert snap_compare(
        _app("--filter", "kf,afkf1,afkf2"), terminal_size=(120, 40), run_before=_fed
    )


def test_main_screen_80x24_filter_tab_wrong_model(snap_compare):
    async def before(pilot):
        await pilot.press("3", "e")  # the filter tab; wrong Φ
        await _fed(pilot)

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


def test_calibration_tab_80x24(snap_compare):
    async def before(pilot):
        await pilot.press("2")
        await _fed(pilot)

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


def test_help_screen_80x24(snap_compare):
    assert snap_compare(_app(), terminal_size=(80, 24), press=["question_mark"])


def test_wizard_screen_80x24(snap_compare):
    async def before(pilot):
        await pilot.press("w")
        wiz = pilot.app.screen
        rng = np.random.default_rng(1)
        t = np.arange(150) / 100.0  # 1.5 s of +z up, still: settles, then captures
        wiz.feed(t, np.array([0.2, -0.1, 9.9]) + 0.003 * rng.standard_normal((150, 3)))
        await pilot.pause()

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


def test_tiny_terminal_40x12(snap_compare):
    assert snap_compare(_app(), terminal_size=(40, 12), run_before=_fed)


def test_filter_tab_zupt_stillness_and_bias_100x30(snap_compare):
    async def before(pilot):
        await pilot.press("3")  # the filter tab
        await _fed(pilot)

    app = _app("--model", "zupt", "--filter", "kf,afkf1")
    assert snap_compare(app, terminal_size=(100, 30), run_before=before)


async def _walk_with_ins(pilot) -> None:
    """The filter tab, ins chosen as the Select would, then a seeded walk."""
    await pilot.press("3")
    pilot.app.query_one("#model").value = "ins"
    await pilot.pause()
    assert pilot.app.settings.model == "ins"
    feed(pilot.app, seconds=24.0, seed=3, scenario="walk", sensor=WALK_SENSOR)
    await pilot.pause()


def test_ins_walk_track_and_attitude_80x24(snap_compare):
    assert snap_compare(_app(), terminal_size=(80, 24), run_before=_walk_with_ins)


def test_ins_walk_tiny_terminal_40x12(snap_compare):
    assert snap_compare(_app(), terminal_size=(40, 12), run_before=_walk_with_ins)


def test_raw_view_80x24(snap_compare):
    assert snap_compare(_app("--raw"), terminal_size=(80, 24), run_before=_fed)


def test_raw_view_tiny_terminal_40x12(snap_compare):
    assert snap_compare(_app("--raw"), terminal_size=(40, 12), run_before=_fed)


def test_send_line_sent_and_answered_80x24(snap_compare):
    async def before(pilot):
        await _fed(pilot)
        app = pilot.app
        app.dialog.extend(["← IMU ready", "→ rate 200⏎", "← ok rate 200"])
        app.query_one("#rawpanel").show_dialog(list(app.dialog))
        await pilot.press("s")
        line = app.query_one("#send-line")
        line.cursor_blink = False  # the same frame on every run
        line.value = "rate 400"
        await pilot.pause()
        app._redraw()  # the raw view's first frame, not left to the timer
        await pilot.pause()

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


REFUSED = (
    "socket://127.0.0.1:7000: connection refused (is the server or `imu-tui --emulate` running?)"
)


def _lost(pilot) -> None:
    """A long status (a saved recording) and then the link lost."""
    app = pilot.app
    # as after a recording was stopped (the file itself is not needed here)
    app.recorder.path, app.recorder.rows = Path("recordings/imu-20261215-101010.csv"), 123456
    stats = Stats(
        state="lost", retry_in_s=2.0, lines=1400, samples=1400, last_error=f"link lost: {REFUSED}"
    )
    app.on_source_status(SourceStatus(stats, [], [], None))


@pytest.mark.parametrize("size", [(80, 24), (40, 12)], ids=["80x24", "40x12"])
def test_warning_row_under_a_long_status(snap_compare, size):
    async def before(pilot):
        await _fed(pilot)
        _lost(pilot)
        await pilot.pause()

    assert snap_compare(_app(), terminal_size=size, run_before=before)


def test_retry_at_start_80x24(snap_compare):
    async def before(pilot):
        stats = Stats(state="connecting", retry_in_s=0.8, last_error=REFUSED)
        pilot.app.on_source_status(SourceStatus(stats, [], [], None))
        await pilot.pause()

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


def test_stale_message_cleared_once_streaming_80x24(snap_compare):
    async def before(pilot):
        stats = Stats(state="connecting", retry_in_s=0.8, last_error=REFUSED)
        pilot.app.on_source_status(SourceStatus(stats, [], [], None))
        await _fed(pilot)  # streaming: the refusal goes
        assert "refused" not in str(pilot.app.query_one("#status").render())

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


def test_tare_done_80x24(snap_compare):
    async def before(pilot):
        await pilot.press("t")  # then the bench: still for its first 3 s
        await _fed(pilot)
        assert pilot.app.engine.calibration is not None

    assert snap_compare(_app(), terminal_size=(80, 24), run_before=before)


async def _what_if(pilot) -> None:
    """The bench, then the wrong model: the filters re-run over the same samples."""
    await _fed(pilot)
    await pilot.press("e")
    assert len(pilot.app.table) > 1000


@pytest.mark.parametrize("size", [(80, 24), (40, 12)], ids=["80x24", "40x12"])
def test_what_if_wrong_model(snap_compare, size):
    assert snap_compare(_app(), terminal_size=size, run_before=_what_if)


def _replay_sought_back(tmp_path):
    """A replay (a fake wall clock) 12 s in, sought back 5 s, then 1 s on; fed
    through the app's own handlers as the reader thread would."""
    from imu_tui.io.recording import RecordingWriter
    from imu_tui.tui.messages import Seeked
    from imu_tui.tui.sources import ReplaySource

    rec = simulate("bench", duration_s=30.0, rate_hz=100.0, seed=0)
    path = tmp_path / "bench.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5"}) as w:
        w.write(rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    clock = [100.0]
    src = ReplaySource(str(path), speed=2.0, clock=lambda: clock[0])
    src.label = "replay bench.csv"  # (not the temporary folder: the same on every run)

    async def before(pilot):
        app = pilot.app
        src.start()
        app.source = src

        def release(seconds: float) -> None:
            for _ in range(int(seconds * 10)):
                clock[0] += 0.1
                b = src.read_batch(timeout=0.0)
                if len(b):
                    est, gen = app.engine.process(b)
                    app.on_data_batch(DataBatch(b, est, gen))

        release(6.0)  # 12 s of the file at ×2
        assert src.seek(-5.0)
        app.engine.configure(app.engine.settings)
        app.on_seeked(Seeked(src.position_s))
        release(3.0)
        stats = Stats(state="streaming", lines=1800, samples=1800, line_rate_hz=200.0)
        app.on_source_status(SourceStatus(stats, [], [], None))
        app._redraw()
        await pilot.pause()

    return before


@pytest.mark.parametrize("size", [(80, 24), (40, 12)], ids=["80x24", "40x12"])
def test_replay_sought_back(snap_compare, tmp_path, size):
    assert snap_compare(
        _app("--replay", "x.csv"), terminal_size=size, run_before=_replay_sought_back(tmp_path)
    )
