"""``imu-tui --simulate SCENARIO --out FILE``: a simulated recording with truth columns.

The face of ``imu_tui.simulation`` (the seeded simulator) on the command line: the
options checked, the stream written chunk by chunk through the recording writer
(a hidden temporary, renamed at the end), the sidecar with every parameter.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.outfile import check_target
from imu_tui.io.recording import TRUTH_COLUMNS, RecordingWriter, sidecar_path
from imu_tui.simulation import (
    NAV_SCENARIOS,
    NAV_TRUTH_COLUMNS,
    SCENARIOS,
    STANDARD_GRAVITY,
    SensorModel,
    Simulator,
    sidecar_meta,
)

CHUNK_ROWS = 65536
#: bytes a row takes at most in the file (a wide row of the turning scenarios)
ROW_BYTES = {False: 220, True: 400}


def _check_space(out: Path, rows: int, nav: bool) -> None:
    """A usage error when the file would not fit in its folder's free space (a typo
    in --duration would otherwise fill the disk for hours before failing)."""
    import shutil

    need = rows * ROW_BYTES[nav]
    try:
        free = shutil.disk_usage(out.resolve().parent).free
    except OSError:
        return  # the writer reports what it cannot do
    if need > free:
        raise UsageError(
            f"--duration: {rows:,} rows need up to {need / 1e9:.3g} GB; "
            f"{out.resolve().parent} has {free / 1e9:.3g} GB free"
        )


def run(args: argparse.Namespace) -> int:
    """``imu-tui --simulate SCENARIO --out FILE [--duration S] [--rate HZ] [--seed N]
    [--sensor P]``: write a recording with truth columns (+ FILE.meta.json)."""

    scenario = args.simulate
    if scenario not in SCENARIOS:
        raise UsageError(
            f"--simulate: unknown scenario {scenario!r}; choose from " + ", ".join(SCENARIOS)
        )
    duration = 60.0 if args.duration is None else float(args.duration)
    rate = 100.0 if args.rate is None else float(args.rate)
    try:
        sensor = SensorModel(profile=args.sensor or "minimu9v5")
    except ValueError as exc:
        raise UsageError(f"--sensor: {exc}") from None
    gravity = float(getattr(args, "gravity", STANDARD_GRAVITY))
    sim = Simulator(scenario, rate, args.seed, sensor=sensor, gravity=gravity)
    total = int(round(duration * rate))
    if total < 1:
        raise UsageError(f"--duration {duration:g} s at --rate {rate:g} Hz gives no samples")
    out = Path(args.out)
    for path in (out, sidecar_path(out)):  # a refused --out fails before any work
        check_target(path, force=bool(getattr(args, "force", False)))
    nav = scenario in NAV_SCENARIOS  # the turning scenarios add rate, position, attitude
    _check_space(out, total, nav)
    meta = sidecar_meta(sim, duration)
    try:
        columns = TRUTH_COLUMNS + (NAV_TRUTH_COLUMNS if nav else ())
        with RecordingWriter(out, meta, truth=columns, flush_interval_s=None, atomic=True) as w:
            done = 0
            while done < total:
                c = sim.next(min(CHUNK_ROWS, total - done))
                truth = np.hstack([c.accel_true_mps2, c.vel_true_mps])
                if nav:
                    truth = np.hstack([truth, c.nav_truth()])
                w.write(c.t_s, c.seq, c.accel_raw, c.gyro_raw, c.accel_mps2, c.gyro_radps, truth)
                done += len(c)
    except OSError as exc:  # disk full: name the user's file, not the temporary
        raise DataError.at(str(out), None, f"cannot write: {exc.strerror}") from None
    if not getattr(args, "quiet", False):
        print(
            f"imu-tui: wrote {out} ({total} samples, {duration:g} s at {rate:g} Hz, "
            f"scenario {scenario}, seed {args.seed}, sensor {sim.profile.name}) "
            f"and {out}.meta.json",
            file=sys.stderr,
        )
    return 0
