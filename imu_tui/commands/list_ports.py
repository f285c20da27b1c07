"""``imu-tui --list-ports``: the serial ports found, one per line (by-id path first)."""

from __future__ import annotations

import argparse
import sys

from imu_tui.io.serial_source import list_ports


def run(args: argparse.Namespace) -> int:
    """``imu-tui --list-ports``: one port per line on stdout (by-id path first)."""
    ports = list_ports()
    if not ports:
        print(
            "no serial ports found (plug the board in; `dmesg | tail` shows what the kernel saw; "
            "an emulated board: imu-tui --emulate --pty)",
            file=sys.stderr,
        )
        return 0
    for p in ports:
        parts = [p.by_id or p.device]
        if p.by_id:
            parts.append(f"-> {p.device}")
        if p.vid_pid:
            parts.append(f"[{p.vid_pid}]")
        if p.description:
            parts.append(p.description)
        if p.manufacturer and p.manufacturer not in p.description:
            parts.append(f"({p.manufacturer})")
        print("  ".join(parts))
    return 0
