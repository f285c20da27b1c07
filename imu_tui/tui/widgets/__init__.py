"""Widgets of the imu-tui app (panels, plots, status bar)."""
