"""imu-tui: a terminal tool for bench work with inertial sensors.

Headless core (never imports textual): ``estimation``, ``calibration``, ``io``,
``pipeline``, ``batch``. The Textual face lives in ``imu_tui.tui`` only.
"""

__version__ = "0.1.0"
