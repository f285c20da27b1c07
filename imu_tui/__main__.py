"""``python -m imu_tui`` is the same program as ``imu-tui``."""

from imu_tui.cli import main

raise SystemExit(main())
