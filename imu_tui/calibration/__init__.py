"""Calibration and noise characterisation (numpy only).

``Calibration`` is the frozen, versioned value (``a = matrix · (a_raw_si − bias)``,
with an optional ``GyroCalibration`` block ``ω = M_g (ω_raw_si − b_g)``);
``fit_bias_only`` / ``fit_six_position`` / ``fit_full`` build one from static pose
means; ``fit_gyro`` (``calibration.gyro``) the gyro block from the poses and the
rotations between them; ``detect_static_segments`` finds the poses in a capture;
``allan_deviation`` and ``identify_noise`` characterise a static capture's noise.
"""

from imu_tui.calibration.allan import AllanResult, NoiseParameters, allan_deviation, identify_noise
from imu_tui.calibration.fit import fit_bias_only, fit_full, fit_six_position
from imu_tui.calibration.model import FORMAT_VERSION, Calibration, GyroCalibration
from imu_tui.calibration.static import StaticSegment, detect_static_segments, group_poses

__all__ = [
    "FORMAT_VERSION",
    "AllanResult",
    "Calibration",
    "GyroCalibration",
    "NoiseParameters",
    "StaticSegment",
    "allan_deviation",
    "detect_static_segments",
    "fit_bias_only",
    "fit_full",
    "fit_six_position",
    "group_poses",
    "identify_noise",
]
