"""Command line of ``imu-tui``: parses options and hands over to one mode.

Every mode lives in its own module and is imported only when chosen, so the
headless modes never load textual. Each mode is a function ``run(args) -> int``
(the exit code). Errors a user can fix arrive here as ``DataError`` /
``UsageError`` / ``OSError`` and leave as one line on stderr, with no traceback
unless ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from imu_tui import __version__
from imu_tui.errors import DataError, UsageError
from imu_tui.io import outfile
from imu_tui.units import STANDARD_GRAVITY, DefaultFloat

# options only --model zupt uses: (dest, flag); one that differs from its default was given
ZUPT_OPTIONS: tuple[tuple[str, str], ...] = (
    ("noise_from", "--noise-from"),
    ("qa", "--qa"),
    ("qb", "--qb"),
    ("zupt_window", "--zupt-window"),
    ("zupt_std", "--zupt-std"),
    ("zupt_gtol", "--zupt-gtol"),
    ("zupt_atol", "--zupt-atol"),
    ("zupt_gyro", "--zupt-gyro"),
    ("zupt_hold", "--zupt-hold"),
    ("p0_bias", "--p0-bias"),
)
#: the strapdown model's own options, and the stance detector's (zupt and ins)
INS_OPTIONS: tuple[tuple[str, str], ...] = (
    ("ins_noise", "--ins-noise"),
    ("zaru_after", "--zaru-after"),
    ("align", "--align"),
)
STANCE_OPTIONS: tuple[tuple[str, str], ...] = (
    ("stance", "--stance"),
    ("shoe_gamma", "--shoe-gamma"),
    ("shoe_window", "--shoe-window"),
)
#: the models that read each model-specific option
_OPTION_MODELS: dict[str, tuple[str, ...]] = {
    **{dest: ("zupt", "ins") for dest, _ in ZUPT_OPTIONS},
    "qa": ("zupt",),
    "qb": ("zupt",),
    "p0_bias": ("zupt",),
    **{dest: ("ins",) for dest, _ in INS_OPTIONS},
    **{dest: ("zupt", "ins") for dest, _ in STANCE_OPTIONS},
}

# What each mode reads, by argparse dest (beyond --quiet/--debug and the mode flag).
# An option given to a mode that does not read it is a usage error, never silently
# ignored.
_ESTIMATION = frozenset(
    {
        "filter",
        "model",
        "axes",
        "q",
        "r",
        "p0",
        "lambda_max",
        "c0",
        "fading",
        "warmup",
        "beta",
        "model_error",
        "calibration",
        "gravity",
        "sensor",
    }
    | {dest for dest, _ in ZUPT_OPTIONS + INS_OPTIONS + STANCE_OPTIONS}
)
MODE_OPTIONS: dict[str, frozenset[str]] = {
    "tui": _ESTIMATION | {"port", "baud", "speed", "out", "rate", "seed", "raw"},
    "batch": _ESTIMATION | {"rate", "out", "json", "plot", "smooth", "jobs", "force"},
    "record": frozenset({"port", "baud", "sensor", "duration", "force"}),
    "calibrate": frozenset(
        {
            "sensor",
            "rate",
            "gravity",
            "out",
            "json",
            "fit",
            "force",
            "still_window",
            "still_threshold",
            "min_still",
        }
    ),
    "allan": frozenset(
        {
            "sensor",
            "rate",
            "calibration",
            "out",
            "json",
            "plot",
            "still_window",
            "still_threshold",
            "kalibr",
            "force",
        }
    ),
    "emulate": frozenset(
        {
            "listen",
            "pty",
            "format",
            "rate",
            "scenario",
            "seed",
            "sensor",
            "duration",
            "garbage",
            "drop_after",
            "gravity",
        }
    ),
    "simulate": frozenset({"out", "duration", "rate", "seed", "sensor", "gravity", "force"}),
    "list_ports": frozenset(),
}
# the table readers' options (imu_tui.batch.table_options), which --batch reads
READER_OPTIONS = frozenset({"columns", "units", "time_unit"})
MODE_OPTIONS["batch"] |= READER_OPTIONS
MODE_OPTIONS["calibrate"] |= READER_OPTIONS  # a headerless or grouped capture too
MODE_OPTIONS["allan"] |= READER_OPTIONS
MODE_OPTIONS["tui"] |= READER_OPTIONS  # --replay of a file --batch reads with them
_ALWAYS = frozenset({"quiet", "debug"})
_MODE_FLAGS = {
    "tui": "the TUI",
    "batch": "--batch",
    "record": "--record",
    "calibrate": "--calibrate",
    "allan": "--allan",
    "emulate": "--emulate",
    "simulate": "--simulate",
    "list_ports": "--list-ports",
}
_FILE_MODES = frozenset({"batch", "calibrate", "allan", "simulate"})  # write through outfile
_MODE_DESTS = frozenset(
    {"demo", "replay", "batch", "record", "calibrate", "allan", "emulate", "simulate", "list_ports"}
)

# mode -> "module:function"; the function takes the parsed args, returns an exit code.
MODES: dict[str, str] = {
    "tui": "imu_tui.tui.app:run",
    "batch": "imu_tui.batch:run",
    "record": "imu_tui.commands.record:run",
    "calibrate": "imu_tui.commands.calibration:run_calibrate",
    "allan": "imu_tui.commands.calibration:run_allan",
    "emulate": "imu_tui.commands.emulate:run",
    "simulate": "imu_tui.commands.simulate:run",
    "list_ports": "imu_tui.commands.list_ports:run",
}

DEFAULT_FILTERS = "kf,afkf1,afkf2"

#: ``--model`` choices with their one-line help (the TUI's list is ``tui.engine.MODELS``)
MODEL_HELP: dict[str, str] = {
    "velocity": "x = [v] per axis, the thesis's model: acceleration in, the integrated "
    "velocity measured",
    "joint": "the --axes in one filter with one lambda (and one NIS)",
    "zupt": "x = [v, bias] per axis, zero-velocity updates while still; sensor frame: "
    "holds while the board translates without turning",
    "ins": "strapdown navigation: attitude from the gyro, velocity and position in a "
    "level frame, zero-velocity updates at stances (needs gyro columns; see below)",
}

EPILOG = """\
modes (at most one; without one the TUI starts):
  imu-tui                          TUI; lists serial ports, connects on request
  imu-tui --port URL               TUI connected at start (/dev/ttyACM0, socket://host:port, loop://)
  imu-tui --demo                   TUI on the built-in simulated IMU (no hardware needed)
  imu-tui --replay FILE            TUI replaying a recording (--speed X)
  imu-tui --batch FILE             headless: filter a recording, print a summary
  imu-tui --record FILE --port URL headless capture to a recording CSV (+ FILE.meta.json)
  imu-tui --calibrate FILE... --out CAL.json   calibration from static captures
  imu-tui --allan FILE             Allan deviation and noise identification
  imu-tui --emulate --listen HOST:PORT | --pty   serve the simulated IMU as a device
  imu-tui --simulate SCENARIO --out FILE       write a simulated recording with truth columns
  imu-tui --list-ports             print the serial ports found

units: acceleration m/s^2, velocity m/s, time s, q in (m/s^2)^2, r and p0 in (m/s)^2.
exit codes: 0 success, 1 data or runtime error, 2 usage error, 128+N stopped by
  signal N (143 SIGTERM, 129 SIGHUP; --record stops cleanly on them instead, exit 0).
output files are never written over an input, a device, a folder or a FIFO; they
  are written to a hidden temporary beside them and renamed when complete.
"""


def _scenario_lines() -> str:
    """One help line per simulated scenario, from ``imu_tui.simulation.SCENARIOS``."""
    from imu_tui.simulation import SCENARIOS

    return "\n".join(f"{name}: {what}" for name, what in SCENARIOS.items())


#: help texts completed from a registry when the help is printed (imported then, so a
#: plain run does not load the simulator): dest -> (text with {scenarios}, filler)
_REGISTRY_HELP = {
    "simulate": "write a simulated recording of SCENARIO (--out FILE), one of:\n{scenarios}",
    "scenario": "--emulate: the scenario served (default bench; --demo always runs bench), "
    "one of:\n{scenarios}",
}


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help texts wrapped as usual, except that a newline in one starts a new line (one
    line per model or scenario)."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        wrap = super()._split_lines  # (zero-argument super() fails inside a comprehension)
        return [part for line in text.splitlines() for part in wrap(line, width)]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one stderr line (interfaces.md), not the
    whole usage block: ``imu-tui: error: what (imu-tui --help lists the options)``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} ({self.prog} --help lists the options)\n")

    def format_help(self) -> str:
        scenarios = _scenario_lines()
        for action in self._actions:
            if action.dest in _REGISTRY_HELP:
                action.help = _REGISTRY_HELP[action.dest].format(scenarios=scenarios)
        return super().format_help()


def variances(text: str) -> float | tuple[float, ...]:
    """``--q``/``--r``/``--p0``: one number, or a comma list of one per axis in ``--axes``
    order (``1e-4,1e-2,1e-3``). Range checks are the pipeline's."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number or a comma list of numbers (one per axis), got {text!r}"
        ) from None
    return values[0] if len(values) == 1 else values


