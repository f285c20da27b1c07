"""The headless faces ``--calibrate`` and ``--allan``.

``imu-tui --calibrate FILE [FILE ...] --out CAL.json``: finds the still poses
in each capture (one long capture, or one file per pose; a turn the gyro sees
but the accelerometer does not, about the vertical, is cut out), fits the
accelerometer model (``--fit``; ``auto`` falls back to six-position when the
full fit is ill-conditioned), names the sign convention when the file names say
which axis was up, fits the gyro (bias from the poses; scale and misalignment
from the rotations between them, ``imu_tui.calibration.gyro``) when the files
have gyro columns, prints the result with each pose's held-out residual, writes
CAL.json (through ``imu_tui.io.outfile``: never over an input; nothing is
written on any error).

``imu-tui --allan FILE [--json] [--plot] [--out JSON] [--kalibr YAML]``: overlapping
Allan deviation of a static capture per axis (accelerometer and gyro), the noise
terms fitted to it with their errors (``imu_tui.calibration.allan``), the filter
settings they imply, with a temperature column the bias slope per axis and the
deviation of the corrected signal, and with ``--kalibr`` an ``imu.yaml`` for Kalibr /
OpenVINS / VINS-Fusion. The capture is read once into reserved arrays and the still
test and Allan sums run per axis in blocks: about ``BYTES_PER_SAMPLE`` at peak.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from imu_tui.calibration.allan import (
    AllanResult,
    NoiseParameters,
    allan_deviation,
    identify_noise,
)
from imu_tui.calibration.fit import (
    FULL_MIN_ORIENTATIONS,
    distinct_orientations,
    fit_bias_only,
    fit_full,
    fit_six_position,
    held_out_residuals,
    missing_axis_poses,
)
from imu_tui.calibration.gyro import (
    GYRO_STILL_RADPS,
    GyroCapture,
    GyroFit,
    fit_gyro,
    split_turning,
)
from imu_tui.calibration.model import MAX_ACCEL_MPS2, STANDARD_GRAVITY, Calibration
from imu_tui.calibration.static import (
    StaticSegment,
    detect_static_segments,
    group_poses,
    still_mask,
)
from imu_tui.errors import DataError, UsageError

AXES = "xyz"
RATE_TOLERANCE = 0.02  # files whose rates differ by more than 2 % are refused
ALLAN_MIN_DURATION_S = 10.0
ALLAN_MIN_SAMPLES = 100
DRIFT_WARN_MPS2 = 0.05  # a pose whose half-means differ by more: "not still"
#: --calibrate and --allan hold the whole capture once (time, acceleration, gyro, line
#: numbers: 64 bytes a sample) and the still test's window statistics and the Allan
#: running sum (8 bytes each): about BYTES_PER_SAMPLE at peak (85 measured on 2M rows,
#: benchmarks/allan_speed.py). Past MAX_SAMPLES (about 0.5 GB) they stop with one line
#: instead of exhausting memory.
BYTES_PER_SAMPLE = 100
MAX_SAMPLES = 5_000_000  # 14 h at 100 Hz, 83 min at 1 kHz
READ_CHUNK_ROWS = 16384  # smaller chunks than the reader's default: less held while reading
GAP_WARN_S = 1.0  # a time step longer than this (and 100 intervals) is named in a warning


@dataclass
class Capture:
    """One file read whole: time (n,) s, acceleration (n, 3) m/s^2, file lines (n,),
    and the gyro rate (n, 3) rad/s (NaN without a gyro; ``has_accel`` False and the
    acceleration NaN: a gyro-only capture, for --allan); with ``temperature`` the
    temperature column (n,) as written (``temp_column`` its name), else None.
    ``rate_hz`` is 1 / the median Δt; ``mean_rate_hz`` (n − 1) / duration;
    ``bursty_rate_hz`` the reader's honest rate when it found bursty stamps."""

    path: str
    t_s: np.ndarray
    accel_mps2: np.ndarray
    lines: np.ndarray
    unit: str
    rate_hz: float
    gyro_radps: np.ndarray | None = None
    temp: np.ndarray | None = None
    temp_column: str | None = None
    mean_rate_hz: float | None = None
    bursty_rate_hz: float | None = None
    gap_warned: bool = False
    has_accel: bool = True  # False: --allan of a gyro-only capture (accel_mps2 all NaN)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) > 1 else 0.0


def _say(args: argparse.Namespace, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr)


def _warn(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr)


def _note(args: argparse.Namespace, text: str) -> None:
    _say(args, f"note: {text}")


class _Buffers:
    """Room for ``MAX_SAMPLES`` rows, filled chunk by chunk: the arrays are reserved
    once (untouched pages cost no memory), so the capture is never held twice (no
    list of chunks joined at the end); ``gyro`` and ``temp`` are filled only once a
    chunk has them."""

    def __init__(self, temperature: bool):
        self.n = 0
        self.t = np.empty(MAX_SAMPLES)
        self.a = np.empty((MAX_SAMPLES, 3))
        self.lines = np.empty(MAX_SAMPLES, dtype=np.int64)
        self.g: np.ndarray | None = None
        self.temp: np.ndarray | None = None
        self.temperature = temperature

    def add(self, chunk) -> None:
        i0, i1 = self.n, self.n + len(chunk.t_s)
        self.t[i0:i1] = chunk.t_s
        self.a[i0:i1] = chunk.accel_mps2
        self.lines[i0:i1] = chunk.lines
        g = getattr(chunk, "gyro_radps", None)
        if self.g is None and g is not None and not np.isnan(g).all():
            self.g = np.empty((MAX_SAMPLES, 3))
            self.g[:i0] = np.nan
        if self.g is not None:
            self.g[i0:i1] = np.nan if g is None else g
        temp = getattr(chunk, "temp", None)
        if self.temperature and self.temp is None and temp is not None:
            self.temp = np.empty(MAX_SAMPLES)
            self.temp[:i0] = np.nan
        if self.temp is not None:
            self.temp[i0:i1] = np.nan if temp is None else temp
        self.n = i1


def read_capture(
    path: str,
    rate_hz: float | None,
    sensor: str | None,
    temperature: bool = False,
    table: dict | None = None,
    mode: str = "calibrate",
) -> Capture:
    """Read a recording's time and acceleration (chunked, keeping only those, the
    gyro, and with ``temperature`` a temperature column).

    ``path`` may be a pipe, a FIFO or ``-`` (stdin): spooled first with the bounded
    wait of ``imu_tui.io.spool.open_input`` (``IMU_TUI_PIPE_WAIT_S``), the capture
    then named ``<stdin>`` or the FIFO's path. ``table``: the other ``open_table``
    options (``columns``, ``units``, ``time_unit``). ``mode`` (``calibrate`` or
    ``allan``) words the one warning about gaps in time."""
    from imu_tui.io.spool import open_input

    if sensor:  # a bad spec is the user's option (checked apart from the file's errors)
        from imu_tui.io.profiles import get_profile

        try:
            get_profile(sensor)
        except ValueError as exc:
            raise UsageError(f"--sensor: {exc}") from None
    source = open_input(path)  # a pipe, FIFO or stdin (-): spooled, bounded wait
    try:
        return _read_source(
            source.path, source.name, rate_hz, sensor, temperature, table or {}, mode
        )
    finally:
        source.close()


