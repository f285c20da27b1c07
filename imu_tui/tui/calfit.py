"""The TUI's door to the calibration fits (``imu_tui.calibration``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from imu_tui.errors import DataError
from imu_tui.tui.capture import POSES, STILL_STD_MPS2, SixPositionCapture


def fit_bias(samples: np.ndarray, gravity: float) -> Any:
    """Bias-only Calibration from a still capture (n, 3) m/s^2; DataError if unusable."""
    from imu_tui.calibration import fit_bias_only

    if samples.shape[0] == 0:
        raise DataError("calibration: no samples captured (is the link streaming?)")
    std = samples.std(axis=0)
    if np.any(std > STILL_STD_MPS2):
        j = int(np.argmax(std))
        raise DataError(
            f"calibration: the board moved during the capture (std {std[j]:.3f} m/s^2 on "
            f"{'xyz'[j]} > {STILL_STD_MPS2:g}); keep it still and capture again"
        )
    return fit_bias_only(samples, gravity=gravity)


def fit_six(capture: SixPositionCapture, gravity: float) -> Any:
    """Six-position Calibration from the wizard's six pose captures; DataError if unusable."""
    from imu_tui.calibration import fit_six_position

    means = np.array([capture.captured[p].mean for p in POSES if p in capture.captured])
    return fit_six_position(means, gravity=gravity)


def pose_residuals(cal: Any, capture: SixPositionCapture, gravity: float) -> dict[str, float]:
    """Per pose: | |cal.apply(mean)| − g |, m/s^2."""
    out = {}
    for p in POSES:
        if p in capture.captured:
            a = cal.apply(capture.captured[p].mean[None, :])[0]
            out[p] = abs(float(np.linalg.norm(a)) - gravity)
    return out
