"""zupt on real lifts (airbrakes-cx5-six-orientation: 1 kHz MicroStrain, at rest, lifted, put back).

Vertical axis only (sensor frame), gravity = |mean| of the first second of rest.
Thresholds for this 1 kHz IMU (rest std up to 0.15 m/s² per axis, the end rest
only 0.06–0.2 s long and in a slightly different pose after the lift):
``--zupt-window 0.05 --zupt-std 0.2 --zupt-atol 1.0 --zupt-hold 0``.
"""

import csv
import gzip
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from imu_tui.cli import build_parser
from imu_tui.pipeline import Pipeline, PipelineConfig

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
FOLDER = DATA / "airbrakes-cx5-six-orientation"
G = 9.80665
THRESHOLDS = [
    "--zupt-window",
    "0.05",
    "--zupt-std",
    "0.2",
    "--zupt-atol",
    "1.0",
    "--zupt-hold",
    "0",
]

pytestmark = pytest.mark.skipif(not FOLDER.is_dir(), reason=f"{FOLDER} not present")


def load(name: str):
    """Raw rows (scaledAccel filled): t (s), accel (m/s², from g), gyro (rad/s)."""
    with gzip.open(FOLDER / f"{name}.csv.gz", "rt", newline="") as fh:
        rows = [
            [r["timestamp"], r["scaledAccelX"], r["scaledAccelY"], r["scaledAccelZ"]]
            + [r["scaledGyroX"], r["scaledGyroY"], r["scaledGyroZ"]]
            for r in csv.DictReader(fh)
            if r["scaledAccelX"]
        ]
    ns = np.array([int(r[0]) for r in rows], dtype=np.int64)
    v = np.array([[float(x) for x in r[1:]] for r in rows])
    return (ns - ns[0]) * 1e-9, v[:, :3] * G, v[:, 3:]


def final_velocities(name: str, axis: str):
    t, acc, gyro = load(name)
    g = float(np.linalg.norm(acc[t < 1.0].mean(axis=0)))  # gravity from the initial rest
    argv = ["--batch", f"{name}.csv", "--model", "zupt", "--filter", "kf", "--axes", axis]
    cfg = PipelineConfig.from_args(
        build_parser().parse_args(argv + ["--gravity", str(g)] + THRESHOLDS)
    )
    pipe = Pipeline(cfg)
    ests = [pipe.process(SimpleNamespace(t_s=t, accel_mps2=acc, gyro_radps=gyro)), pipe.flush()]
    ests = [e for e in ests if len(e)]
    v_meas = np.concatenate([e.v_meas[:, 0] for e in ests])
    v_zupt = np.concatenate([e.filters["kf"].x[:, 0] for e in ests])
    still = np.concatenate([e.still for e in ests])
    return t, v_meas[-1], v_zupt[-1], still, pipe


@pytest.mark.parametrize("name, axis", [("xminus", "x"), ("zplus", "z"), ("zminus", "z")])
def test_final_velocity_closer_to_zero_with_zupt(name, axis):
    t, plain, zupt, still, pipe = final_velocities(name, axis)
    print(f"\n{name}: final v, plain integration {plain:+.4f} m/s, zupt {zupt:+.4f} m/s")
    assert still[t < 1.0].mean() > 0.8  # the initial rest is found
    assert still[t > t[-1] - 0.6].any()  # and a rest after the lift
    assert abs(zupt) < abs(plain)
    assert abs(zupt) < 0.01


def test_yplus_does_not_end_at_rest_and_zupt_says_so():
    # yplus's last 30 ms still turn at ~0.9 rad/s with 1 m/s² swings: no rest at the end,
    # so zupt cannot pin the final velocity there (it still uses the initial rest)
    t, plain, zupt, still, pipe = final_velocities("yplus", "y")
    print(f"\nyplus: final v, plain integration {plain:+.4f} m/s, zupt {zupt:+.4f} m/s")
    assert still[t < 1.0].mean() > 0.8
    assert not still[t > t[-1] - 0.3].any()
    assert np.isfinite(zupt)


POLOLU = DATA / "pololu-minimu9v5-raw" / "data_polulu.txt"


@pytest.mark.skipif(not POLOLU.is_file(), reason=f"{POLOLU} not present")
def test_default_thresholds_find_the_rests_of_a_real_minimu9_v5():
    # a real MinIMU-9 v5 (LSM6DS33 at ±2 g, 0.061 mg and 4.375 mdps per count, ~143 Hz):
    # at rest for ~14 s with x up, turned over by hand (14–18 s), at rest again with x down
    d = np.loadtxt(POLOLU)
    t = d[:, 9] / 1000.0
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, acc = t[keep], d[keep, 0:3] * 0.061e-3 * G
    gyro = np.deg2rad(d[keep, 3:6] * 4.375e-3)
    from imu_tui.estimation.stillness import StillnessDetector

    det = StillnessDetector()
    still = det.process(t, acc, gyro)
    print(f"\nMinIMU-9 v5: {100 * still.mean():.0f} % still, {det.periods} periods")
    assert det.warnings() == []
    # (the log's "rests" may be hand-held: the second one wobbles; with the old
    # 0.03 m/s^2 std threshold this board was never still at all)
    assert still[t < 14.0].mean() > 0.5 and still[t > 19.0].mean() > 0.2
    assert not still[(t > 14.5) & (t < 17.5)].any()  # the turn