def _read_source(
    path: str,
    name: str,
    rate_hz: float | None,
    sensor: str | None,
    temperature: bool,
    table: dict,
    mode: str,
) -> Capture:
    """:func:`read_capture` of the file (or spool) ``path``, named ``name`` in messages."""
    from imu_tui.io.table import open_table  # lazy: keeps `import imu_tui.calibration` light

    try:
        reader = open_table(
            path,
            rate_hz=rate_hz,
            sensor=sensor,
            chunk_rows=READ_CHUNK_ROWS,
            temperature=temperature,
            name=name,
            **table,
        )
    except ValueError as exc:  # the file's, never --sensor's (checked above)
        if str(exc).startswith(("--columns", "--units", "--time-unit")):
            raise UsageError(str(exc)) from None  # an option that does not fit the file
        raise DataError.at(name, None, str(exc)) from None
    path = name
    buf = _Buffers(temperature)
    for chunk in reader:
        if buf.n + len(chunk.t_s) > MAX_SAMPLES:
            raise DataError.at(
                path,
                int(chunk.lines[-1]),
                f"capture too long: more than {MAX_SAMPLES} samples (held in memory, about "
                f"{BYTES_PER_SAMPLE} bytes each); split or decimate it",
            )
        _check_cells(path, chunk.accel_mps2, chunk.lines)
        buf.add(chunk)
    gap_warned = False
    for w in reader.warnings:
        if _FILTER_GAP_TAIL in w:  # the reader words it for --batch: no filters here
            w = w.replace(_FILTER_GAP_TAIL, _GAP_TAIL[mode])
            gap_warned = True
        _warn(w)
    if reader.meta.get("calibration") and reader.columns.get("accel") == "mps2":
        _warn(f"{path}: recorded with a calibration applied (sidecar); results are relative to it")
    n = buf.n
    if not n:
        raise DataError.at(path, None, "no data rows")
    t, a, lines = buf.t[:n], buf.a[:n], buf.lines[:n]
    g = buf.g[:n] if buf.g is not None else None
    temp = None if buf.temp is None else buf.temp[:n]
    has_accel = not (mode == "allan" and g is not None and np.isnan(a).all())
    missing = [AXES[i] for i in range(3) if has_accel and np.isnan(a[:, i]).all()]
    if missing:
        raise DataError.at(
            path,
            None,
            f"no a{missing[0]} values (no column, or every cell empty or nan): "
            "--calibrate and --allan need all three axes",
        )
    keep = _complete_rows(a if has_accel else None, g)
    if keep is not None:  # rows missing an axis: left out, said
        _warn(
            f"{path}: {int(np.count_nonzero(~keep))} rows missing an axis left out (first at "
            f"line {int(lines[np.argmin(keep)])}){_DROP_TAIL[mode]}"
        )
        t, a, lines = t[keep], a[keep], lines[keep]
        g = None if g is None else g[keep]
        temp = None if temp is None else temp[keep]
        n = len(t)
        if not n:
            raise DataError.at(path, None, "no row with every axis")
    rate = 1.0 / _median_inplace(np.diff(t)) if len(t) > 1 else float("nan")
    if not gap_warned:
        gap_warned = _warn_gap(path, t, lines, mode)
    gyro = g if g is not None else np.full((n, 3), np.nan)
    rules = getattr(reader, "time_rules", None)
    bursty = rules.stats.get("bursty_rate_hz") if rules is not None else None
    return Capture(
        path,
        t,
        a,
        lines,
        str(reader.columns.get("accel")),
        rate,
        gyro,
        temp=temp,
        temp_column=getattr(reader, "temperature_column", None),
        mean_rate_hz=(n - 1) / float(t[-1] - t[0]) if n > 1 and t[-1] > t[0] else None,
        bursty_rate_hz=None if bursty is None else float(bursty),
        gap_warned=gap_warned,
        has_accel=has_accel,
    )


#: what the warning about rows missing an axis adds, per mode
_DROP_TAIL = {
    "calibrate": " of the still detection and the fits",
    "allan": "; the Allan deviation treats the rest as evenly spaced",
}


def _complete_rows(a: np.ndarray | None, g: np.ndarray | None) -> np.ndarray | None:
    """(n,) True where a row has every axis of the acceleration ``a`` (n, 3) and the
    gyro ``g`` (n, 3) (each when given): the rows the still detection, the fits and
    the Allan deviation use (a cut device line left the rest NaN); None when all do."""
    nan = None
    for x in (a, g):
        if x is not None:
            row = np.isnan(x).any(axis=1)
            nan = row if nan is None else nan | row
    if nan is None or not nan.any():
        return None
    return ~nan


#: the end of the reader's gap warning (for --batch), and what it says here instead
_FILTER_GAP_TAIL = (
    "; the filters predict across each in one step (--model ins: bridged as one interval)"
)
_GAP_TAIL = {
    "calibrate": "; a still stretch is cut at each (the poses on its two sides are kept apart)",
    "allan": "; the samples are treated as evenly spaced across each",
}


def _table(args: argparse.Namespace) -> dict:
    """``--columns``, ``--units``, ``--time-unit`` as ``open_table`` keywords (as --batch)."""
    return {k: getattr(args, k, None) for k in ("columns", "units", "time_unit")}


def _median_inplace(d: np.ndarray) -> float:
    """``numpy.median`` of ``d`` (n >= 1,), partitioning ``d`` itself (no copy: the
    Δt of a long capture are as large as its time column)."""
    k = (len(d) - 1) // 2
    if len(d) % 2:
        d.partition(k)
        return float(d[k])
    d.partition([k, k + 1])
    return float((d[k] + d[k + 1]) / 2.0)


def _check_cells(path: str, accel: np.ndarray, lines: np.ndarray) -> None:
    """Refuse a reading beyond ±``MAX_ACCEL_MPS2`` (1e308 made every result null)."""
    bad = np.abs(accel) > MAX_ACCEL_MPS2  # (NaN compares False: a missing axis passes)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DataError.at(
            path,
            int(lines[row]),
            f"a{AXES[col]} = {accel[row, col]:g} m/s^2 is beyond ±{MAX_ACCEL_MPS2:g} m/s^2 "
            "(±100 g): not an accelerometer reading",
        )


def _warn_gap(path: str, t: np.ndarray, lines: np.ndarray, mode: str = "calibrate") -> bool:
    """Name the longest time step when it is longer than ``GAP_WARN_S`` and 100
    intervals (a paused or spliced recording; the reader did not name it); True when
    warned."""
    if len(t) < 3:
        return False
    dt = np.diff(t)
    j = int(np.argmax(dt))
    longest = float(dt[j])
    if longest > max(GAP_WARN_S, 100.0 * _median_inplace(dt)):
        _warn(
            f"{path}:{int(lines[j + 1])}: time jumps {longest:.6g} s (a paused or joined "
            f"recording?){_GAP_TAIL[mode]}"
        )
        return True
    return False


def _check_same(captures: list[Capture]) -> None:
    """Refuse files in different units or at different rates."""
    first = captures[0]
    for c in captures[1:]:
        if c.unit != first.unit:
            raise DataError.at(
                c.path,
                None,
                f"acceleration in {c.unit} but {first.path} is in {first.unit}; "
                "calibrate from captures in one unit",
            )
        if abs(c.rate_hz / first.rate_hz - 1) > RATE_TOLERANCE:
            raise DataError.at(
                c.path,
                None,
                f"sample rate {c.rate_hz:.4g} Hz but {first.path} is at {first.rate_hz:.4g} Hz; "
                "calibrate from captures at one rate",
            )


