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

``imu-tui --allan FILE [--json] [--plot]``: overlapping Allan deviation of a
static capture per axis, the noise terms read off it, and the filter settings
they imply.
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
#: --calibrate and --allan hold the whole capture (time, acceleration, line numbers)
#: and the still test's windows: about BYTES_PER_SAMPLE at peak. Past MAX_SAMPLES
#: (about 1.2 GB) they stop with one line instead of exhausting memory.
BYTES_PER_SAMPLE = 250
MAX_SAMPLES = 5_000_000  # 14 h at 100 Hz, 83 min at 1 kHz
GAP_WARN_S = 1.0  # a time step longer than this (and 100 intervals) is named in a warning


@dataclass
class Capture:
    """One file read whole: time (n,) s, acceleration (n, 3) m/s^2, file lines (n,),
    and the gyro rate (n, 3) rad/s (NaN without a gyro)."""

    path: str
    t_s: np.ndarray
    accel_mps2: np.ndarray
    lines: np.ndarray
    unit: str
    rate_hz: float
    gyro_radps: np.ndarray | None = None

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


def read_capture(path: str, rate_hz: float | None, sensor: str | None) -> Capture:
    """Read a recording's time and acceleration (chunked, keeping only those)."""
    from imu_tui.io.table import open_table  # lazy: keeps `import imu_tui.calibration` light

    try:
        reader = open_table(path, rate_hz=rate_hz, sensor=sensor)
    except ValueError as exc:  # a bad --sensor spec
        raise UsageError(f"--sensor: {exc}") from None
    ts, accs, gyros, lines = [], [], [], []
    n = 0
    for chunk in reader:
        n += len(chunk.t_s)
        if n > MAX_SAMPLES:
            raise DataError.at(
                path,
                int(chunk.lines[-1]),
                f"capture too long: more than {MAX_SAMPLES} samples (held in memory, about "
                f"{BYTES_PER_SAMPLE} bytes each); split or decimate it",
            )
        _check_cells(path, chunk.accel_mps2, chunk.lines)
        ts.append(np.array(chunk.t_s))  # copies: a view would keep the whole chunk alive
        accs.append(np.array(chunk.accel_mps2))
        g = getattr(chunk, "gyro_radps", None)
        gyros.append(np.full((len(chunk.t_s), 3), np.nan) if g is None else np.array(g))
        lines.append(np.array(chunk.lines))
    for w in reader.warnings:
        _warn(w)
    if reader.meta.get("calibration") and reader.columns.get("accel") == "mps2":
        _warn(f"{path}: recorded with a calibration applied (sidecar); results are relative to it")
    if not ts:
        raise DataError.at(path, None, "no data rows")
    t = np.concatenate(ts)
    a = np.concatenate(accs)
    missing = [AXES[i] for i in range(3) if np.isnan(a[:, i]).all()]
    if missing:
        raise DataError.at(
            path, None, f"no a{missing[0]} column: --calibrate and --allan need all three axes"
        )
    rate = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    _warn_gap(path, t, np.concatenate(lines) if lines else np.zeros(0, dtype=np.int64))
    gyro = np.concatenate(gyros)
    return Capture(path, t, a, np.concatenate(lines), str(reader.columns.get("accel")), rate, gyro)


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


def _warn_gap(path: str, t: np.ndarray, lines: np.ndarray) -> None:
    """Name the longest time step when it is longer than ``GAP_WARN_S`` and 100
    intervals (a paused or spliced recording): the capture is used as one."""
    if len(t) < 3:
        return
    dt = np.diff(t)
    j = int(np.argmax(dt))
    if dt[j] > max(GAP_WARN_S, 100.0 * float(np.median(dt))):
        _warn(
            f"{path}:{int(lines[j + 1])}: time jumps {dt[j]:.6g} s (a paused or joined "
            "recording?); the samples on both sides are used as one capture"
        )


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


def _check_out(out: str | None, inputs: list[str]) -> None:
    """A refused ``--out`` (no folder, an input, a device...) fails before any work."""
    if out:
        from imu_tui.io.outfile import check_target

        check_target(out, inputs)


def run_calibrate(args: argparse.Namespace) -> int:
    """``--calibrate FILE [FILE ...] --out CAL.json``; returns the exit code."""
    _check_still_options(args)
    out = Path(args.out)
    files = list(args.calibrate)
    inputs = _inputs(files)
    _check_out(args.out, inputs)
    captures = [read_capture(f, args.rate, args.sensor) for f in files]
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
    cal = _choose_fit(args.fit, means, args.gravity, files, args)
    cal = _report_convention(args, segments, cal)
    resid = cal.residuals(means)
    samples = [_pose_samples(segments, p) for p in poses]
    try:
        held = held_out_residuals(cal.kind, samples, cal.gravity_mps2)
    except DataError:
        held = np.full(len(poses), np.nan)
    spread = np.array([np.std(np.linalg.norm(cal.apply(x), axis=1)) for x in samples])
    if np.all(np.isfinite(held)):
        cal = replace(cal, residual_rms_mps2=float(np.sqrt(np.mean(held**2))))
    gyro_fit = _fit_gyro(captures, per_capture, cal)
    if gyro_fit is not None:
        cal = cal.with_gyro(gyro_fit.gyro)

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
        print(json.dumps(doc, indent=2))
    else:
        print(cal.describe())
        print(_pose_table(segments, poses, means, cal, resid, held, spread))
        if gyro_fit is not None:
            print(gyro_fit.summary())
        elif any(_has_gyro(c) for c in captures):
            print(
                f"gyro: none (no pose where the gyro was still: every window mean rate was "
                f"more than {np.degrees(GYRO_STILL_RADPS):g} deg/s from the median)"
            )
        else:
            print("gyro: none (the captures have no gyro columns)")
        print(f"written: {out}")
    return 0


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
                "misfit_deg": m.after_deg,
            }
            for m in f.motions
        ],
        "noise_gain": f.gain if np.isfinite(f.gain) else None,
        "reason_bias_only": f.reason or None,
    }


