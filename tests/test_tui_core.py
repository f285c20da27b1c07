"""The TUI's non-visual parts: ring buffers, decimation, calibration captures,
the pipeline adapter and the recorder (no textual needed, no terminal)."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from imu_tui.cli import build_parser
from imu_tui.tui.buffers import RingTable, decimate
from imu_tui.tui.capture import POSES, SixPositionCapture, StaticCapture


def _args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


# -- ring buffer ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ring_table_keeps_exactly_the_last_rows(seed):
    rng = np.random.default_rng(seed)
    cap = 97
    table = RingTable(["a", "b"], capacity=cap)
    all_t, all_a = [], []
    t0 = 0.0
    for _ in range(60):
        n = int(rng.integers(0, 150))  # sometimes more than the capacity at once
        t = t0 + np.arange(n) * 0.01
        t0 += n * 0.01
        a = rng.standard_normal(n)
        table.append(t, {"a": a})  # "b" missing -> NaN
        all_t.append(t)
        all_a.append(a)
        ref_t = np.concatenate(all_t)[-cap:]
        ref_a = np.concatenate(all_a)[-cap:].astype(np.float32)
        assert len(table) == ref_t.shape[0]
        np.testing.assert_array_equal(table.t, ref_t)
        np.testing.assert_array_equal(table.column("a"), ref_a)
        assert np.isnan(table.column("b")).all()
    assert table.total == sum(x.shape[0] for x in all_t)


def test_ring_table_window_and_clear():
    table = RingTable(["v"], capacity=1000)
    t = np.arange(500) * 0.1  # 0 .. 49.9 s
    table.append(t, {"v": t})
    sl = table.window(10.0)
    assert table.t[sl][0] == pytest.approx(39.9)
    assert table.t[sl][-1] == pytest.approx(49.9)
    table.clear()
    assert len(table) == 0 and table.window(10.0) == slice(0, 0)
    assert table.total == 500


def test_ring_table_rejects_bad_capacity():
    with pytest.raises(ValueError, match="capacity"):
        RingTable(["v"], capacity=0)


# -- decimation ----------------------------------------------------------------------
@pytest.mark.parametrize("n,width", [(10_000, 50), (12_345, 77), (101, 50), (40, 50)])
def test_decimate_keeps_each_columns_min_and_max(n, width):
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = rng.standard_normal(n)
    y[n // 3] = 50.0  # a one-sample spike must survive
    td, yd = decimate(t, y, width)
    assert yd.shape[0] <= max(2 * width, n)
    assert yd.shape[0] <= 2 * width or n <= 2 * width
    assert 50.0 in yd and y.min() in yd
    assert np.all(np.diff(td) > 0)  # in time order
    # every point is an input point
    idx = np.searchsorted(t, td)
    np.testing.assert_array_equal(y[idx], yd)
    if n > 2 * width:  # each group's extremes are there (reference loop)
        edges = np.linspace(0, n, width + 1).astype(int)
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            if hi > lo:
                assert y[lo:hi].min() in yd and y[lo:hi].max() in yd


def test_decimate_drops_nan():
    t = np.arange(10.0)
    y = np.where(t % 2 == 0, t, np.nan)
    td, yd = decimate(t, y, 100)
    np.testing.assert_array_equal(td, [0, 2, 4, 6, 8])
    np.testing.assert_array_equal(yd, [0, 2, 4, 6, 8])


# -- calibration captures --------------------------------------------------------------
def test_static_capture_collects_the_asked_seconds():
    cap = StaticCapture(2.0)
    t = np.arange(0, 300) / 100.0  # 3 s at 100 Hz, fed in 7 pieces
    a = np.tile([0.1, -0.2, 9.8], (300, 1))
    for part in np.array_split(np.arange(300), 7):
        cap.feed(t[part], a[part])
    assert cap.done and cap.progress == 1.0
    assert cap.samples.shape == (200, 3)  # exactly t < 2 s
    with pytest.raises(ValueError, match="duration_s"):
        StaticCapture(0)


def test_six_position_wizard_on_a_simulated_capture_recovers_the_bias():
    from imu_tui.simulation import Motion, Simulator
    from imu_tui.tui.calfit import fit_six, pose_residuals

    rate = 100.0
    sim = Simulator("six-position", rate_hz=rate, seed=3, motion=Motion(pose_s=3.0, turn_s=1.0))
    wiz = SixPositionCapture(capture_s=1.5)
    states = set()
    for _ in range(int(30 * rate / 5)):  # 5-sample batches, at most 30 s
        c = sim.next(5)
        wiz.feed(c.t_s, c.accel_mps2)
        states.add(wiz.state)
        if wiz.state == "done":
            break
    assert wiz.state == "done", (wiz.captured.keys(), states)
    assert set(wiz.captured) == set(POSES)
    assert {"waiting", "settling", "capturing"} <= states
    for p, cap in wiz.captured.items():  # each capture is of the face it claims
        j = "xyz".index(p[1])
        assert np.sign(cap.mean[j]) == (1 if p[0] == "+" else -1)
        assert cap.samples.shape[0] >= 1.5 * rate - 5
    cal = fit_six(wiz, gravity=9.80665)
    np.testing.assert_allclose(cal.bias_array, sim.sensor.vec("bias_mps2"), atol=5e-3)
    scale = 1.0 + np.asarray(sim.sensor.vec("scale_error"))
    np.testing.assert_allclose(1.0 / np.diag(cal.matrix_array), scale, atol=2e-3)
    res = pose_residuals(cal, wiz, 9.80665)
    assert set(res) == set(POSES) and max(res.values()) < 0.02


def test_six_position_wizard_restarts_a_pose_when_the_board_moves():
    rng = np.random.default_rng(7)
    wiz = SixPositionCapture(capture_s=1.0, settle_s=0.2)
    t = 0.0

    def feed(mean, seconds, noise=0.005):
        nonlocal t
        n = int(seconds * 100)
        tt = t + np.arange(n) / 100.0
        t = tt[-1] + 0.01
        wiz.feed(tt, np.asarray(mean) + noise * rng.standard_normal((n, 3)))

    feed([0, 0, 9.8], 1.2)  # still: settles, starts capturing, 0.5 s in
    assert wiz.state == "capturing"
    feed([0, 0, 9.8], 0.2, noise=1.0)  # shaken
    assert wiz.state in ("waiting", "settling") and "+z" not in wiz.captured
    feed([0, 0, 9.8], 2.5)
    assert "+z" in wiz.captured and wiz.next_pose == "-z"
    feed([0, 9.8, 0.0], 3.0)  # a face that is not next is taken too
    assert "+y" in wiz.captured and wiz.state == "waiting"
    feed([5, 5, 5], 3.0)  # no face up (tilted): nothing is captured
    assert len(wiz.captured) == 2


# -- the pipeline adapter -----------------------------------------------------------------
def test_engine_gives_the_numbers_of_the_pipeline():
    pytest.importorskip("imu_tui.estimation.bank", reason="estimation core not built yet")
    from imu_tui.pipeline import Pipeline, PipelineConfig
    from imu_tui.simulation import simulate
    from imu_tui.tui.engine import Engine, FilterSettings

    args = _args("--filter", "kf,afkf1", "--model-error", "phi=0.9")
    rec = simulate("bench", duration_s=8.0, rate_hz=100.0, seed=1)
    engine = Engine(args)
    assert engine.settings == FilterSettings(filters=("kf", "afkf1"), error="phi")
    pipe = Pipeline(PipelineConfig.from_args(args))
    got: dict[str, list[np.ndarray]] = {}
    ref: dict[str, list[np.ndarray]] = {}
    for part in np.array_split(np.arange(len(rec.t_s)), 13):
        batch = argparse.Namespace(t_s=rec.t_s[part], accel_mps2=rec.accel_mps2[part])
        est, _ = engine.process(batch)
        for k, v in est.series.items():
            got.setdefault(k, []).append(v)
        out = pipe.process(batch)
        if len(out) == 0:  # the first second is held back (vertical axis)
            continue
        ref.setdefault("v_meas_x_mps", []).append(out.v_meas[:, 0])
        ref.setdefault("v_afkf1_y_mps", []).append(out.filters["afkf1"].x[:, 1])
        ref.setdefault("lambda_afkf1_x", []).append(out.filters["afkf1"].lam[:, 0])
    for k, parts in ref.items():
        np.testing.assert_array_equal(np.concatenate(got[k]), np.concatenate(parts))
    assert np.concatenate(got["v_meas_x_mps"]).shape[0] > 600


def test_engine_settings_map_to_the_cli_options():
    from imu_tui.tui.engine import FilterSettings

    base = _args()
    s = FilterSettings(
        filters=("kf", "ffkf"),
        model="joint",
        error="q",
        q=2.0,
        r=1e-3,
        fading=1.5,
        lambda_max=100.0,
    )
    a = s.to_args(base)
    assert (a.filter, a.model, a.model_error) == ("kf,ffkf", "joint", "q=1e-4")
    assert (a.q, a.r, a.fading, a.lambda_max) == (2.0, 1e-3, 1.5, 100.0)
    assert base.filter != a.filter  # the base is not changed
    assert FilterSettings.from_args(a) == s.__class__(**{**s.__dict__, "axis": "x"})


# -- the recorder ---------------------------------------------------------------------------
def test_recorder_writes_the_contract_csv_and_sidecar(tmp_path):
    from imu_tui.io.recording import RECORDING_COLUMNS
    from imu_tui.simulation import simulate
    from imu_tui.tui.recorder import Recorder
    from imu_tui.tui.sources import Batch

    rec = simulate("bench", duration_s=4.0, rate_hz=50.0, seed=2)
    rec = type(rec).concat([rec])  # (a copy)
    sl = slice(100, 200)  # a recording started while streaming: t_s from 0
    for f in ("t_s", "seq", "accel_raw", "gyro_raw", "accel_mps2", "gyro_radps"):
        setattr(rec, f, getattr(rec, f)[sl])
    r = Recorder(tmp_path / "recs")
    assert r.status() is None
    path = r.start({"sensor": "minimu9v5", "port": "socket://x:1", "baud": 115200}, name="t")
    for part in np.array_split(np.arange(100), 4):
        b = Batch(
            rec.t_s[part],
            rec.seq[part],
            rec.accel_raw[part],
            rec.gyro_raw[part],
            rec.accel_mps2[part],
            rec.gyro_radps[part],
        )
        assert r.write(b) is None
    assert r.status() == (str(path), 100)
    assert r.stop() == (path, 100)
    assert r.write(b) is None and r.rows == 100  # closed: ignored
    lines = path.read_text().splitlines()
    assert tuple(lines[0].split(",")) == RECORDING_COLUMNS
    assert len(lines) == 101
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], rec.t_s - rec.t_s[0], atol=1e-6)  # from 0 s
    np.testing.assert_array_equal(data[:, 1], rec.seq)
    np.testing.assert_allclose(data[:, 8:11], rec.accel_mps2, atol=1e-5)
    meta = json.loads(path.with_name(path.name + ".meta.json").read_text())
    assert meta["port"] == "socket://x:1" and meta["baud"] == 115200
    path2 = r.start({}, name="t")  # same name again: a new file, the old one is kept
    r.stop()
    assert path2 != path and path.exists()


def test_bias_fit_refuses_a_board_that_moved():
    from imu_tui.errors import DataError
    from imu_tui.simulation import simulate
    from imu_tui.tui.calfit import fit_bias

    rec = simulate("bench", duration_s=12.0, rate_hz=100.0, seed=0)
    still = rec.accel_mps2[rec.t_s < 2.5]  # the bench rests for 3 s first
    cal = fit_bias(still, gravity=9.80665)
    assert cal.kind == "bias-only"
    moving = rec.accel_mps2[(rec.t_s > 3) & (rec.t_s < 12)]
    assert np.abs(rec.vel_true_mps[(rec.t_s > 3) & (rec.t_s < 12)]).max() > 0.1
    with pytest.raises(DataError, match="moved during the capture"):
        fit_bias(moving, gravity=9.80665)
    with pytest.raises(DataError, match="no samples"):
        fit_bias(np.zeros((0, 3)), gravity=9.80665)


def test_port_list_labels_show_device_description_and_ids():
    from imu_tui.io.serial_source import PortInfo
    from imu_tui.tui.widgets.connection import port_options

    ports = [
        PortInfo(
            "/dev/ttyACM0",
            by_id="/dev/serial/by-id/usb-Arduino_Uno-if00",
            vid_pid="2341:0043",
            description="Arduino Uno",
        ),
        PortInfo("/dev/ttyS0"),
    ]
    opts = port_options(ports)
    assert opts[0] == (
        "/dev/ttyACM0 Arduino Uno [2341:0043]",
        "/dev/serial/by-id/usb-Arduino_Uno-if00",
    )
    assert opts[1] == ("/dev/ttyS0", "/dev/ttyS0")


def test_a_custom_model_error_from_the_command_line_is_kept():
    from imu_tui.tui.engine import Engine, FilterSettings

    args = _args("--model-error", "phi=0.8,r=10")
    s = FilterSettings.from_args(args)
    assert s.error == "custom"
    assert s.to_args(args).model_error == "phi=0.8,r=10"
    err = Engine(args)._pipe.config.model.error
    assert (err.phi, err.r) == (0.8, 10.0)
    assert FilterSettings.from_args(_args("--model-error", "phi=0.9")).error == "phi"


# -- zupt indicator --------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_zupt_view_reads_the_newest_flag_window_fraction_and_bias(seed):
    from imu_tui.tui.zuptview import MOVING_MARK, STILL_MARK, zupt_view

    rng = np.random.default_rng(seed)
    n = 3000  # 30 s at 100 Hz
    t = np.arange(n) * 0.01
    still = (rng.random(n) < 0.4).astype(float)
    bias_kf = rng.normal(0.05, 0.01, n)
    bias_kf[-7:] = np.nan  # the newest finite value counts
    table = RingTable(["still", "bias_kf_x_mps2", "bias_afkf1_x_mps2"], capacity=n)
    table.append(t, {"still": still, "bias_kf_x_mps2": bias_kf})
    view = zupt_view(table, "x", ("kf", "afkf1"), 10.0)
    in_window = t >= t[-1] - 10.0
    assert view.fraction == pytest.approx(still[in_window].mean(), abs=1e-12)
    assert view.still == bool(still[-1])
    assert view.bias_mps2 == {"kf": pytest.approx(float(np.float32(bias_kf[-8])))}
    assert (STILL_MARK if still[-1] else MOVING_MARK) in view.line()
    assert f"{view.fraction:.0%}" in view.line() and "kf +0.0" in view.line()
    assert "afkf1" not in view.lines()  # no bias estimate: not shown


def test_zupt_view_without_data_says_so():
    from imu_tui.tui.zuptview import zupt_view

    table = RingTable(["still", "bias_kf_x_mps2"], capacity=10)
    view = zupt_view(table, "x", ("kf",), 10.0)
    assert view.still is None and "no data" in view.line()
    table.append(np.arange(3) * 0.01, {"bias_kf_x_mps2": np.ones(3)})  # still NaN: not zupt
    assert zupt_view(table, "x", ("kf",), 10.0).still is None


def test_recorder_marks_a_reconnect_the_source_reports(tmp_path):
    """A batch's ``breaks`` (rows after a reconnect) reach the sidecar's ``gaps``,
    as ``--record`` does, even when the Δt across the reconnect is short."""
    from imu_tui.tui.recorder import Recorder
    from imu_tui.tui.sources import Batch

    t = np.arange(20) * 0.01
    zeros = np.zeros((20, 3))
    r = Recorder(tmp_path / "recs")
    path = r.start({"sensor": "minimu9v5"}, name="t")
    first = Batch(t[:10], np.arange(10), zeros[:10], zeros[:10], zeros[:10], zeros[:10])
    second = Batch(t[10:], np.arange(10, 20), zeros[10:], zeros[10:], zeros[10:], zeros[10:])
    second.breaks = [0]  # the first row of this batch follows a reconnect
    assert r.write(first) is None and r.write(second) is None
    r.stop()
    meta = json.loads(path.with_name(path.name + ".meta.json").read_text())
    assert [(g["row"], g["reason"]) for g in meta["gaps"]] == [(10, "reconnect")]