def _check_still_options(args: argparse.Namespace) -> None:
    if not args.still_window > 0:
        raise UsageError(f"--still-window must be > 0 s, got {args.still_window}")
    if args.still_threshold is not None and not args.still_threshold > 0:
        raise UsageError(f"--still-threshold must be > 0 m/s^2, got {args.still_threshold}")
    if not args.min_still > 0:
        raise UsageError(f"--min-still must be > 0 s, got {args.min_still}")
    if not args.gravity > 0:
        raise UsageError(f"--gravity must be > 0 m/s^2, got {args.gravity}")


def _segments(args: argparse.Namespace, cap: Capture) -> list[StaticSegment]:
    if len(cap.t_s) < 3 or cap.duration_s < args.min_still:
        raise DataError.at(
            cap.path,
            None,
            f"capture too short ({cap.duration_s:.2f} s); hold each pose still for at least "
            f"{args.min_still:g} s (--min-still)",
        )
    segs = detect_static_segments(
        cap.t_s,
        cap.accel_mps2,
        window_s=args.still_window,
        threshold_mps2=args.still_threshold,
        min_duration_s=args.min_still,
    )
    if not segs:
        _, thr = still_mask(cap.t_s, cap.accel_mps2, args.still_window, args.still_threshold)
        raise DataError.at(
            cap.path,
            int(cap.lines[0]),
            f"the board moves throughout: no still stretch of {args.min_still:g} s "
            f"(window std above {thr:.3g} m/s^2); hold each pose still",
        )
    still_s = sum(s.duration_s for s in segs)
    if still_s < 0.9 * cap.duration_s:
        _say(
            args,
            f"{cap.path}: {len(segs)} still segment(s), {still_s:.1f} s of "
            f"{cap.duration_s:.1f} s; the moving parts are ignored",
        )
    return segs


def _choose_fit(
    kind: str, poses: np.ndarray, gravity: float, sources: list[str], args: argparse.Namespace
) -> Calibration:
    """The ``--fit`` model; ``auto``: full with >= 9 orientations, falling back to
    six-position (with a warning that says why) when the full fit is ill-conditioned."""
    n_orient = int(distinct_orientations(poses).max() + 1)
    if kind == "auto":
        if n_orient >= FULL_MIN_ORIENTATIONS:
            try:
                return _fit(fit_full, "full", poses, gravity, sources)
            except DataError as exc:
                why = str(exc).removeprefix("calibration: ").split(";")[0]
                try:
                    cal = _fit(fit_six_position, "six-position", poses, gravity, sources)
                except DataError as six:
                    raise DataError(f"{exc}; nor does a six-position fit: {six}") from None
                _warn(
                    f"--fit auto: the full fit is ill-conditioned ({why}); fell back to "
                    "six-position (bias and scale per axis, no misalignment)"
                )
                return cal
        elif len(poses) == 1:
            kind = "bias-only"
        else:
            kind = "six-position"
    if kind == "bias-only":
        if len(poses) != 1:
            raise DataError(
                f"calibration: a bias-only fit takes one pose, found {len(poses)}; "
                "use --fit six-position or full, or capture a single flat pose"
            )
        cal = fit_bias_only(poses[0], gravity, sources)
        nxt = ", ".join(missing_axis_poses(poses))
        _note(
            args,
            "bias-only from one pose: the vertical axis's scale error is folded into its "
            f"bias; for bias and scale capture next: {nxt}",
        )
        return cal
    if kind == "six-position":
        return _fit(fit_six_position, kind, poses, gravity, sources)
    return _fit(fit_full, kind, poses, gravity, sources)


def _fit(fit, kind: str, poses: np.ndarray, gravity: float, sources: list[str]) -> Calibration:
    try:
        return fit(poses, gravity, sources)
    except ValueError as exc:  # a non-finite or singular result
        raise DataError(f"calibration: the {kind} fit gave no usable calibration ({exc})") from None


#: a file stem naming the axis that was up: ``xplus``, ``x_minus``, ``zp``, ``+z``, ``y-up``
_UP_NAME = re.compile(
    r"(?<![a-z0-9])(?:([+-])([xyz])|([xyz])[_\- ]?(plus|minus|pos|neg|up|down|p|m))(?![a-z0-9])"
)
_NEGATIVE = {"-", "minus", "neg", "down", "m"}


def named_up_axis(path: str) -> tuple[int, int] | None:
    """(axis index, sign) when the file's name says which axis was up, else None."""
    found = {
        ("xyz".index(m[2] or m[3]), -1 if (m[1] or m[4]) in _NEGATIVE else 1)
        for m in _UP_NAME.finditer(Path(path).stem.lower())
    }
    return found.pop() if len(found) == 1 else None


def sign_convention(segments: list[tuple[Capture, StaticSegment]]) -> tuple[str, list[str]]:
    """``specific-force`` (+g on the axis pointing up), ``gravity-vector`` (−g) or
    ``unknown``, from the files whose names say which axis was up (their first still
    pose); and the files whose reading names another axis."""
    votes, other, seen = [], [], set()
    for cap, seg in segments:
        if cap.path in seen:
            continue
        seen.add(cap.path)
        named = named_up_axis(cap.path)
        if named is None:
            continue
        m = np.asarray(seg.mean_mps2)
        i = int(np.argmax(np.abs(m)))
        if i != named[0]:
            other.append(f"{cap.path} reads gravity on {AXES[i]}")
            continue
        votes.append(int(np.sign(m[i])) * named[1])
    if not votes or (0 < sum(v > 0 for v in votes) < len(votes)):
        return "unknown", other
    return ("specific-force" if votes[0] > 0 else "gravity-vector"), other


def _report_convention(args, segments, cal: Calibration) -> Calibration:
    """Say which sign convention the file names show; a gravity-vector sensor gets its
    matrix negated so that the calibration outputs specific force (+g up)."""
    conv, other = sign_convention(segments)
    for o in other:
        _warn(f"{o}, not the axis its name says was up")
    if conv == "specific-force":
        _note(args, "sign convention: specific force (reads +g on the axis named up)")
    elif conv == "gravity-vector":
        _note(
            args,
            "sign convention: gravity vector (reads -g on the axis named up); the "
            "calibration's matrix is negated so that it outputs specific force (+g up)",
        )
        cal = replace(cal, matrix=-cal.matrix_array)
    else:
        _note(
            args,
            "sign convention: not known from these captures (name the files by the axis up, "
            "e.g. xplus.csv, zminus.csv, to check it); assumed specific force (+g up)",
        )
    return cal


def _inputs(files: list[str], calibration: str | None = None) -> list[str]:
    """The files a run reads: each capture, its sidecar, and ``--calibration``."""
    from imu_tui.io.recording import sidecar_path

    return [*files, *(str(sidecar_path(f)) for f in files), *([calibration] if calibration else [])]


def _check_out(out: str | None, inputs: list[str], force: bool = False) -> None:
    """A refused ``--out`` (no folder, an input, a device, without ``force`` an existing
    recording...) fails before any work."""
    if out:
        from imu_tui.io.outfile import check_target

        check_target(out, inputs, force)


