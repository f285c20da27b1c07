"""Tare (t): a short bias capture on a still board, then the velocities from zero;
the hint that asks for it on an uncalibrated live board, and the demo's own tare
on its first rest."""

from __future__ import annotations

import numpy as np
from test_tui_app import _args, press, status_text, wait_for  # (tests/ is on sys.path)

from imu_tui.tui.app import TARE_S, ImuApp
from imu_tui.tui.demo import EmulatorServer


def _span(app) -> float:
    """Seconds of estimates in the plot buffer."""
    t = app.table.t
    return float(t[-1] - t[0]) if len(t) else 0.0


def _drift(app, seconds: float) -> float:
    """|change of the measured x velocity| over the buffer's first ``seconds``, m/s."""
    t, v = app.table.t, app.table.column("v_meas_x_mps")
    k = int(np.searchsorted(t, t[0] + seconds))
    return abs(float(v[k] - v[0]))


async def test_tare_on_a_still_board_stops_the_drift(tmp_path):
    srv = EmulatorServer("static", rate_hz=200.0, seed=11).start()
    app = ImuApp(_args("--port", srv.url), recordings=tmp_path, list_ports=list, redraw_hz=2)
    try:
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: "press t (tare)" in status_text(app), "the hint")
            # uncalibrated and still: the measured velocity runs away with the bias
            await wait_for(pilot, lambda: _span(app) > 3.0, "3 s")
            drift_before = _drift(app, 3.0)
            bias_x = srv.sim.sensor.vec("bias_mps2")[0]
            assert drift_before > 0.5 * abs(bias_x) * 3.0  # ≈ bias × t
            await press(pilot, "t")
            assert app.capture is not None and f"{TARE_S:g} s" in status_text(app)
            await wait_for(pilot, lambda: app.capture is None, "the tare")
            cal = app.engine.calibration
            assert cal is not None and cal.kind == "bias-only" and app.engine.apply_calibration
            assert "press t" not in status_text(app) and "tared" in status_text(app)
            # the velocities restarted from zero, and now hardly move over 3 s
            await wait_for(
                pilot, lambda: len(app.table) and app.table.t[-1] - app.table.t[0] > 3.0, "3 s more"
            )
            t, v = app.table.t, app.table.column("v_meas_x_mps")
            k = int(np.searchsorted(t, t[0] + 3.0))
            assert abs(float(v[0])) < 0.01
            assert abs(float(v[k] - v[0])) < 0.1 * drift_before
    finally:
        srv.stop()


async def test_the_demo_tares_itself_on_its_first_rest(tmp_path):
    app = ImuApp(_args("--demo", "--seed", "2"), recordings=tmp_path, list_ports=list, redraw_hz=2)
    async with app.run_test(size=(80, 24)) as pilot:
        assert app.capture is not None  # started with the demo
        await wait_for(pilot, lambda: app.engine.calibration is not None, "the tare")
        assert app.engine.calibration.kind == "bias-only"
        assert "press t" not in status_text(app)
        assert any("tared" in line for line in app.problems.lines())
