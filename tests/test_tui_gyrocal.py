"""The TUI's gyro calibration pieces: the captures keep the gyro rows, the bias and
wizard fits add a gyro block, the gyro-bias capture (key g) keeps the calibration in
use, and the wizard shows held-out residuals."""

from __future__ import annotations

import numpy as np
import pytest
from test_tui_app import _args, press, wait_for

from imu_tui.calibration import Calibration, GyroCalibration
from imu_tui.errors import DataError
from imu_tui.simulation import Motion, Simulator
from imu_tui.tui.app import ImuApp
from imu_tui.tui.calfit import fit_bias, fit_gyro_bias, fit_six, pose_residuals
from imu_tui.tui.capture import POSES, SixPositionCapture, StaticCapture
from imu_tui.tui.demo import EmulatorServer

G = 9.80665


def static_capture(seconds=2.0, kind="gyro", seed=1, turn_radps=0.0):
    sim = Simulator("static", rate_hz=100.0, seed=seed)
    c = sim.next(int(seconds * 100) + 50)
    gyro = c.gyro_radps.copy()
    gyro[:, 2] += turn_radps * np.sin(np.arange(len(gyro)) / 10.0)  # a wobbling hand
    cap = StaticCapture(seconds, kind=kind)
    for part in np.array_split(np.arange(len(c.t_s)), 9):
        cap.feed(c.t_s[part], c.accel_mps2[part], gyro[part])
    return sim.sensor, cap


def test_static_capture_keeps_the_gyro_rows_and_none_without_a_gyro():
    sensor, cap = static_capture()
    assert cap.done and cap.samples.shape == (200, 3) and cap.gyro_samples.shape == (200, 3)
    bare = StaticCapture(1.0)
    bare.feed(np.arange(150) / 100.0, np.tile([0, 0, G], (150, 1)))
    assert bare.done and bare.gyro_samples is None
    with pytest.raises(ValueError, match="kind"):
        StaticCapture(1.0, kind="magnetometer")


def test_bias_capture_adds_a_bias_only_gyro_block():
    sensor, cap = static_capture(kind="accel")
    cal = fit_bias(cap.samples, G, gyro=cap.gyro_samples)
    assert cal.kind == "bias-only" and cal.gyro.kind == "bias-only"
    # the bias random walk and a 2 s mean: within 0.05 °/s of the sensor's turn-on bias
    np.testing.assert_allclose(cal.gyro.bias, sensor.vec("gyro_bias_radps"), atol=np.radians(0.05))


def test_gyro_bias_capture_keeps_the_accelerometer_and_a_full_gyro_matrix():
    sensor, cap = static_capture()
    M = np.eye(3) * 1.02 + 0.003
    current = Calibration(
        kind="six-position", bias=(0.1, 0.2, 0.3), matrix=np.diag([1.01, 0.99, 1.0])
    )
    current = current.with_gyro(GyroCalibration("full", (0.5, 0.5, 0.5), M))
    cal = fit_gyro_bias(cap, current)
    assert cal.kind == "six-position" and cal.bias == current.bias
    assert cal.gyro.kind == "full" and np.array_equal(cal.gyro.matrix_array, M)
    np.testing.assert_allclose(cal.gyro.bias, sensor.vec("gyro_bias_radps"), atol=np.radians(0.05))
    fresh = fit_gyro_bias(cap, None)  # nothing in use: identity with a bias-only block
    assert fresh.kind == "bias-only" and fresh.bias == (0, 0, 0) and fresh.gyro.kind == "bias-only"


def test_gyro_bias_capture_refuses_a_turning_board_and_a_link_without_gyro():
    _, cap = static_capture(turn_radps=np.radians(10.0))
    with pytest.raises(DataError, match="gyro rate wanders"):
        fit_gyro_bias(cap, None)
    bare = StaticCapture(0.5, kind="gyro")
    bare.feed(np.arange(100) / 100.0, np.tile([0, 0, G], (100, 1)))
    with pytest.raises(DataError, match="no gyro rates"):
        fit_gyro_bias(bare, None)