def _pose_source(segments: list[tuple[Capture, StaticSegment]], member: int) -> str:
    cap, s = segments[member]
    return f"{Path(cap.path).name} {s.t_start_s:.1f}-{s.t_stop_s:.1f} s"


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
    cap = read_capture(args.allan, args.rate, args.sensor)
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
    still, thr = still_mask(cap.t_s, cap.accel_mps2, args.still_window, args.still_threshold)
    if not still.all():
        j = int(np.argmin(still))
        raise DataError.at(
            cap.path,
            int(cap.lines[j]),
            f"motion at t = {cap.t_s[j]:.2f} s (window std above {thr:.3g} m/s^2): "
            "Allan deviation needs a static capture",
        )
    dt = np.diff(cap.t_s)
    gaps = int(np.count_nonzero(dt > 1.5 * np.median(dt)))
    if gaps:
        _warn(f"{cap.path}: {gaps} gap(s) in time (lost samples?); treated as evenly spaced")
    return cap


def allan_summary(cap: Capture, res: AllanResult, gyro_res: AllanResult | None = None) -> dict:
    """The contract's ``--allan --json`` document; with ``gyro_res`` also ``gyro_axes``
    (``gyro_axes``) and ``gyro_units``."""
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
            "tau_white_s": list(p.tau_white_s),
            "tau_bias_instability_s": p.tau_bias_s,
            "tau_random_walk_s": None if p.tau_random_walk_s is None else list(p.tau_random_walk_s),
            "bias_instability_is_bound": p.bias_instability_is_bound,
            "datasheet": p.datasheet(),
            "filter": p.filter_settings(dt),
        }
    doc = {
        "file": cap.path,
        "samples": int(res.n_samples),
        "duration_s": cap.duration_s,
        "rate_hz": res.rate_hz,
        "axes": axes,
        "units": UNITS,
        "confidence": "68.3 % chi-squared interval, white-noise edf (NIST SP 1065 Table 5)",
    }
    if gyro_res is not None:
        doc["gyro_axes"] = gyro_axes(gyro_res)
        doc["gyro_units"] = GYRO_UNITS
    return doc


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
    """Per gyro axis: the deviations and N (angle random walk), B, K, with the datasheet
    figures in °/√h and °/h. An axis whose deviation is 0 everywhere is left out."""
    out = {}
    deg = 180.0 / math.pi
    for i, name in enumerate(AXES):
        try:
            p = identify_noise(res, i)
        except ValueError:  # a constant channel (a board without a gyro prints 0)
            continue
        out[name] = {
            **_curve(res, i, p),
            "tau_bias_instability_s": p.tau_bias_s,
            "datasheet": {
                "angle_random_walk_deg_per_sqrt_h": p.white_noise_density * deg * 60.0,
                "bias_instability_deg_per_h": p.bias_instability * deg * 3600.0,
                "rate_random_walk_deg_per_h_1_5": (
                    None if p.random_walk is None else p.random_walk * deg * 3600.0**1.5
                ),
            },
        }
    return out


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return "-" if v is None else format(v, spec)


def _allan_table(doc: dict, res: AllanResult) -> str:
    lines = [
        f"{doc['file']}: {doc['samples']} samples, {doc['duration_s']:.1f} s at "
        f"{doc['rate_hz']:.4g} Hz; overlapping Allan deviation (m/s^2), "
        "68.3 % bounds in the JSON",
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
        lines.append("  (K '-': no +1/2 slope within the capture; record longer to see it)")
    if any(doc["axes"][a]["bias_instability_is_bound"] for a in AXES):
        lines.append("  (B '<': still falling at the longest tau, an upper bound; record longer)")
    return "\n".join(lines)


def run_allan(args: argparse.Namespace) -> int:
    """``--allan FILE [--json] [--plot]``; returns the exit code."""
    _check_still_options(args)
    inputs = _inputs([args.allan], args.calibration)
    _check_out(args.out, inputs)
    cap = _allan_capture(args)
    res = allan_deviation(cap.accel_mps2, cap.rate_hz)
    gyro = cap.gyro_radps
    gyro_res = None
    if gyro is not None and np.isfinite(gyro).all():
        gyro_res = allan_deviation(gyro, cap.rate_hz)
    doc = allan_summary(cap, res, gyro_res)
    if args.out:
        from imu_tui.io.outfile import write_atomic

        write_atomic(args.out, json.dumps(doc, indent=2) + "\n", inputs)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(_allan_table(doc, res))
    if args.plot:  # with --json the plot goes to stderr, keeping stdout JSON
        from imu_tui.termplot import allan_plot  # plotext only when --plot asks

        print(allan_plot(doc, res), file=sys.stderr if args.json else sys.stdout)
    return 0
