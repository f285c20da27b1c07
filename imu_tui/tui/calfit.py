"""The TUI's door to the calibration fits (``imu_tui.calibration``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from imu_tui.errors import DataError
from imu_tui.tui.capture import POSES, STILL_STD_MPS2, SixPositionCapture, StaticCapture

#: the gyro-bias capture refuses a capture whose rate wanders more than this (std per
#: axis), rad/s: 2 °/s, ten times a MEMS gyro's noise, far below a hand turning the
#: board. (A steady slow turn cannot be told from a bias: keep the board still.)
GYRO_STILL_STD_RADPS = np.radians(2.0)


def _wandering(samples: np.ndarray, limit: float, what: str, unit: str, scale: float = 1.0):
    """DataError naming the axis whose standard deviation exceeds ``limit`` (``scale``
    converts to the ``unit`` shown)."""
    std = samples.std(axis=0)
    if np.any(std > limit):
        j = int(np.argmax(std))
        raise DataError(
            f"calibration: {what} during the capture (std {std[j] * scale:.3f} {unit} on "
            f"{'xyz'[j]} > {limit * scale:g}); keep the board still and capture again"
        )


def _check_still(samples: np.ndarray) -> None:
    if samples.shape[0] == 0:
        raise DataError("calibration: no samples captured (is the link streaming?)")
    _wandering(samples, STILL_STD_MPS2, "the board moved", "m/s^2")


def _gyro_bias(gyro: np.ndarray) -> tuple[float, float, float]:
    """Mean rate (3,) rad/s of a still capture; DataError when the rate wanders."""
    _wandering(gyro, GYRO_STILL_STD_RADPS, "the gyro rate wanders", "deg/s", np.degrees(1.0))
    return tuple(float(v) for v in gyro.mean(axis=0))


def fit_bias(samples: np.ndarray, gravity: float, gyro: np.ndarray | None = None) -> Any:
    """Bias-only Calibration from a still capture (n, 3) m/s^2, with a bias-only gyro
    block from its gyro rows (m, 3) rad/s when given; DataError if unusable."""
    from imu_tui.calibration import GyroCalibration, fit_bias_only

    _check_still(samples)
    cal = fit_bias_only(samples, gravity=gravity)
    if gyro is not None and len(gyro):
        cal = cal.with_gyro(GyroCalibration("bias-only", _gyro_bias(gyro)))
    return cal


def fit_gyro_bias(capture: StaticCapture, current: Any) -> Any:
    """The calibration in use (identity when none) with the gyro bias of a still
    capture: a new bias-only block, or a ``full`` block's matrix kept with the new
    bias (a gyro's bias changes from one power-up to the next, its scale does not)."""
    from imu_tui.calibration import Calibration, GyroCalibration

    gyro = capture.gyro_samples
    if gyro is None:
        raise DataError("calibration: the link sends no gyro rates; nothing to capture")
    _check_still(capture.samples)
    bias = _gyro_bias(gyro)
    base = current if current is not None else Calibration.identity()
    old = base.gyro
    block = (
        GyroCalibration("bias-only", bias)
        if old is None or old.kind != "full"
        else GyroCalibration("full", bias, old.matrix)
    )
    return base.with_gyro(block)


def fit_six(capture: SixPositionCapture, gravity: float) -> Any:
    """Six-position Calibration from the wizard's six pose captures (with a bias-only
    gyro block from the still poses when the link has a gyro); DataError if unusable."""
    from imu_tui.calibration import GyroCalibration, fit_six_position

    means = np.array([capture.captured[p].mean for p in POSES if p in capture.captured])
    cal = fit_six_position(means, gravity=gravity)
    gyro = capture.gyro_samples()
    if gyro is not None:
        cal = cal.with_gyro(GyroCalibration("bias-only", _gyro_bias(gyro)))
    return cal


def pose_residuals(cal: Any, capture: SixPositionCapture, gravity: float) -> dict[str, float]:
    """Per pose: the held-out | |a| − g |, m/s^2 (``fit.held_out_residuals``: a fit from
    the other half of each pose's samples; six poses fix six parameters, so the
    in-sample residual is 0 by construction). ``cal`` gives the kind of fit."""
    from imu_tui.calibration.fit import held_out_residuals

    names = [p for p in POSES if p in capture.captured]
    samples = [capture.captured[p].samples for p in names]
    held = held_out_residuals(cal.kind, samples, gravity)
    return dict(zip(names, (float(v) for v in held), strict=True))


def norm_spread(cal: Any, capture: SixPositionCapture) -> dict[str, float]:
    """Per pose: the std of |a| over its samples after calibration, m/s^2."""
    return {
        p: float(np.std(np.linalg.norm(cal.apply(capture.captured[p].samples), axis=1)))
        for p in POSES
        if p in capture.captured
    }
