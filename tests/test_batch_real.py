"""``--batch`` on a real third-party recording (../shared/data; skipped when absent):
a Pololu MinIMU-9 v5 raw-count log with jittery millisecond timestamps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
POLOLU = DATA / "pololu-minimu9v5-raw" / "data_polulu.txt"


@pytest.fixture
def pololu_csv(tmp_path: Path) -> Path:
    if not POLOLU.exists():
        pytest.skip(f"{POLOLU} not present (third-party data lives outside the project)")
    raw = np.loadtxt(POLOLU)  # acc xyz, gyr xyz, mag xyz (counts), t_accgyr_ms, t_mag_ms
    table = np.column_stack([raw[:, 9] / 1000.0, raw[:, 0:6]])
    path = tmp_path / "pololu.csv"
    header = "t_s,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw"
    np.savetxt(path, table, fmt=["%.3f"] + ["%d"] * 6, delimiter=",", header=header, comments="")
    return path


def test_real_minimu9v5_log_filters_with_x_found_vertical(pololu_csv, tmp_path):
    from test_batch import read_estimates, run_main

    out = tmp_path / "est.csv"
    args = ["--sensor", "minimu9v5", "--axes", "x,y", "--json", "--out", str(out)]
    proc = run_main(str(pololu_csv), *args)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["samples"] == 3653
    assert s["rate_hz"] == pytest.approx(3652 / 24.408, rel=1e-3)  # ≈ 150 Hz, Δt 3–7 ms
    for per_filter in s["results"].values():
        for r in per_filter.values():
            assert all(np.isfinite(r[k]) for k in ("mse_meas", "nis_mean", "lambda_mean"))
    header, data = read_estimates(out)
    t, vx = data[:, 0], data[:, header.index("v_meas_x_mps")]
    # the board rests with +x up for its first ~0.7 s: once 1 g is taken off x, the
    # measured velocity there only drifts with the residual (≈ 0.4 % of g) bias
    rest = t < t[0] + 0.6
    assert np.abs(vx[rest]).max() < 0.1  # with g left on x it would be ≈ 5.9 m/s