def format_variances(value: float | tuple[float, ...]) -> str:
    """The text ``variances`` reads back: ``1e-4`` or ``1e-4,0.01,0.001``."""
    if isinstance(value, tuple):
        return ",".join(f"{v:g}" for v in value)
    return f"{value:g}"


def build_parser() -> argparse.ArgumentParser:
    """The one parser for every mode (options are shared where they make sense)."""
    p = _Parser(
        prog="imu-tui",
        description=(
            "Read an IMU over serial, calibrate it, characterise its noise, and estimate "
            "velocity with a Kalman filter and an adaptive fading Kalman filter."
        ),
        epilog=EPILOG,
        formatter_class=_HelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"imu-tui {__version__}")

    modes = p.add_argument_group("modes").add_mutually_exclusive_group()
    modes.add_argument("--demo", action="store_true", help="TUI on the simulated IMU")
    modes.add_argument("--replay", metavar="FILE", help="TUI replaying a recording CSV")
    modes.add_argument(
        "--batch",
        metavar="FILE",
        nargs="+",
        help="headless: filter a recording (several files or a folder: one summary row "
        "each, --jobs N in parallel; - or a FIFO reads a pipe, named <stdin> or the FIFO's "
        "path in messages, given up after 10 s without a byte: IMU_TUI_PIPE_WAIT_S=SECONDS "
        "sets the wait). Gaps in time are reported and predicted across in one step (no reset; "
        "--model ins bridges each as one sample interval)",
    )
    modes.add_argument("--record", metavar="FILE", help="headless: capture from --port to FILE")
    modes.add_argument(
        "--calibrate", metavar="FILE", nargs="+", help="calibrate from static captures"
    )
    modes.add_argument("--allan", metavar="FILE", help="Allan deviation of a static capture")
    modes.add_argument("--emulate", action="store_true", help="serve the simulated IMU")
    modes.add_argument(
        "--simulate", metavar="SCENARIO", help="write a simulated recording (--out FILE)"
    )
    modes.add_argument("--list-ports", action="store_true", help="print the serial ports found")

    dev = p.add_argument_group("device")
    dev.add_argument(
        "--port", metavar="URL", help="serial port or pyserial URL (socket://, rfc2217://, loop://)"
    )
    dev.add_argument(
        "--baud", type=int, default=115200, help="baud rate (default 115200; Pololu examples: 9600)"
    )
    dev.add_argument(
        "--sensor",
        metavar="PROFILE",
        help="counts -> SI profile: minimu9v2, minimu9v5, minimu9-ahrs, analog, si, mpu6050, "
        "mpu6500, mpu9250, icm20948, bmi160, bmi270, lsm6dsox, lsm6dsl, adxl345, lsm303, adc; "
        "ranges as mpu6050:accel=±8g,gyro=1000dps (default: from the line format)",
    )
    dev.add_argument(
        "--force",
        action="store_true",
        help="--record, --simulate, --batch/--calibrate/--allan --out: overwrite an existing "
        "recording (a file with FILE.meta.json, a sidecar, or a table naming IMU columns; "
        "default: refuse it) and for --record any existing FILE; never an input, a device, "
        "or a file another --record is writing",
    )
    dev.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="--record, --emulate: stop after S seconds (default: run until stopped); "
        "--simulate: the recording's length (default 60)",
    )

    est = p.add_argument_group("estimation")
    est.add_argument(
        "--filter",
        default=DEFAULT_FILTERS,
        help=f"comma-separated filters from kf, ffkf, afkf1, afkf2 (default {DEFAULT_FILTERS})",
    )
    est.add_argument(
        "--model",
        default="velocity",
        choices=list(MODEL_HELP),
        help="state-space model (default velocity):\n"
        + "\n".join(f"{name}: {what}" for name, what in MODEL_HELP.items()),
    )
    est.add_argument("--axes", default="x,y", help="axes to filter (default x,y, as in the thesis)")
    est.add_argument(
        "--q",
        type=variances,
        default=1.0,
        help="process noise of velocity/joint: white-acceleration variance per step, "
        "(m/s^2)^2 (default 1.0); one value, or one per axis in --axes order (1,0.5,2)",
    )
    est.add_argument(
        "--r",
        type=variances,
        default=1e-4,
        help="measurement noise variance, (m/s)^2: of the measured velocity (velocity, joint) "
        "or of the zero-velocity update (zupt) (default 1e-4); velocity/joint: one per axis "
        "allowed (1e-4,1e-2,1e-3)",
    )
    est.add_argument(
        "--p0",
        type=variances,
        default=1.0,
        help="initial variance of v, (m/s)^2 (zupt: of the bias too, (m/s^2)^2) (default 1.0); "
        "velocity/joint: one per axis allowed",
    )
    est.add_argument(
        "--lambda-max", type=float, default=1e6, help="cap on the fading factor (default 1e6)"
    )
    est.add_argument(
        "--c0",
        default="thesis",
        help="innovation covariance estimate: thesis | forget:B | hybrid:B | window:N "
        "(default thesis)",
    )
    est.add_argument(
        "--fading",
        type=float,
        default=1.02,
        help="constant fading factor c >= 1 for ffkf (default 1.02; FilterPy alpha = sqrt(c))",
    )
    est.add_argument(
        "--warmup", type=int, default=0, help="steps with lambda = 1 at the start (default 0)"
    )
    est.add_argument(
        "--beta", type=float, default=1.0, help="softening: N = C0 - HGQG'H' - beta R (default 1)"
    )
    est.add_argument(
        "--model-error",
        metavar="SPEC",
        help="deliberately wrong model, e.g. phi=0.9,q=1e-4,r=10,bias=0.05 "
        "(bias in m/s^2 added to the data) to reproduce the thesis",
    )
    est.add_argument("--calibration", metavar="CAL.json", help="apply a calibration file")
    est.add_argument(
        "--gravity",
        type=float,
        default=DefaultFloat(STANDARD_GRAVITY),
        help=f"gravity magnitude, m/s^2 (default {STANDARD_GRAVITY:g}, standard; with "
        "--calibration, the file's gravity_mps2)",
    )

    zupt = p.add_argument_group(
        "zero-velocity updates (--model zupt)",
        "x = [v, bias] per axis, acceleration as input, v = 0 updates (noise --r, (m/s)^2) "
        "while still. Sensor frame: holds while the board translates without turning.",
    )
    zupt.add_argument(
        "--noise-from",
        metavar="ALLAN.json",
        help="noise from an 'imu-tui --allan FILE --json' summary (N the white-noise "
        "density, K the rate random walk, each the largest over the axes): zupt: qa = N^2 "
        "and qb = K^2 of the accelerometer over --axes; ins: all four --ins-noise keys over "
        "x, y, z: na and ka the accelerometer's N and K, ng and kg the gyro's N and K "
        "(when the summary has a gyro block). --qa, --qb and --ins-noise keys given win",
    )
    zupt.add_argument(
        "--qa",
        type=float,
        metavar="Q",
        help="accelerometer white-noise density^2, (m/s^2)^2/Hz "
        "(default 9.6e-7 = (100 ug/sqrt(Hz))^2)",
    )
    zupt.add_argument(
        "--qb",
        type=float,
        metavar="Q",
        help="bias random-walk density^2, (m/s^3)^2/Hz (default 1e-8)",
    )
    zupt.add_argument(
        "--zupt-window",
        type=float,
        default=0.25,
        metavar="S",
        help="still test window, s (default 0.25)",
    )
    zupt.add_argument(
        "--zupt-std",
        type=float,
        default=0.1,
        metavar="MPS2",
        help="still when each accelerometer axis's window std is below this, m/s^2 (default 0.1)",
    )
    zupt.add_argument(
        "--zupt-gtol",
        type=float,
        default=1.0,
        metavar="MPS2",
        help="and | |mean a| - g | is below this, m/s^2 (default 1.0)",
    )
    zupt.add_argument(
        "--zupt-atol",
        type=float,
        default=0.1,
        metavar="MPS2",
        help="and the mean acceleration vector is this close to the last rest's, m/s^2 "
        "(default 0.1)",
    )
    zupt.add_argument(
        "--zupt-gyro",
        type=float,
        default=0.35,
        metavar="RADPS",
        help="and every gyro rate in the window is below this, rad/s "
        "(default 0.35; no gyro: unused)",
    )
    zupt.add_argument(
        "--zupt-hold",
        type=float,
        default=0.5,
        metavar="S",
        help="and all of these have held this long, s (default 0.5; 0 for very short stops)",
    )
    zupt.add_argument(
        "--p0-bias",
        type=float,
        metavar="V",
        help="initial variance of the bias state, (m/s^2)^2 (default: --p0's value)",
    )
    zupt.add_argument(
        "--smooth",
        nargs="?",
        const="rts",
        default=None,
        choices=("rts", "linear"),
        metavar="rts|linear",
        help="--batch, --model zupt or ins: smooth over the whole forward pass (kept in "
        "memory, up to 1 GiB). rts (the default): Rauch-Tung-Striebel, the velocity between "
        "stops corrected from both ends (ins: on the 15-state error, p, v, attitude and "
        "biases). linear (ins only; x-io's Gait-Tracking): velocity 0 at stances, minus a "
        "ramp over each moving span from 0 at its start to the velocity the filter reached "
        "at the next stance, position integrated again from it",
    )

    ins = p.add_argument_group(
        "strapdown navigation (--model ins)",
        "attitude from the gyro, specific force rotated to a level frame (z up, x the "
        "board's initial heading), gravity removed there; velocity and position in that "
        "frame, a 15-state error filter with zero-velocity updates (variance --r, "
        "(m/s)^2) at the stances the detector marks. Needs gyro columns. Starts on the "
        "first rest of --align s (roll, pitch and gyro bias from it; yaw 0).",
    )
    ins.add_argument(
        "--ins-noise",
        metavar="na=N,ng=N,ka=K,kg=K",
        help="noise densities: na accelerometer white (m/s^2/sqrt(Hz), default 0.05: "
        "covers vibration and impacts), ng gyro white (rad/s/sqrt(Hz), default 1e-3), "
        "ka accelerometer bias walk (m/s^3/sqrt(Hz), default 1e-3), kg gyro bias walk "
        "(rad/s^2/sqrt(Hz), default 1e-5); --noise-from ALLAN.json sets na and ka, and ng "
        "and kg from its gyro block (keys given here win)",
    )
    ins.add_argument(
        "--zaru-after",
        type=float,
        metavar="S",
        help="zero angular-rate updates once a rest has lasted S s (default 1.0; inf: off)",
    )
    ins.add_argument(
        "--align",
        type=float,
        metavar="S",
        help="the rest the initial alignment needs, s (default 0.5)",
    )
    ins.add_argument(
        "--stance",
        choices=["shoe", "still"],
        help="stance detector: shoe (SHOE, Skog et al. 2010: feet, 0.1-0.3 s stances; the "
        "default for ins) or still (the bench detector, --zupt-*; the default for zupt)",
    )
    ins.add_argument(
        "--shoe-gamma",
        type=float,
        metavar="G",
        help="SHOE threshold on its statistic (default 3e4; lower: stricter)",
    )
    ins.add_argument(
        "--shoe-window",
        type=float,
        metavar="S",
        help="SHOE window, s (default 0.05, at least 3 samples)",
    )

    cal = p.add_argument_group("calibration (--calibrate, --allan)")
    cal.add_argument(
        "--fit",
        default="auto",
        choices=["auto", "bias-only", "six-position", "full"],
        help="accelerometer model (default auto: full with >= 9 orientations, six-position "
        "when they do not fix it; else six-position, else bias-only from one pose); the "
        "gyro block is fitted as the rotations between poses allow",
    )
    cal.add_argument(
        "--still-window",
        type=float,
        default=0.5,
        metavar="S",
        help="still test window, s (default 0.5; never fewer than 50 samples)",
    )
    cal.add_argument(
        "--still-threshold",
        type=float,
        metavar="MPS2",
        help="still when the window std is below this, m/s^2 (default: 4x the noise floor)",
    )
    cal.add_argument(
        "--kalibr",
        metavar="YAML",
        help="--allan: also write an imu.yaml for Kalibr / OpenVINS / VINS-Fusion "
        "(accelerometer and gyro noise densities and random walks, each the largest over "
        "the axes, update_rate); needs gyro columns in the capture",
    )
    cal.add_argument(
        "--min-still",
        type=float,
        default=1.0,
        metavar="S",
        help="shortest still pose, s (default 1)",
    )

    out = p.add_argument_group("input and output")
    out.add_argument(
        "--out",
        metavar="FILE",
        help="output file: --batch estimates CSV, --calibrate CAL.json, --allan JSON, "
        "--simulate recording; TUI: the folder for recordings (default recordings/). "
        "Not - (stdout carries the summary): ./- names a file -",
    )
    out.add_argument(
        "--json",
        action="store_true",
        help="print the summary as JSON (several --batch files: one object per line)",
    )
    out.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help="--batch with several files: run N at once, in separate processes (default 1)",
    )
    out.add_argument("--plot", action="store_true", help="terminal plots of the result")
    out.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="sample rate, Hz: t = k / rate (given, it wins over a file's time column); "
        "with --emulate/--simulate the output rate",
    )
    out.add_argument(
        "--columns",
        metavar="MAP",
        help="--batch, --calibrate, --allan, --replay: which columns are which where the "
        "header does not say: "
        "t=NAME,ax=NAME,ay=NAME,az=NAME[,gx=NAME,gy=NAME,gz=NAME] (names, 1-based "
        "positions, then a file without a header row works too, or GROUP/NAME under a "
        "two-row header: ax=right_sensor/acc_x); all three axes of each",
    )
    out.add_argument(
        "--units",
        metavar="MAP",
        help="--batch, --calibrate, --allan, --replay: units over what the header says: "
        "accel=g|mg|m/s2|counts, "
        "gyro=deg/s|rad/s|mdps|counts, time=s|ms|us|ns",
    )
    out.add_argument(
        "--time-unit",
        choices=["s", "ms", "us", "ns"],
        help="--batch, --calibrate, --allan, --replay: unit of the time column (over what "
        "the header says)",
    )
    out.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1)")
    out.add_argument(
        "--raw",
        action="store_true",
        help="TUI: start in the raw view (ax, ay, az, |a| and gx, gy, gz as they arrive)",
    )
    out.add_argument("-q", "--quiet", action="store_true", help="no progress or status on stderr")
    out.add_argument("--debug", action="store_true", help="show tracebacks on errors")

    sim = p.add_argument_group("simulated IMU")
    sim.add_argument(
        "--scenario",
        default="bench",
        help="--emulate: the scenario served (default bench; --demo always runs bench)",
    )
    sim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sim.add_argument(
        "--format",
        default="lsm6",
        choices=["lsm6", "lsm303", "l3g", "ahrs", "csv"],
        help="line format the emulator prints (default lsm6)",
    )
    sim.add_argument("--listen", metavar="HOST:PORT", help="emulator: serve on a TCP socket")
    sim.add_argument("--pty", action="store_true", help="emulator: serve on a pseudo-terminal")
    sim.add_argument(
        "--garbage",
        type=float,
        default=0.0,
        help="emulator: fraction of lines sent corrupted, 0..1 (default 0)",
    )
    sim.add_argument(
        "--drop-after", type=float, metavar="S", help="emulator: drop the link after S seconds"
    )
    return p