def test_wizard_fit_has_the_gyro_bias_and_held_out_residuals():
    sim = Simulator("six-position", rate_hz=100.0, seed=3, motion=Motion(pose_s=3.0, turn_s=1.0))
    wiz = SixPositionCapture(capture_s=1.5)
    for _ in range(600):
        c = sim.next(5)
        wiz.feed(c.t_s, c.accel_mps2, c.gyro_radps)
        if wiz.state == "done":
            break
    assert wiz.state == "done"
    cal = fit_six(wiz, G)
    assert cal.gyro.kind == "bias-only"
    np.testing.assert_allclose(
        cal.gyro.bias, sim.sensor.vec("gyro_bias_radps"), atol=np.radians(0.05)
    )
    res = pose_residuals(cal, wiz, G)
    inside = np.abs(cal.residuals(np.array([wiz.captured[p].mean for p in POSES])))
    assert np.max(inside) < 1e-9  # six poses, six parameters: 0 by construction
    assert set(res) == set(POSES)
    # held out: the noise of half a 1.5 s pose (0.09 mg/√Hz class part): above 0, below 2 mg
    assert all(1e-7 < r < 2e-3 * G for r in res.values())


async def test_gyro_bias_key_in_the_app(tmp_path):
    """Key g on a live (emulated) static board: the gyro block comes from the capture,
    the accelerometer calibration in use stays."""
    srv = EmulatorServer("static", rate_hz=100.0, seed=6).start()
    app = ImuApp(_args("--port", srv.url), recordings=tmp_path, list_ports=list)
    try:
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_for(pilot, lambda: app.samples_seen > 0, "samples")
            app.query_one("#capture-seconds").value = "0.5"
            await press(pilot, "b")  # accelerometer bias (and gyro bias) first
            await wait_for(pilot, lambda: app.capture is None, "the bias capture")
            first = app.engine.calibration
            assert first.gyro is not None and first.gyro.kind == "bias-only"
            await press(pilot, "g")
            await wait_for(pilot, lambda: app.capture is None, "the gyro capture")
            cal = app.engine.calibration
            assert cal is not first and cal.bias == first.bias
            np.testing.assert_allclose(
                cal.gyro.bias, srv.sim.sensor.vec("gyro_bias_radps"), atol=np.radians(0.1)
            )
            assert app.engine._pipe.config.calibration is cal
            assert "gyro bias-only bias" in str(app.query_one("#cal-current").render())
    finally:
        srv.stop()


def test_recording_with_a_calibration_applies_its_gyro_block(tmp_path):
    """The sidecar says the calibration (gyro block included) was applied: the gyro
    columns in SI are calibrated like the acceleration; the raw counts are kept."""
    import csv
    import json
    from types import SimpleNamespace

    from imu_tui.tui.recorder import Recorder

    n = 20
    rng = np.random.default_rng(3)
    batch = SimpleNamespace(
        t_s=np.arange(n) / 100.0,
        seq=np.arange(n),
        accel_raw=rng.integers(-100, 100, (n, 3)),
        gyro_raw=rng.integers(-100, 100, (n, 3)),
        accel_mps2=rng.normal(0, 1, (n, 3)) + [0, 0, G],
        gyro_radps=rng.normal(0, 0.1, (n, 3)),
    )
    gyro = GyroCalibration("full", (0.01, -0.02, 0.03), np.eye(3) * 1.01 + 0.002)
    cal = Calibration(kind="bias-only", bias=(0.1, 0.0, 0.0), matrix=np.eye(3)).with_gyro(gyro)
    rec = Recorder(tmp_path)
    rec.calibration = cal
    path = rec.start({"sensor": "test"})
    assert rec.write(batch) is None
    rec.stop()
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    w = np.array([[float(r[f"g{c}_radps"]) for c in "xyz"] for r in rows])
    np.testing.assert_allclose(w, gyro.apply(batch.gyro_radps), rtol=1e-6, atol=1e-9)
    raw = np.array([[int(r[f"g{c}_raw"]) for c in "xyz"] for r in rows])
    np.testing.assert_array_equal(raw, batch.gyro_raw)
    meta = json.loads(path.with_name(path.name + ".meta.json").read_text())
    assert meta["calibration"]["gyro"]["kind"] == "full"
