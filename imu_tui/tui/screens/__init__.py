"""Screens of the imu-tui app (help, six-position wizard)."""
