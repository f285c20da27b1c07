"""The strapdown model ``ins`` in the TUI: the model choice, the nav-frame axes,
the x-y track, the roll/pitch/yaw readout, and the way back to the λ plot.

The Pilot tests replay a seeded simulated walk (written with ``--simulate walk``
into tmp_path, with its nav truth) and compare what the app shows with that
truth; the rest checks the plain-numpy parts (``insview``, ``decimate_path``)
against reference values.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_tui_app import (  # (tests/ is on sys.path)
    press,
    status_text,
    stop_and_go_server,
    wait_for,
)
from test_tui_snapshots import WALK_SENSOR

from imu_tui.cli import build_parser
from imu_tui.cli import main as cli_main
from imu_tui.tui.app import ImuApp
from imu_tui.tui.buffers import RingTable, decimate_path
from imu_tui.tui.engine import Engine, series_names
from imu_tui.tui.insview import equal_limits, ins_view, nice_ticks, path_length
from imu_tui.tui.sources import Batch
from imu_tui.tui.widgets.plots import CountingPlot

READOUT = re.compile(r"kf r ([+-]\d+\.\d)° p ([+-]\d+\.\d)° y ([+-]\d+\.\d)°")
BRAILLE = re.compile("[\u2801-\u28ff]")


def _args(*argv: str):
    return build_parser().parse_args(list(argv))


@pytest.fixture
def walk(tmp_path):
    """A 24 s simulated walk (seed 3) and its truth columns, read back from the file."""
    path = tmp_path / "walk.csv"
    argv = ["--simulate", "walk", "--out", str(path), "--duration", "24", "--seed", "3"]
    assert cli_main([*argv, "--sensor", WALK_SENSOR, "--quiet"]) == 0
    table = np.genfromtxt(path, delimiter=",", names=True)
    want = ("px_true_m", "py_true_m", "roll_true_rad", "pitch_true_rad")
    return path, {name: table[name] for name in want}


def _track(app) -> str:
    """The bottom plot: its legend row (title and names), then the canvas and ticks
    as plotext draws them."""
    legend = str(app.query_one("#legend-lambda").render())
    return legend + "\n" + app.query_one("#plot-lambda", CountingPlot).plt.build()


async def test_ins_on_a_replayed_walk_shows_the_track_and_the_attitude(walk, tmp_path):
    path, truth = walk
    args = _args("--replay", str(path), "--speed", "6")
    app = ImuApp(args, connect=False, recordings=tmp_path, list_ports=list, redraw_hz=5)
    async with app.run_test(size=(100, 30)) as pilot:
        await press(pilot, "3")
        app.query_one("#model").value = "ins"  # as the Select would set it
        await wait_for(pilot, lambda: app.settings.model == "ins", "the ins model")
        assert app.engine._pipe.config.model.name == "ins"
        assert app.lower_plot == "track"
        # the axis choice offers the nav frame's z; `a` reaches it
        assert app.query_one("#filters").axes == ("x", "y", "z")
        await press(pilot, "a", "a")
        assert app.settings.axis == "z"
        await wait_for(pilot, lambda: app.redraws > 0, "a redraw")
        assert "nav velocity z [m/s]" in str(app.query_one("#legend-velocity").render())
        app.action_connect()
        await wait_for(pilot, lambda: app.ins is not None and app.ins.aligned, "the alignment")
        await wait_for(pilot, lambda: app.ins.path_m > 1.0, "a first metre of path")
        first = app.ins.path_m
        await wait_for(pilot, lambda: app.ins.path_m > first + 3.0, "the path to grow")
        await wait_for(pilot, lambda: app.samples_seen == 2400, "the whole replay")
        await wait_for(pilot, lambda: "finished" in status_text(app), "the end")
        await wait_for(pilot, lambda: app.redraws > 0 and not app._dirty, "the last redraw")
        # positions: NaN only before the alignment, finite from there on
        x, y = app.table.column("p_kf_x_m"), app.table.column("p_kf_y_m")
        ok = np.isfinite(x) & np.isfinite(y)
        start = int(np.argmax(ok))
        assert 0 < start < 300 and ok[start:].all()
        # the path the app shows is the walk's (the truth file's), within 5 %
        true_path = float(np.hypot(np.diff(truth["px_true_m"]), np.diff(truth["py_true_m"])).sum())
        assert app.ins.path_m == pytest.approx(true_path, rel=0.05)
        # the track plot has the path, drawn in braille, and the newest position
        track = _track(app)
        assert "track x-y [m]" in track and "●" in track
        assert len(BRAILLE.findall(track)) > 20
        # the readout: degrees, the numbers of the shown filter, near the truth
        m = READOUT.search(status_text(app))
        assert m, status_text(app)
        roll, pitch, yaw = (float(v) for v in m.groups())
        assert (roll, pitch, yaw) == tuple(round(v, 1) for v in app.ins.rpy_deg["kf"])
        assert roll == pytest.approx(np.degrees(truth["roll_true_rad"][-1]), abs=3.0)
        assert pitch == pytest.approx(np.degrees(truth["pitch_true_rad"][-1]), abs=3.0)
        info = str(app.query_one("#ins-info").render())
        assert "roll  pitch   yaw °" in info and f"{pitch:+6.1f}" in info


async def test_switching_back_to_velocity_restores_the_lambda_plot(walk, tmp_path):
    path, _ = walk
    args = _args("--replay", str(path), "--speed", "2", "--model", "ins")
    app = ImuApp(args, recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        assert app.lower_plot == "track" and app.settings.model == "ins"
        await wait_for(pilot, lambda: app.ins is not None and app.ins.path_m > 1.0, "a path")
        await wait_for(pilot, lambda: "track x-y" in _track(app), "the track plot")
        await press(pilot, "p")  # the replay clock stands: the rest of the file waits
        assert app.paused and app.samples_seen < 2400
        await press(pilot, "n")  # the other bottom plots of ins, then the track again
        assert app.lower_plot == "lambda"
        await press(pilot, "n", "n", "n")
        assert app.lower_plot == "track"
        await press(pilot, "a", "a")  # z: the nav frame's, gone with the velocity model
        assert app.settings.axis == "z"
        app.query_one("#model").value = "velocity"
        await wait_for(pilot, lambda: app.settings.model == "velocity", "the velocity model")
        assert app.lower_plot == "lambda" and app.settings.axis == "x"
        assert app.query_one("#filters").axes == ("x", "y")
        assert app.ins is None and not app.query_one("#ins-info").display
        assert "p_kf_x_m" not in app.table.columns
        await press(pilot, "p")
        await wait_for(pilot, lambda: len(app.table) > 50, "velocity estimates")
        await wait_for(pilot, lambda: "log10 λ x" in _track(app), "the λ plot back")
        assert "track" not in _track(app) and not READOUT.search(status_text(app))


async def test_switching_to_ins_live_on_a_port(tmp_path):
    """The emulator's bench stream over a socket (the serial path): ins chosen while
    it streams aligns at a stop and moves the track, with no pipeline problem."""
    srv = stop_and_go_server(5)
    try:
        args = _args("--port", srv.url, "--stance", "still", "--filter", "kf,afkf1")
        app = ImuApp(args, recordings=tmp_path, list_ports=list, redraw_hz=5)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: len(app.table) > 100, "velocity estimates")
            app.query_one("#model").value = "ins"
            await wait_for(pilot, lambda: app.settings.model == "ins", "the ins model")
            assert app.engine._pipe.config.stance == "still"
            await wait_for(pilot, lambda: app.ins is not None and app.ins.aligned, "alignment")
            await wait_for(pilot, lambda: app.ins.path_m > 0.2, "a stroke on the track")
            assert READOUT.search(status_text(app)) and "pipeline" not in status_text(app)
            assert app.ins.still is not None and 0.0 < app.ins.fraction <= 1.0
            assert set(app.ins.rpy_deg) == {"kf", "afkf1"}
            # flat on the bench: level within a few degrees
            assert all(abs(r) < 5 and abs(p) < 5 for r, p, _ in app.ins.rpy_deg.values())
    finally:
        srv.stop()


async def test_ins_has_no_model_error(tmp_path):
    app = ImuApp(_args("--model-error", "phi=0.9"), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        assert app.settings.error == "phi"
        app.query_one("#model").value = "ins"  # the preset is dropped, not refused
        await wait_for(pilot, lambda: app.settings.model == "ins", "the ins model")
        assert app.settings.error == "none" and app.query_one("#model-error").value == "none"
        await press(pilot, "e")
        assert app.settings.error == "none" and "not ins" in status_text(app)


# -- the pipeline adapter ----------------------------------------------------------------
def _walk_batches(seconds: float = 8.0, seed: int = 3):
    from imu_tui.simulation import SensorModel, simulate

    rec = simulate("walk", seconds, 100.0, seed, sensor=SensorModel(profile=WALK_SENSOR))
    fields = ("t_s", "seq", "accel_raw", "gyro_raw", "accel_mps2", "gyro_radps")
    return rec, lambda sl: Batch(*(getattr(rec, f)[sl] for f in fields))


def test_engine_runs_ins_on_the_nav_axes_and_waits_out_a_one_sample_first_batch():
    rec, batch = _walk_batches()
    engine = Engine(_args("--model", "ins", "--filter", "kf"))
    assert engine.axes == ("x", "y", "z")
    est, _ = engine.process(batch(slice(0, 1)))  # a replay's first row comes alone
    assert len(est.t_s) == 0
    parts = [engine.process(batch(slice(a, a + 50)))[0] for a in range(1, len(rec.t_s), 50)]
    t = np.concatenate([p.t_s for p in parts])
    np.testing.assert_array_equal(t, rec.t_s)  # the held row came out first, none lost
    names = set(series_names(("kf",), engine.axes, "ins"))
    assert set(parts[-1].series) <= names
    for col in ("p_kf_x_m", "p_kf_y_m", "roll_kf_rad", "yaw_kf_rad", "v_kf_z_mps", "still"):
        assert np.isfinite(parts[-1].series[col]).all(), col
    # the one-sample rule is only for the stream's start
    est, _ = engine.process(batch(slice(0, 1)))
    assert len(est.t_s) == 1


# -- insview and the path decimation ----------------------------------------------------
def _table(n: int = 400, seed: int = 0) -> tuple[RingTable, np.ndarray]:
    rng = np.random.default_rng(seed)
    table = RingTable(series_names(("kf", "afkf1"), ("x", "y", "z"), "ins"), capacity=n)
    t = np.arange(n) * 0.01
    xy = np.cumsum(rng.normal(0, 0.05, (n, 2)), axis=0)
    xy[:40] = np.nan  # before the alignment
    values = {"still": (t % 1.0 < 0.25).astype(float)}
    for f, off in (("kf", 0.0), ("afkf1", 0.5)):
        values[f"p_{f}_x_m"], values[f"p_{f}_y_m"] = xy[:, 0] + off, xy[:, 1]
        values[f"p_{f}_z_m"] = np.full(n, 0.1)
        for j, angle in enumerate(("roll", "pitch", "yaw")):
            values[f"{angle}_{f}_rad"] = np.full(n, 0.1 * (j + 1) + off)
    values["yaw_kf_rad"][-5:] = np.nan  # newest rows not finite: the last finite counts
    table.append(t, values)
    return table, xy


def test_ins_view_reads_the_newest_attitude_position_and_the_path():
    table, xy = _table()
    view = ins_view(table, ("kf", "afkf1"), 1.0)
    assert view.shown == "kf" and view.aligned and view.still is False
    np.testing.assert_allclose(view.rpy_deg["kf"], np.degrees([0.1, 0.2, 0.3]), rtol=1e-6)
    np.testing.assert_allclose(view.rpy_deg["afkf1"], np.degrees([0.6, 0.7, 0.8]), rtol=1e-6)
    np.testing.assert_allclose(view.position_m, [*xy[-1], 0.1], rtol=1e-6)
    ref = float(np.sum(np.hypot(*np.diff(xy[40:].astype(np.float32), axis=0).T)))
    assert view.path_m == pytest.approx(ref, rel=1e-5)
    assert view.fraction == pytest.approx(0.25, abs=0.011)
    assert view.line() == "kf r +5.7° p +11.5° y +17.2°"
    lines = view.lines().splitlines()
    assert lines[0].startswith("○ moving  25%") and lines[2].startswith("kf     +5.7")
    assert lines[-1] == f"at {xy[-1, 0]:+.1f} {xy[-1, 1]:+.1f} m · path {view.path_m:.1f} m"


def test_ins_view_before_data_and_before_the_alignment():
    table = RingTable(series_names(("kf",), ("x", "y"), "ins"), capacity=10)
    assert ins_view(table, ("kf",), 10.0).line() == "ins: no data yet"
    table.append(np.arange(3) * 0.01, {"still": np.ones(3)})  # still, no estimate yet
    view = ins_view(table, ("kf",), 10.0)
    assert not view.aligned and view.still is True and view.path_m == 0.0
    assert "aligning" in view.line() and "aligning" in view.lines()


def test_path_length_skips_nan_rows():
    xy = np.array([[0, 0], [3, 4], [np.nan, 1], [3, 5]], dtype=float)
    assert path_length(xy) == pytest.approx(6.0)
    assert path_length(xy[:1]) == 0.0


@pytest.mark.parametrize("n,k", [(10_000, 300), (301, 300), (50, 300), (1000, 2)])
def test_decimate_path_keeps_the_ends_and_spaces_points_evenly(n, k):
    rng = np.random.default_rng(n)
    xy = np.cumsum(rng.standard_normal((n, 2)), axis=0)
    xy[n // 2] = np.nan  # a NaN row is dropped, never drawn
    out = decimate_path(xy, k)
    finite = xy[np.isfinite(xy).all(axis=1)]
    assert out.shape[0] == min(k, finite.shape[0]) and np.isfinite(out).all()
    np.testing.assert_array_equal(out[0], finite[0])
    np.testing.assert_array_equal(out[-1], finite[-1])  # the newest position is kept
    idx = np.array([np.flatnonzero((finite == p).all(axis=1))[0] for p in out])
    assert np.all(np.diff(idx) > 0)  # input points, in order
    if finite.shape[0] > k:
        assert np.ptp(np.diff(idx)) <= 1  # evenly spaced by index


@pytest.mark.parametrize(
    "x,y,cols,rows",
    [((0, 40), (0, 10), 42, 5), ((-1, 1), (-20, 3), 60, 10), ((2, 2), (5, 5), 30, 6)],
)
def test_equal_limits_give_the_same_metres_per_dot_on_both_axes(x, y, cols, rows):
    (x0, x1), (y0, y1) = equal_limits(x, y, cols, rows)
    # a braille dot: half a column wide, a quarter of a (twice as tall) row high
    assert (x1 - x0) / (2 * cols) == pytest.approx((y1 - y0) / (4 * rows))
    assert x0 <= x[0] and x1 >= x[1] and y0 <= y[0] and y1 >= y[1]  # the data inside
    # and no wider than needed: one axis is the data range plus the margin
    tight = [(x1 - x0) / max(x[1] - x[0], 1e-9), (y1 - y0) / max(y[1] - y[0], 1e-9)]
    assert min(tight) == pytest.approx(1.1) or x[0] == x[1]


@pytest.mark.parametrize(
    "lo,hi,most", [(-10.2, 16.9, 4), (-6.9, 0.6, 2), (0.001, 0.0042, 3), (-37.0, 512.0, 8)]
)
def test_nice_ticks_are_round_evenly_spaced_and_inside(lo, hi, most):
    ticks = np.array(nice_ticks(lo, hi, most))
    assert 2 <= ticks.shape[0] <= most
    assert ticks[0] >= lo and ticks[-1] <= hi
    step = np.diff(ticks)
    np.testing.assert_allclose(step, step[0])
    mantissa = step[0] / 10 ** np.floor(np.log10(step[0]))
    assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9
    np.testing.assert_allclose(ticks / step[0], np.round(ticks / step[0]), atol=1e-9)
    # the finest such step: a finer 1-2-5 step gives too many ticks
    finer = step[0] * {1: 0.5, 2: 0.5, 5: 0.4}[round(mantissa)]  # 1 -> 0.5, 2 -> 1, 5 -> 2
    assert np.floor(hi / finer) - np.ceil(lo / finer) + 1 > most


def test_the_readout_never_shows_minus_zero():
    from imu_tui.tui.insview import InsView

    view = InsView("kf", {"kf": (-0.04, 0.04, -179.96)}, None, 0.0, True, 0.5)
    assert view.line() == "kf r +0.0° p +0.0° y -180.0°"
    assert "kf     +0.0   +0.0 -180.0" in view.lines()