def run_calibrate(args: argparse.Namespace) -> int:
    """``--calibrate FILE [FILE ...] --out CAL.json``; returns the exit code."""
    _check_still_options(args)
    out = Path(args.out)
    files = list(args.calibrate)
    inputs = _inputs(files)
    _check_out(args.out, inputs, bool(getattr(args, "force", False)))
    captures = [read_capture(f, args.rate, args.sensor, table=_table(args)) for f in files]
    _check_same(captures)
    segments: list[tuple[Capture, StaticSegment]] = []
    per_capture: list[list[StaticSegment]] = []
    for cap in captures:
        segs = _segments(args, cap)
        segments += [(cap, s) for s in segs]
        # the gyro's poses: a turn about the vertical leaves the accelerometer still (the
        # accelerometer's pose is right through it; the gyro's bias and rotations are not)
        if _has_gyro(cap):
            segs = split_turning(
                cap.t_s, cap.accel_mps2, cap.gyro_radps, segs, args.still_window, args.min_still
            )
        per_capture.append(segs)
    segs = [s for _, s in segments]
    poses = group_poses(segs)
    means = np.array([p.mean_mps2 for p in poses])
    try:
        cal = _choose_fit(args.fit, means, args.gravity, files, args)
    except DataError as exc:  # name the file and the pose's first line
        raise _located(exc, segments, poses) from None
    cal = _report_convention(args, segments, cal)
    resid = cal.residuals(means)
    samples = [_pose_samples(segments, p) for p in poses]
    try:
        held = held_out_residuals(cal.kind, samples, cal.gravity_mps2)
    except DataError:
        held = np.full(len(poses), np.nan)
    spread = np.array([_norm_spread(cal, x) for x in samples])
    if np.all(np.isfinite(held)):
        cal = replace(cal, residual_rms_mps2=float(np.sqrt(np.mean(held**2))))
    gyro_fit = _fit_gyro(captures, per_capture, cal)
    if gyro_fit is not None:
        cal = cal.with_gyro(gyro_fit.gyro)

    no_gyro = None if gyro_fit is not None else _no_gyro_reason(captures, segments)

    # warnings: poses that were not quite still, or do not fit
    med_std = float(np.median([max(s.std_mps2) for s in segs]))
    notes: list[str] = []
    for cap, s in segments:
        where = f"{cap.path}:{int(cap.lines[s.start])}: t {s.t_start_s:.2f}-{s.t_stop_s:.2f} s"
        if s.drift_mps2 > DRIFT_WARN_MPS2:
            notes.append(f"{where}: pose not still (its mean moved {s.drift_mps2:.3g} m/s^2)")
        elif max(s.std_mps2) > 2.0 * med_std:
            notes.append(
                f"{where}: pose not still (std {max(s.std_mps2):.3g} m/s^2, others {med_std:.3g})"
            )
    if len(poses) > 1:
        for k, r in enumerate(resid):
            if (
                abs(r) > max(5.0 * cal.residual_rms_mps2, 0.01 * cal.gravity_mps2)
                and len(resid) > 6
            ):
                notes.append(f"pose {k + 1}: residual {r:+.4g} m/s^2 (moved, or a bad pose?)")
    for n in notes:
        _warn(n)

    cal.save(out, inputs)  # last: nothing is written on an error above
    if args.json:
        doc = {
            "calibration": cal.to_dict(),
            "out": str(out),
            "poses": [
                _pose_json(segments, p, means[k], resid[k], held[k], spread[k])
                for k, p in enumerate(poses)
            ],
            "warnings": notes,
        }
        if gyro_fit is not None:
            doc["gyro_fit"] = _gyro_json(gyro_fit)
        else:
            doc["no_gyro_block"] = no_gyro
        print(json.dumps(doc, indent=2))
    else:
        print(cal.describe())
        print(_pose_table(segments, poses, means, cal, resid, held, spread))
        if gyro_fit is not None:
            print(gyro_fit.summary())
        else:
            print(f"gyro: no gyro block ({no_gyro})")
        print(f"written: {out}")
    return 0


_POSE_NUMBER = re.compile(r"\bpose (\d+) ")


def _located(exc: DataError, segments: list[tuple[Capture, StaticSegment]], poses) -> DataError:
    """A fit's ``calibration: what`` as ``file:line: what``: the line of the first sample
    of the pose it names (the one pose of a bias-only fit), else the capture's file
    (the first of several, with how many more)."""
    text = str(exc)
    if not text.startswith("calibration: "):
        return exc  # named already
    what = text.removeprefix("calibration: ")
    m = _POSE_NUMBER.search(what)
    tilted = m is None and len(poses) == 1 and "tilted" in what  # the bias-only pose
    k = int(m[1]) - 1 if m else (0 if tilted else None)
    if k is not None and 0 <= k < len(poses):
        cap, seg = segments[poses[k].members[0]]
        return DataError.at(cap.path, int(cap.lines[seg.start]), what)
    paths = list(dict.fromkeys(cap.path for cap, _ in segments))
    more = f" (and {len(paths) - 1} more file(s))" if len(paths) > 1 else ""
    return DataError.at(paths[0] + more if paths else "calibration", None, what)


#: a gyro's rate at rest with more noise than this (rms, rad/s: 2.9 deg/s; MEMS parts
#: read 0.01-0.5 deg/s) or a larger median (0.35 rad/s: 20 deg/s of bias) is not in rad/s
GYRO_REST_NOISE_RADPS = 0.05
GYRO_REST_BIAS_RADPS = 0.35


def _has_gyro_any(captures: list[Capture]) -> bool:
    return any(_has_gyro(c) for c in captures)


def _no_gyro_reason(captures: list[Capture], segments) -> str:
    """Why the calibration has no gyro block: no gyro columns, or no pose where the
    gyro was still; then, when its rate while the accelerometer is still is far noisier
    (rms about the pose's mean) or more biased than any MEMS gyro's, the unit hint."""
    if not _has_gyro_any(captures):
        return "the captures have no gyro columns"
    why = (
        "no pose where the gyro was still: every window mean rate was more than "
        f"{np.degrees(GYRO_STILL_RADPS):g} deg/s from the median"
    )
    rms, med = [], []
    for cap, seg in segments:
        if _has_gyro(cap):
            g = cap.gyro_radps[seg.start : seg.stop]
            g = g[np.isfinite(g).all(axis=1)]
            if len(g) > 1:
                rms.append(float(np.sqrt(np.mean((g - g.mean(axis=0)) ** 2, axis=0)).max()))
                med.append(float(np.abs(np.median(g, axis=0)).max()))
    if rms and (min(rms) > GYRO_REST_NOISE_RADPS or min(med) > GYRO_REST_BIAS_RADPS):
        why += (
            f"; while the accelerometer is still the gyro reads {min(rms):.3g} rad/s rms "
            f"about a median of {min(med):.3g} rad/s, beyond any MEMS gyro at rest: "
            "deg/s under rad/s headers? (--units gyro=deg/s, or name the columns g?_dps)"
        )
    return why


def _has_gyro(cap: Capture) -> bool:
    return cap.gyro_radps is not None and bool(np.isfinite(cap.gyro_radps).any())