def _mode(args: argparse.Namespace) -> str:
    for name in ("batch", "record", "calibrate", "allan", "simulate"):
        if getattr(args, name) is not None:
            return name
    if args.emulate:
        return "emulate"
    if args.list_ports:
        return "list_ports"
    return "tui"


def _check_options_fit_mode(args: argparse.Namespace, mode: str) -> None:
    """Refuse an option (set away from its default) that ``mode`` does not read."""
    parser = build_parser()
    allowed = MODE_OPTIONS[mode] | _ALWAYS | _MODE_DESTS
    for action in parser._actions:
        dest = action.dest
        if dest in allowed or not action.option_strings or dest in ("help", "version"):
            continue
        if getattr(args, dest, None) != action.default:
            flag = max(action.option_strings, key=len)
            raise UsageError(f"{flag} does not apply to {_MODE_FLAGS[mode]}")
    if args.speed != parser.get_default("speed") and args.replay is None:
        raise UsageError("--speed applies to --replay only")
    if args.replay == "-" or (args.replay and os.path.exists(args.replay)
                              and not os.path.isfile(args.replay)
                              and not os.path.isdir(args.replay)):  # fmt: skip
        raise UsageError(
            f"--replay {args.replay}: a replay seeks in a file; save the stream first "
            "(e.g. cat > run.csv), then --replay run.csv"
        )
    if args.replay is None and mode == "tui":
        for dest in sorted(READER_OPTIONS):
            if getattr(args, dest, None) is not None:
                flag = "--" + dest.replace("_", "-")
                raise UsageError(f"{flag} applies to a file (--replay), not a live device")


