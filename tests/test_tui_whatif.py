"""What-if: changing the filters, model or model error re-runs the new filters
over the buffered input instead of wiping the history."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_tui_app import _args, press, status_text, wait_for  # (tests/ is on sys.path)

from imu_tui.simulation import simulate
from imu_tui.tui.app import ImuApp
from imu_tui.tui.engine import Engine
from imu_tui.tui.session import merge_batches
from imu_tui.tui.sources import Batch

pytest.importorskip("imu_tui.estimation.bank", reason="estimation core not built yet")


def _batches(seconds: float, seed: int, parts: int) -> list[Batch]:
    rec = simulate("bench", duration_s=seconds, rate_hz=100.0, seed=seed)
    cols = (rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    return [Batch(*(c[i] for c in cols)) for i in np.array_split(np.arange(len(rec.t_s)), parts)]


def _run(args, batches) -> dict[str, np.ndarray]:
    """A fresh pipeline of ``args`` over ``batches`` in one go: column -> values."""
    engine = Engine(args)
    est, _ = engine.process(merge_batches(batches))
    return est.series


def test_rerun_gives_the_numbers_of_the_new_pipeline_over_the_same_samples_then_goes_on():
    batches = _batches(12.0, seed=2, parts=24)
    engine = Engine(_args("--filter", "kf,afkf1"))
    for b in batches[:16]:
        engine.process(b)
    new = replace(engine.settings, error="phi")
    est, gen = engine.rerun(new)
    assert gen == engine.generation and engine._pipe.config.model.error.phi == pytest.approx(0.9)
    want = _run(_args("--filter", "kf,afkf1", "--model-error", "phi=0.9"), batches[:16])
    for col in ("v_meas_x_mps", "v_kf_x_mps", "lambda_afkf1_y", "nis_kf_x"):
        np.testing.assert_array_equal(est.series[col], want[col])
    # live from there: the same as the new pipeline over everything
    later = [engine.process(b)[0] for b in batches[16:]]
    every = _run(_args("--filter", "kf,afkf1", "--model-error", "phi=0.9"), batches)
    n = len(est.t_s)
    for col in ("v_kf_x_mps", "lambda_afkf1_x"):
        got = np.concatenate([est.series[col]] + [e.series[col] for e in later])
        np.testing.assert_allclose(got, every[col], rtol=1e-12, atol=1e-12)
        assert got.shape[0] > n


def test_the_what_if_input_is_bounded_by_whole_batches():
    batches = _batches(20.0, seed=3, parts=40)  # 50 rows each
    engine = Engine(_args())
    engine.history_rows = 300
    for b in batches:
        engine.process(b)
    assert 300 <= engine.history_len < 350
    est, _ = engine.rerun(replace(engine.settings, error="q"))
    assert len(est.t_s) == engine.history_len
    np.testing.assert_array_equal(
        est.t_s, np.concatenate([b.t_s for b in batches])[-len(est.t_s) :]
    )
    engine.reset()  # velocities from zero: nothing to re-run any more
    assert engine.history_len == 0 and engine.rerun(engine.settings)[0] is None


async def test_the_model_error_key_re_runs_the_filters_and_keeps_the_measured_velocity(tmp_path):
    from imu_tui.io.recording import RecordingWriter

    rec = simulate("bench", duration_s=30.0, rate_hz=100.0, seed=7)
    path = tmp_path / "bench.csv"
    with RecordingWriter(path, {"sensor": "minimu9v5"}) as w:
        w.write(rec.t_s, rec.seq, rec.accel_raw, rec.gyro_raw, rec.accel_mps2, rec.gyro_radps)
    app = ImuApp(_args("--replay", str(path), "--speed", "4"), recordings=tmp_path, list_ports=list)
    async with app.run_test(size=(80, 24)) as pilot:
        await wait_for(pilot, lambda: len(app.table) > 800, "8 s of estimates")
        await press(pilot, "p")  # the replay clock stands: nothing new arrives
        await wait_for(pilot, lambda: app.engine.history_len == app.samples_seen, "quiet")
        t0 = app.table.t.copy()
        meas0 = app.table.column("v_meas_x_mps").copy()
        kf0 = app.table.column("v_kf_x_mps").copy()
        await press(pilot, "e")  # wrong Φ: a what-if on the same samples
        assert app.settings.error == "phi" and "what-if" in status_text(app)
        # the re-run covers every buffered row: those shown before, plus any whose
        # batch was still on its way to the app (old-generation batches are dropped)
        n0 = t0.shape[0]
        assert len(app.table) >= n0
        np.testing.assert_array_equal(app.table.t[:n0], t0)
        np.testing.assert_array_equal(app.table.column("v_meas_x_mps")[:n0], meas0)
        kf1 = app.table.column("v_kf_x_mps")[:n0]
        assert np.isfinite(kf1).all() and np.max(np.abs(kf1 - kf0)) > 0.01
        assert np.all(np.diff(app.table.t) > 0)  # no row twice
        await press(pilot, "p")
        n = len(app.table)
        await wait_for(pilot, lambda: len(app.table) > n + 100, "live again, the new model")
        assert np.all(np.diff(app.table.t) > 0)
