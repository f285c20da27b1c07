"""Gyro calibration fit speed: ``fit_gyro`` on a seeded 2-minute turntable capture.

The simulated board rests between rotations about many axes (about 23 rotations);
its gyro has the default simulated scale, misalignment and bias errors. At each
rate the still poses are found, the accelerometer is fitted (full), and the time of
``fit_gyro`` (bias, rotations in 10 ms blocks, Levenberg–Marquardt on the 9
matrix entries) is the best of ``--repeat`` runs; the largest matrix-entry error
against the simulator's truth is printed beside it. Figures only: nothing is asserted.

    python benchmarks/gyro_fit.py [--seconds 120] [--rates 100,1000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from imu_tui.calibration import detect_static_segments, fit_full, group_poses
from imu_tui.calibration.gyro import GyroCapture, fit_gyro, split_turning
from imu_tui.simulation import SensorModel, Simulator


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=120.0)
    p.add_argument("--rates", default="100,1000")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    sensor = SensorModel(profile="minimu9v5:accel=4g,gyro=1000dps")
    print(f"{'rate Hz':>8} {'samples':>9} {'rotations':>9} {'fit s':>7} {'max |M - truth|':>16}")
    for rate in (float(r) for r in args.rates.split(",")):
        c = Simulator("turntable", rate_hz=rate, seed=1, sensor=sensor).next(
            int(args.seconds * rate)
        )
        segs = detect_static_segments(c.t_s, c.accel_mps2)
        accel = fit_full(np.array([q.mean_mps2 for q in group_poses(segs)]))
        segs = split_turning(c.t_s, c.accel_mps2, c.gyro_radps, segs)
        cap = GyroCapture("sim", c.t_s, c.accel_mps2, c.gyro_radps, segs)
        best, fit = np.inf, None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            fit = fit_gyro([cap], accel)
            best = min(best, time.perf_counter() - t0)
        # truth in the calibrated accelerometer's frame: (T K_a) K_g⁻¹
        truth = accel.matrix_array @ sensor.accel_matrix() @ np.linalg.inv(sensor.gyro_matrix())
        err = np.max(np.abs(fit.gyro.matrix_array - truth))
        print(f"{rate:8.0f} {len(c.t_s):9d} {len(fit.motions):9d} {best:7.2f} {err:16.2e}")


if __name__ == "__main__":
    main()