#: ranges of numeric options, checked before any mode runs: dest -> (low, high, unit,
#: whether low itself is allowed). Every other numeric option must be finite; the
#: pipeline checks its own ranges.
NUMBER_RANGES: dict[str, tuple[float, float, str, bool]] = {
    "rate": (1e-3, 1e6, "Hz", True),
    "duration": (0.0, 1e9, "s", False),
    "speed": (1e-3, 1e6, "", True),
    "gravity": (0.0, 1000.0, "m/s^2", True),
    "still_window": (0.0, 3600.0, "s", False),
    "still_threshold": (0.0, 1000.0, "m/s^2", False),
    "min_still": (0.0, 1e6, "s", False),
    "garbage": (0.0, 1.0, "", True),
    "drop_after": (0.0, 1e9, "s", False),
    "baud": (0.0, 1e8, "bit/s", False),
    "seed": (0.0, 2.0**63, "", True),
    "warmup": (0.0, 2.0**63, "steps", True),
}
#: options where inf has a meaning ("off"), not an overflow
INFINITE_ALLOWED = frozenset({"zaru_after"})


def _range_words(dest: str) -> str:
    """`` in [0.001, 1e+06] Hz`` for ``rate``; empty for an option without a range."""
    if dest not in NUMBER_RANGES:
        return ""
    low, high, unit, low_in = NUMBER_RANGES[dest]
    unit = f" {unit}" if unit else ""
    if high >= 2.0**63:  # (a count: no upper end worth naming)
        return f" {'>=' if low_in else '>'} {low:g}{unit}"
    return f" in {'[' if low_in else '('}{low:g}, {high:g}]{unit}"