def _pose_samples(segments: list[tuple[Capture, StaticSegment]], pose) -> np.ndarray:
    """A pose's readings (n, 3) m/s^2: its segments' halves kept in order (first halves
    first), so the held-out split is within each segment."""
    parts = [segments[i][0].accel_mps2[segments[i][1].start : segments[i][1].stop]
             for i in pose.members]  # fmt: skip
    first = [p[: len(p) // 2] for p in parts]
    second = [p[len(p) // 2 :] for p in parts]
    if len(parts) == 1:
        return parts[0]
    a, b = np.vstack(first), np.vstack(second)
    # equal halves so that the split in held_out_residuals falls between them
    n = min(len(a), len(b))
    return np.vstack([a[:n], b[:n]])


def _fit_gyro(captures: list[Capture], per_capture, cal: Calibration) -> GyroFit | None:
    caps = [
        GyroCapture(c.path, c.t_s, c.accel_mps2, c.gyro_radps, s)
        for c, s in zip(captures, per_capture, strict=True)
        if _has_gyro(c)
    ]
    try:
        return fit_gyro(caps, cal) if caps else None
    except ValueError as exc:  # a bias beyond any gyro: wrong units
        where = caps[0].path if len(caps) == 1 else "calibration"
        raise DataError.at(
            where, None, f"the gyro gives no usable calibration ({exc}); check its unit"
        ) from None


def _gyro_json(f: GyroFit) -> dict:
    return {
        "kind": f.gyro.kind,
        "poses": f.poses,
        "bias_spread_radps": [float(v) for v in f.bias_spread_radps],
        "rotations": [
            {
                "where": m.where,
                "angle_deg": m.angle_deg,
                "turn": m.turn or None,
                "misfit_bias_only_deg": m.before_deg,
                "misfit_deg": None if f.reason else m.after_deg,  # a rejected fit: not applied
                "misfit_rejected_fit_deg": m.after_deg if f.reason else None,
            }
            for m in f.motions
        ],
        "noise_gain": f.gain if np.isfinite(f.gain) else None,
        "reason_bias_only": f.reason or None,
    }


def _pose_source(segments: list[tuple[Capture, StaticSegment]], member: int) -> str:
    cap, s = segments[member]
    return f"{Path(cap.path).name} {s.t_start_s:.1f}-{s.t_stop_s:.1f} s"


def _norm_spread(cal: Calibration, x: np.ndarray, block: int = 65536) -> float:
    """std of |cal.apply(x)| over the rows of x (n, 3) m/s^2, applied a block at a time
    (only the (n,) norms are held, not an (n, 3) copy and its temporaries)."""
    norms = np.empty(x.shape[0])
    for lo in range(0, x.shape[0], block):
        norms[lo : lo + block] = np.linalg.norm(cal.apply(x[lo : lo + block]), axis=1)
    return float(np.std(norms))


def _pose_json(segments, pose, mean, r, held, spread) -> dict:
    return {
        "mean_mps2": [float(v) for v in mean],
        "samples": pose.n,
        "sources": [_pose_source(segments, i) for i in pose.members],
        "residual_mps2": float(r),
        "held_out_residual_mps2": float(held) if np.isfinite(held) else None,
        "norm_spread_mps2": float(spread),
    }


def _pose_table(segments, poses, means, cal: Calibration, resid, held, spread) -> str:
    mg = 1e3 / STANDARD_GRAVITY
    rows = [
        f"{'pose':>4}  {'mean reading x, y, z (m/s^2)':>30}  {'|a| raw':>8}  "
        f"{'|a| cal':>8}  {'residual':>10}  {'(mg)':>7}  {'held-out mg':>11}  "
        f"{'spread mg':>9}  source"
    ]
    cal_norm = np.linalg.norm(cal.apply(means), axis=1)
    for k, p in enumerate(poses):
        m = means[k]
        src = _pose_source(segments, p.members[0])
        if len(p.members) > 1:
            src += f" (+{len(p.members) - 1})"
        rows.append(
            f"{k + 1:>4}  {m[0]:+9.4f} {m[1]:+9.4f} {m[2]:+9.4f}  {np.linalg.norm(m):8.4f}  "
            f"{cal_norm[k]:8.4f}  {resid[k]:+10.5f}  {resid[k] * mg:+7.3f}  "
            f"{held[k] * mg:11.3f}  {spread[k] * mg:9.3f}  {src}"
        )
    rows.append(
        "(residual: |a| - g of the pose mean, 0 by construction when the poses are as many "
        "as the model's parameters; held-out: the same from a fit on the other half of "
        "every pose's samples; spread: std of |a| over the pose's samples)"
    )
    return "\n".join(rows)


# ---- --allan ---------------------------------------------------------------------------
UNITS = {
    "tau_s": "s",
    "adev": "m/s^2",
    "white_noise_density": "m/s^2/sqrt(Hz)",
    "bias_instability": "m/s^2",
    "random_walk": "m/s^3/sqrt(Hz)",
    "qa": "(m/s^2)^2/Hz",
    "qb": "(m/s^3)^2/Hz",
    "sigma_d_mps2": "m/s^2",
    "sigma_bd_mps2": "m/s^2",
}


def _allan_capture(args: argparse.Namespace) -> Capture:
    cap = read_capture(
        args.allan, args.rate, args.sensor, temperature=True, table=_table(args), mode="allan"
    )
    if args.calibration:
        cap.accel_mps2 = Calibration.load(args.calibration).apply(cap.accel_mps2)
    if len(cap.t_s) < ALLAN_MIN_SAMPLES or cap.duration_s < ALLAN_MIN_DURATION_S:
        raise DataError.at(
            cap.path,
            None,
            f"capture too short for Allan deviation ({len(cap.t_s)} samples, "
            f"{cap.duration_s:.1f} s); need at least {ALLAN_MIN_DURATION_S:g} s "
            "(minutes for the white noise, hours for the bias instability)",
        )
    irregular = _honest_rate(cap)
    if not cap.has_accel:  # the motion check reads the accelerometer
        _warn(
            f"{cap.path}: no accelerometer values (every cell empty or nan): the gyro alone, "
            "not checked for motion (keep the board still)"
        )
        still = np.ones(len(cap.t_s), dtype=bool)
    else:
        still, thr = still_mask(
            cap.t_s, cap.accel_mps2, args.still_window, args.still_threshold, rate_hz=cap.rate_hz
        )
    if not still.all():
        j = int(np.argmin(still))
        raise DataError.at(
            cap.path,
            int(cap.lines[j]),
            f"motion at t = {cap.t_s[j]:.2f} s (window std above {thr:.3g} m/s^2): "
            "Allan deviation needs a static capture",
        )
    del still
    if not irregular and not cap.gap_warned:
        dt = np.diff(cap.t_s)
        gaps = int(np.count_nonzero(dt > 1.5 * _median_inplace(dt)))
        if gaps:
            _warn(f"{cap.path}: {gaps} gap(s) in time (lost samples?); treated as evenly spaced")
    return cap


#: median Δt below this fraction of duration / samples: the stamps are no sample clock
IRREGULAR_MEDIAN = 1.0 / 1.5


def _honest_rate(cap: Capture) -> bool:
    """Set ``cap.rate_hz`` to the rate the samples were taken at; True when the stamps
    were irregular (then the mean rate is used, with a warning).

    Allan deviation takes τ0 = 1 / rate, and N = σ(τ0) √τ0: a rate read from
    bursty host stamps (the median Δt of a burst) gives N several times too low.
    The reader's burst test re-times regular bursts (``bursty_rate_hz``: the rate is
    then its mean rate); stamps whose median Δt is still below 2/3 of duration /
    samples (irregular bursts) are read at the mean rate (n − 1) / duration."""
    if cap.bursty_rate_hz is not None:
        cap.rate_hz = cap.bursty_rate_hz
        return False
    mean = cap.mean_rate_hz
    if mean is None or not cap.rate_hz * IRREGULAR_MEDIAN > mean:
        return False
    _warn(
        f"{cap.path}: time stamps irregular (median Δt {1e3 / cap.rate_hz:.3g} ms but "
        f"duration / samples {1e3 / mean:.3g} ms: stamped by the host in bursts?); Allan "
        f"deviation uses the mean rate {mean:.6g} Hz (--rate HZ sets it)"
    )
    cap.rate_hz = mean
    return True


def _fit_fields(p: NoiseParameters) -> dict:
    """The fit's extras of one axis: 1-σ errors of N, B, K, the bound on an unseen
    K, the τ fitted and whether a filter rise was left out."""
    return {
        "white_noise_density_err": p.white_noise_density_err,
        "bias_instability_err": p.bias_instability_err,
        "random_walk_err": p.random_walk_err,
        "random_walk_bound": p.random_walk_bound,
        "tau_fit_s": None if p.tau_fit_s is None else list(p.tau_fit_s),
        "filter_rise": p.filter_rise,
    }


def accel_axes(cap: Capture, res: AllanResult) -> dict:
    """Per accelerometer axis: deviations, N, B, K with errors, datasheet and filter
    figures; a constant axis is a DataError naming the file."""
    dt = 1.0 / res.rate_hz
    axes = {}
    for i, name in enumerate(AXES):
        try:
            p = identify_noise(res, i)
        except ValueError:  # zero at every tau
            raise DataError.at(
                cap.path,
                None,
                f"a{name} does not change (Allan deviation 0 at every tau): a stuck or "
                "unconnected sensor axis, or a column of constants",
            ) from None
        axes[name] = {
            **_curve(res, i, p),
            **_fit_fields(p),
            "tau_white_s": list(p.tau_white_s),
            "tau_bias_instability_s": p.tau_bias_s,
            "tau_random_walk_s": None if p.tau_random_walk_s is None else list(p.tau_random_walk_s),
            "bias_instability_is_bound": p.bias_instability_is_bound,
            "datasheet": p.datasheet(),
            "filter": p.filter_settings(dt),
        }
    return axes


def allan_summary(
    cap: Capture,
    res: AllanResult | None,
    gyro_res: AllanResult | None = None,
    temperature: dict | None = None,
) -> dict:
    """The contract's ``--allan --json`` document; with ``gyro_res`` also ``gyro_axes``
    and ``gyro_units``; with ``temperature`` (:func:`temperature_block`) a
    ``temperature`` block. ``res`` None (a gyro-only capture): ``axes`` is empty and
    ``accelerometer`` says it is absent (``gyro_res`` is then required)."""
    first = res if res is not None else gyro_res
    assert first is not None
    doc = {
        "file": cap.path,
        "samples": int(first.n_samples),
        "duration_s": cap.duration_s,
        "rate_hz": first.rate_hz,
        "axes": accel_axes(cap, res) if res is not None else {},
        **({} if res is not None else {"accelerometer": NO_ACCEL_NOTE}),
        "units": UNITS,
        "confidence": "68.3 % chi-squared interval, white-noise edf (NIST SP 1065 Table 5)",
        "fit": FIT_NOTE,
    }
    if gyro_res is not None:
        doc["gyro_axes"] = gyro_axes(gyro_res)
        doc["gyro_units"] = GYRO_UNITS
    if temperature is not None:
        doc["temperature"] = temperature
    return doc


#: ``accelerometer`` of a gyro-only capture's summary (its ``axes`` is empty)
NO_ACCEL_NOTE = "absent: every accelerometer cell is empty or nan (a gyro-only capture)"

FIT_NOTE = (
    "N, B, K: weighted least squares of sigma^2 = N^2/tau + 0.4413 B^2 + K^2 tau/3 "
    "(weights edf / (2 model^2)) over tau_fit_s, from the -1/2 slope on; *_err: 1-sigma "
    "errors from the edf; K null when not seen (random_walk_bound bounds it); "
    "bias_instability_is_bound: B is the bound sigma_min / 0.664"
)


def _curve(res: AllanResult, i: int, p: NoiseParameters) -> dict:
    """Axis i's deviations (τ, σ and its bounds) and identified N, B, K, as JSON."""
    return {
        "tau_s": res.tau_s.tolist(),
        "adev": res.adev[:, i].tolist(),
        "adev_lo": res.adev_lo[:, i].tolist(),
        "adev_hi": res.adev_hi[:, i].tolist(),
        "white_noise_density": p.white_noise_density,
        "bias_instability": p.bias_instability,
        "random_walk": p.random_walk,
    }


#: units of ``gyro_axes``: the same terms for a rate sensor
GYRO_UNITS = {
    "tau_s": "s",
    "adev": "rad/s",
    "white_noise_density": "rad/s/sqrt(Hz)",
    "bias_instability": "rad/s",
    "random_walk": "rad/s^2/sqrt(Hz)",
}


def gyro_axes(res: AllanResult) -> dict:
    """Per gyro axis: the deviations and N (angle random walk), B, K with their errors,
    the datasheet figures in °/√h and °/h. An axis whose deviation is 0 everywhere is
    left out."""
    out = {}
    deg = 180.0 / math.pi
    for i, name in enumerate(AXES):
        try:
            p = identify_noise(res, i)
        except ValueError:  # a constant channel (a board without a gyro prints 0)
            continue
        n_err, b_err = p.white_noise_density_err, p.bias_instability_err
        out[name] = {
            **_curve(res, i, p),
            **_fit_fields(p),
            "tau_bias_instability_s": p.tau_bias_s,
            "bias_instability_is_bound": p.bias_instability_is_bound,
            "datasheet": {
                "angle_random_walk_deg_per_sqrt_h": p.white_noise_density * deg * 60.0,
                "angle_random_walk_err_deg_per_sqrt_h": (
                    None if n_err is None else n_err * deg * 60.0
                ),
                "bias_instability_deg_per_h": p.bias_instability * deg * 3600.0,
                "bias_instability_err_deg_per_h": None if b_err is None else b_err * deg * 3600.0,
                "rate_random_walk_deg_per_h_1_5": (
                    None if p.random_walk is None else p.random_walk * deg * 3600.0**1.5
                ),
            },
        }
    return out


# ---- temperature -----------------------------------------------------------------------
TEMP_MIN_SPAN = 0.5  # a temperature range narrower than this (unit of the column): no slope


def _bias_slopes(y: np.ndarray, tc: np.ndarray, names: str) -> tuple[dict, np.ndarray]:
    """Per column of ``y`` (n, k), the least-squares slope s of y = c + s·tc (``tc``:
    the centred temperature), its white-residual standard error and the correlation
    coefficient; and the slopes (k,)."""
    stt = float(np.einsum("i,i->", tc, tc))
    out, slopes = {}, np.zeros(y.shape[1])
    n = len(tc)
    for j, name in enumerate(names[: y.shape[1]]):
        col = y[:, j]
        yc_mean = float(col.mean())
        sty = float(np.einsum("i,i->", tc, col)) - yc_mean * float(tc.sum())  # Σ tc (y − ȳ)
        syy = float(np.einsum("i,i->", col, col)) - n * yc_mean * yc_mean  # Σ (y − ȳ)²
        slope = sty / stt  # s = Σ tc (y − ȳ) / Σ tc²
        resid = max(syy - slope * sty, 0.0)  # Σ r² = Σ (y − ȳ)² − s Σ tc (y − ȳ)
        out[name] = {
            "bias_slope": slope,
            "bias_slope_err": math.sqrt(resid / max(n - 2, 1) / stt),
            "correlation": sty / math.sqrt(stt * syy) if syy > 0 else 0.0,
        }
        slopes[j] = slope
    return out, slopes


def temperature_block(cap: Capture, gyro_ok: bool) -> dict | None:
    """The ``temperature`` block of the Allan summary, or None without a temperature
    column: the column's range; per accelerometer (and gyro) axis the bias slope
    against temperature (a straight line y = c + s (T − T̄) by least squares;
    ``bias_slope_err`` assumes white residuals, so it is a lower bound when the
    bias also drifts), and the Allan deviation and N, B, K of the corrected signal
    y − s (T − T̄). Empty temperature cells are filled by linear interpolation."""
    if cap.temp is None:
        return None
    temp = cap.temp
    good = np.isfinite(temp)
    block: dict = {"column": cap.temp_column, "unit": "as written in the file (e.g. degC)"}
    if good.sum() < 2:
        return {**block, "note": "no temperature values"}
    if not good.all():
        idx = np.arange(len(temp))
        temp = np.interp(idx, idx[good], temp[good])
    lo, hi, mean = float(temp.min()), float(temp.max()), float(temp.mean())
    block.update({"min": lo, "max": hi, "mean": mean})
    if hi - lo < TEMP_MIN_SPAN:
        return {**block, "note": f"temperature spans less than {TEMP_MIN_SPAN:g}: no slope"}
    tc = temp - mean
    rate = cap.rate_hz
    for key, data, names in (("axes", cap.accel_mps2, AXES), ("gyro_axes", cap.gyro_radps, AXES)):
        if key == "gyro_axes" and (not gyro_ok or data is None):
            continue
        if key == "axes" and not cap.has_accel:
            continue
        slopes_doc, slopes = _bias_slopes(data, tc, names)
        corrected = data - tc[:, None] * slopes[None, :]  # y − s (T − T̄)
        res = allan_deviation(corrected, rate)
        del corrected
        for i, name in enumerate(names):
            try:
                p = identify_noise(res, i)
            except ValueError:
                continue
            slopes_doc[name]["corrected"] = {**_curve(res, i, p), **_fit_fields(p)}
            slopes_doc[name]["corrected"]["bias_instability_is_bound"] = p.bias_instability_is_bound
        block[key] = slopes_doc
    block["slope_units"] = {
        "axes": "m/s^2 per unit of temperature",
        "gyro_axes": "rad/s per unit of temperature",
    }
    return block


# ---- Kalibr / OpenVINS / VINS imu.yaml -------------------------------------------------
KALIBR_TOPIC = "/imu0"


def kalibr_yaml(doc: dict, source: str) -> str:
    """An ``imu.yaml`` as Kalibr, OpenVINS and VINS-Fusion read it, from an Allan
    summary: the continuous-time noise density N and bias random walk K, each the
    largest over the axes for that quantity (the rule of ``--noise-from``,
    ``imu_tui.calibration.noisefile.noise_from_doc``; the comment names the axis);
    where K is not seen, the summary's ``random_walk_bound``, said in a comment.
    Needs the gyro block."""
    from imu_tui.calibration.noisefile import noise_from_doc

    if not doc.get("gyro_axes"):
        raise DataError.at(
            source,
            None,
            "--kalibr needs the gyroscope's noise too, and the capture has no gyro "
            "columns (gx_radps, gx_dps, ...)",
        )
    if not doc.get("axes"):
        raise DataError.at(
            source, None, "--kalibr needs the accelerometer's noise too, and the capture has none"
        )
    qa, qb, notes_a = noise_from_doc(doc, tuple(AXES), "axes", Path(source).name)
    qg, qbg, notes_g = noise_from_doc(doc, tuple(doc["gyro_axes"]), "gyro_axes", Path(source).name)
    bound_a = "; an upper bound: K not seen, record longer" if notes_a else ""
    bound_g = "; an upper bound: K not seen, record longer" if notes_g else ""
    lines = [
        f"# IMU noise for Kalibr / OpenVINS / VINS-Fusion, from imu-tui --allan {source}",
        "# continuous-time densities (Allan deviation fit); each value is the largest over",
        "# the axes for that quantity (so N and K may come from different axes); a K not",
        "# seen is the summary's random_walk_bound (the 'K <' of the text output)",
        f"rostopic: {KALIBR_TOPIC}",
        f"update_rate: {float(doc['rate_hz']):.10g}  # Hz",
        f"accelerometer_noise_density: {math.sqrt(qa)!r}  # m/s^2/sqrt(Hz) (white noise N, "
        f"axis {_largest(doc['axes'], qa, 'n')})",
        f"accelerometer_random_walk: {math.sqrt(qb)!r}  # m/s^3/sqrt(Hz) (bias random walk K, "
        f"axis {_largest(doc['axes'], qb, 'k')}{bound_a})",
        f"gyroscope_noise_density: {math.sqrt(qg)!r}  # rad/s/sqrt(Hz) (angle random walk N, "
        f"axis {_largest(doc['gyro_axes'], qg, 'n')})",
        f"gyroscope_random_walk: {math.sqrt(qbg)!r}  # rad/s^2/sqrt(Hz) (bias random walk K, "
        f"axis {_largest(doc['gyro_axes'], qbg, 'k')}{bound_g})",
    ]
    return "\n".join(lines) + "\n"


def _largest(axes: dict, q: float, what: str) -> str:
    """The axis whose N² (``what`` ``n``) or K² (``k``: K, else its bound) is ``q``."""
    for a, ax in axes.items():
        v = ax["white_noise_density"] if what == "n" else ax["random_walk"]
        if v is None:
            v = ax.get("random_walk_bound")
        if v is not None and v * v == q:
            return a
    return "?"


def _k_text(ax: dict) -> str:
    """K ± its error, or ``< bound (not seen)`` (the bound --kalibr and --noise-from use)."""
    if ax["random_walk"] is not None:
        return _pm(ax["random_walk"], ax["random_walk_err"])
    return f"< {_fmt(ax['random_walk_bound'], '.3e')} (not seen)"


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return "-" if v is None else format(v, spec)


def _pm(v: float | None, err: float | None) -> str:
    """``v ± err`` (3 significant figures), ``v`` alone without an error, ``-`` for None."""
    if v is None:
        return "-"
    return f"{v:.3e}" + ("" if err is None else f" ±{err:.1e}")


def _allan_table(doc: dict, res: AllanResult | None) -> str:
    gaps_s = doc["duration_s"] - (doc["samples"] - 1) / doc["rate_hz"]  # span not sampled
    gap_text = f" ({gaps_s:.1f} s of it in gaps)" if gaps_s > 10.0 / doc["rate_hz"] else ""
    head = f"{doc['file']}: {doc['samples']} samples, {doc['duration_s']:.1f} s{gap_text} at "
    if res is None:  # a gyro-only capture
        lines = [head + f"{doc['rate_hz']:.4g} Hz; accelerometer {doc['accelerometer']}"]
    else:
        lines = [
            head + f"{doc['rate_hz']:.4g} Hz; overlapping Allan deviation (m/s^2), "
            "68.3 % bounds in the JSON",
            *_accel_lines(doc, res),
        ]
    lines += _gyro_lines(doc)
    temp = doc.get("temperature")
    if temp:
        lines += _temperature_lines(temp)
    return "\n".join(lines)


def _accel_lines(doc: dict, res: AllanResult) -> list[str]:
    """The accelerometer part of the --allan text: deviations, N B K, filter settings."""
    lines = [
        f"{'tau_s':>10} {'terms':>9} " + " ".join(f"{'adev_' + a:>11}" for a in AXES),
    ]
    for j in range(len(res.tau_s)):
        vals = " ".join(f"{res.adev[j, i]:11.4e}" for i in range(3))
        lines.append(f"{res.tau_s[j]:10.4g} {res.n_terms[j]:9d} {vals}")
    lines.append("")
    head = (
        f"{'axis':<4} {'N m/s^2/rtHz':>13} {'ug/rtHz':>9} {'m/s/rth':>9} {'B m/s^2':>10} "
        f"{'ug':>8} {'at tau s':>9} {'K m/s^3/rtHz':>13} {'ug/rts':>8}"
    )
    lines.append(head)
    for a in AXES:
        ax = doc["axes"][a]
        ds = ax["datasheet"]
        bound = "<" if ax["bias_instability_is_bound"] else " "
        lines.append(
            f"{a:<4} {ax['white_noise_density']:13.4e} "
            f"{ds['white_noise_density_ug_per_sqrt_hz']:9.2f} "
            f"{ds['velocity_random_walk_m_per_s_per_sqrt_h']:9.4f} "
            f"{bound}{ax['bias_instability']:9.3e} {ds['bias_instability_ug']:8.2f} "
            f"{ax['tau_bias_instability_s']:9.4g} {_fmt(ax['random_walk'], '13.4e'):>13} "
            f"{_fmt(ds['random_walk_ug_per_sqrt_s'], '8.3f'):>8}"
        )
    lines.append("")
    lines.append("weighted fit sigma^2 = N^2/tau + 0.4413 B^2 + K^2 tau/3, 1-sigma errors:")
    for a in AXES:
        ax = doc["axes"][a]
        fit = ax["tau_fit_s"]
        rise = "; filter rise before it left out" if ax["filter_rise"] else ""
        k_text = _k_text(ax)
        lines.append(
            f"  {a}: N {_pm(ax['white_noise_density'], ax['white_noise_density_err'])}  "
            f"B {'<' if ax['bias_instability_is_bound'] else ''}"
            f"{_pm(ax['bias_instability'], ax['bias_instability_err'])}  K {k_text}  "
            f"(tau {fit[0]:.4g}-{fit[1]:.4g} s{rise})"
        )
    lines.append("")
    lines.append(
        f"filter settings at dt = {1 / doc['rate_hz']:.4g} s (zupt model: qa = N^2, qb = K^2):"
    )
    for a in AXES:
        f = doc["axes"][a]["filter"]
        lines.append(
            f"  {a}: qa = {f['qa']:.4e} (m/s^2)^2/Hz   qb = {_fmt(f['qb'], '.4e')} (m/s^3)^2/Hz   "
            f"sigma_d = N/sqrt(dt) = {f['sigma_d_mps2']:.4e} m/s^2   "
            f"sigma_bd = K sqrt(dt) = {_fmt(f['sigma_bd_mps2'], '.4e')} m/s^2"
        )
    if any(doc["axes"][a]["random_walk"] is None for a in AXES):
        lines.append("  (K '-': no rate random walk seen within the capture; record longer)")
    if any(doc["axes"][a]["bias_instability_is_bound"] for a in AXES):
        lines.append("  (B '<': no flicker floor seen, an upper bound; record longer)")
    return lines


def _gyro_lines(doc: dict) -> list[str]:
    """The gyro part of the --allan text (none without a gyro)."""
    lines: list[str] = []
    gyro = doc.get("gyro_axes")
    if gyro:
        lines.append("")
        lines.append("gyro: angle random walk deg/sqrt(h), bias instability deg/h (1-sigma errors)")
        for a, g in gyro.items():
            ds = g["datasheet"]
            lines.append(
                f"  {a}: ARW {_pm(ds['angle_random_walk_deg_per_sqrt_h'], ds['angle_random_walk_err_deg_per_sqrt_h'])}"  # noqa: E501
                f"  BI {'<' if g['bias_instability_is_bound'] else ''}"
                f"{_pm(ds['bias_instability_deg_per_h'], ds['bias_instability_err_deg_per_h'])}"
                f"  K {_k_text(g)} rad/s^2/sqrt(Hz)"
            )
    return lines


def _gyro_plot(doc: dict, gyro_res: AllanResult | None) -> str:
    """--plot of a gyro-only capture: the gyro's deviations (rad/s)."""
    from imu_tui.termplot import allan_plot

    if gyro_res is None or not doc.get("gyro_axes"):
        raise DataError.at(doc["file"], None, "--plot: the gyro channels do not change")
    return allan_plot(doc, gyro_res, key="gyro_axes", unit="rad/s")


def _temperature_lines(temp: dict) -> list[str]:
    out = ["", f"temperature column {temp['column']}:"]
    if "note" in temp:
        return [*out[:-1], f"temperature column {temp['column']}: {temp['note']}"]
    out[-1] += f" {temp['min']:.4g} to {temp['max']:.4g} (mean {temp['mean']:.4g})"
    for key, unit in (("axes", "m/s^2"), ("gyro_axes", "rad/s")):
        for a, t in temp.get(key, {}).items():
            c = t.get("corrected", {})
            label = ("a" if key == "axes" else "g") + a
            out.append(
                f"  {label}: bias slope {t['bias_slope']:+.4e} ±{t['bias_slope_err']:.1e} "
                f"{unit}/unit (r {t['correlation']:+.3f}); corrected: N "
                f"{_fmt(c.get('white_noise_density'), '.3e')} B "
                f"{'<' if c.get('bias_instability_is_bound') else ''}"
                f"{_fmt(c.get('bias_instability'), '.3e')} K {_fmt(c.get('random_walk'), '.3e')}"
            )
    return out


def run_allan(args: argparse.Namespace) -> int:
    """``--allan FILE [--json] [--plot] [--out JSON] [--kalibr YAML]``; returns the exit
    code."""
    _check_still_options(args)
    inputs = _inputs([args.allan], args.calibration)
    _check_out(args.out, inputs, bool(getattr(args, "force", False)))
    kalibr = getattr(args, "kalibr", None)
    if kalibr is not None and not kalibr.strip():
        raise UsageError("--kalibr needs a file name (got an empty one)")
    if kalibr:
        if args.out and Path(args.out).resolve() == Path(kalibr).resolve():
            raise UsageError("--kalibr and --out name the same file")
        _check_out(kalibr, inputs, bool(getattr(args, "force", False)))
    cap = _allan_capture(args)
    gyro = cap.gyro_radps
    gyro_res = None
    gyro_ok = gyro is not None and bool(np.isfinite(gyro).all())
    if gyro_ok:
        gyro_res = allan_deviation(gyro, cap.rate_hz)
    res = allan_deviation(cap.accel_mps2, cap.rate_hz) if cap.has_accel else None
    if res is None and gyro_res is None:
        raise DataError.at(cap.path, None, "no accelerometer and no gyro values")
    doc = allan_summary(cap, res, gyro_res, temperature_block(cap, gyro_ok))
    yaml_text = kalibr_yaml(doc, cap.path) if kalibr else None  # (a refusal writes nothing)
    if args.out:
        from imu_tui.io.outfile import write_atomic

        write_atomic(args.out, json.dumps(doc, indent=2) + "\n", inputs)
    if kalibr and yaml_text is not None:
        from imu_tui.io.outfile import write_atomic

        write_atomic(kalibr, yaml_text, inputs)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(_allan_table(doc, res))
        if kalibr:
            print(f"written: {kalibr}")
    if args.plot:  # with --json the plot goes to stderr, keeping stdout JSON
        from imu_tui.termplot import allan_plot  # plotext only when --plot asks

        plot = allan_plot(doc, res) if res is not None else _gyro_plot(doc, gyro_res)
        print(plot, file=sys.stderr if args.json else sys.stdout)
    return 0