def _check_numbers(args: argparse.Namespace) -> None:
    """Every numeric option finite and in range, the error naming the option
    (``--rate must be a finite number in [0.001, 1e+06] Hz, got inf``)."""
    for action in build_parser()._actions:
        dest = action.dest
        value = getattr(args, dest, None)
        if action.type not in (float, int, variances) or value is None:
            continue
        flag = max(action.option_strings, key=len)
        for v in value if isinstance(value, tuple) else (value,):
            if dest in INFINITE_ALLOWED:
                if math.isnan(v) or v < 0:
                    raise UsageError(f"{flag} must be a number >= 0 (inf: off), got {v}")
            elif not math.isfinite(v):
                raise UsageError(f"{flag} must be a finite number{_range_words(dest)}, got {v}")
        if dest in NUMBER_RANGES:
            low, high, _, low_in = NUMBER_RANGES[dest]
            if not (low <= value <= high) or (value == low and not low_in):
                raise UsageError(f"{flag} must be a finite number{_range_words(dest)}, got {value}")
    if args.model_error:
        _check_model_bias(args.model_error)


def _check_model_bias(spec: str) -> None:
    """``--model-error bias=B``: |B| at most ``MAX_ACCEL_MPS2`` (1e308 overflowed every
    result to null). A spec that does not parse is left to the pipeline's message."""
    from imu_tui.calibration.model import MAX_ACCEL_MPS2
    from imu_tui.estimation import ModelError

    try:
        bias = ModelError.parse(spec).bias_mps2
    except ValueError:
        return
    if abs(bias) > MAX_ACCEL_MPS2:
        raise UsageError(
            f"--model-error bias must be within ±{MAX_ACCEL_MPS2:g} m/s^2, got {bias:g}"
        )


#: options that name a file (read or written)
PATH_OPTIONS = frozenset(
    {"batch", "calibrate", "allan", "replay", "record", "out", "kalibr", "calibration"}
    | {"noise_from"}
)
#: outputs that refuse ``-``: the summary goes to stdout, and a file named ``-`` is a trap
_NO_STDOUT = ("out", "kalibr")


def _check_paths(args: argparse.Namespace) -> None:
    """An empty file name (``--kalibr ''`` wrote nothing and exited 0) and ``--out -`` /
    ``--kalibr -`` (which wrote a file named ``-``) are usage errors naming the option."""
    for action in build_parser()._actions:
        if action.dest not in PATH_OPTIONS:
            continue
        value = getattr(args, action.dest, None)
        flag = max(action.option_strings, key=len)
        for v in value if isinstance(value, list) else [value]:
            if v == "":
                raise UsageError(f"{flag} needs a file name, got {v!r}")
        if action.dest in _NO_STDOUT and value == "-":
            raise UsageError(
                f"{flag} -: output to stdout is not supported (stdout carries the summary); "
                "give a file name (./- for a file named -)"
            )


def _check_usage(args: argparse.Namespace, mode: str) -> None:
    _check_paths(args)
    if mode == "record" and not args.port:
        raise UsageError("--record needs --port URL")
    if mode == "emulate" and bool(args.listen) == bool(args.pty):
        raise UsageError("--emulate needs exactly one of --listen HOST:PORT or --pty")
    if mode in ("calibrate", "simulate") and not args.out:
        raise UsageError(f"--{mode} needs --out FILE")
    _check_numbers(args)
    if args.sensor:  # a typo must not pass unnoticed where the data are SI already
        from imu_tui.io.profiles import get_profile

        try:
            get_profile(args.sensor)
        except ValueError as exc:
            raise UsageError(f"--sensor: {exc}") from None
    if args.smooth and mode != "batch":
        raise UsageError("--smooth works with --batch only (it needs the whole recording)")
    _check_options_fit_mode(args, mode)
    if mode == "batch":
        # (the TUI keeps them: its filter panel can switch models later)
        defaults = build_parser()
        flags = dict(ZUPT_OPTIONS + INS_OPTIONS + STANCE_OPTIONS)
        for dest, models in _OPTION_MODELS.items():
            if args.model not in models and getattr(args, dest) != defaults.get_default(dest):
                need = " or ".join(f"--model {m}" for m in models)
                raise UsageError(f"{flags[dest]} needs {need} (the model is {args.model})")
    if mode == "batch" and args.model in ("zupt", "ins"):
        if args.q != build_parser().get_default("q"):
            noise = "--qa, --qb" if args.model == "zupt" else "--ins-noise"
            raise UsageError(f"--q is not used by --model {args.model} (its noise is {noise})")
    if args.smooth and args.model not in ("zupt", "ins"):
        raise UsageError("--smooth needs --model zupt or --model ins")
    if args.smooth == "linear" and args.model != "ins":
        raise UsageError("--smooth linear is for --model ins (zupt smooths with rts)")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``imu-tui`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    mode = _mode(args)
    try:
        _check_usage(args, mode)
        module_name, func_name = MODES[mode].split(":")
        func = getattr(importlib.import_module(module_name), func_name)
        if mode in _FILE_MODES:  # SIGTERM/SIGHUP: remove unfinished outputs, exit 128+N
            outfile.install_signal_cleanup()
        return int(func(args) or 0)
    except outfile.Stopped as exc:
        print(f"imu-tui: {exc}", file=sys.stderr)
        return exc.exit_code
    except UsageError as exc:
        if args.debug:
            raise
        print(f"imu-tui: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader of stdout went away (e.g. `imu-tui --batch f.csv | head`): not an
        # error of ours; silence the final flush of the dead pipe and stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (DataError, OSError) as exc:
        if args.debug:
            raise
        print(f"imu-tui: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("imu-tui: interrupted", file=sys.stderr)
        return 130
