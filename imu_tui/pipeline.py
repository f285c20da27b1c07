"""One pipeline from samples to velocity estimates, shared by the TUI and ``--batch``.

Steps, per chunk of samples (a ``TableChunk`` from a file or a ``SampleBatch``
from a serial source; both carry ``t_s`` (n,) and ``accel_mps2`` (n, 3))::

    a_si          = the chunk's accel_mps2 (the reader / source applied the sensor profile)
    a_cal         = calibration.apply(a_si)                    (when --calibration is given)
    ω_cal         = calibration.apply_gyro(ω_si)               (its gyro block, format 2)
    a             = a_cal - s g e_up                           (gravity off the vertical axis)
    a_err         = a + bias                                   (--model-error bias=..., m/s^2)
    Δt[k]         = t[k] - t[k-1],   Δt[0] = 0 for the integral (t[1] - t[0] for the filters)
    v_meas[k]     = v_meas[k-1] + ½ (a_err[k-1] + a_err[k]) Δt[k],   v_meas[0] = 0
    estimates     = FilterBank.process(Δt, v_meas)             (the chosen filters)

Measured velocity is the trapezoidal running integral of acceleration per
axis, starting at 0 m/s at the first sample (the recording starts from rest
or from the reference the user cares about). The integrator's first Δt is 0;
the filters need Δt > 0, so their first step predicts over the first sample
interval ``t[1] − t[0]`` from the prior (x0 = 0, P0 = --p0) and then updates
with v_meas[0] = 0.

The vertical axis: over the first ``gravity_window_s`` seconds (1 s) of the
stream, the mean of each acceleration axis present is taken; the axis with
the largest |mean| is vertical when that |mean| is within 20 % of the gravity
magnitude (``--gravity``, default 9.80665 m/s^2); ``sign(mean) * gravity`` is
then subtracted from it (only the magnitude, never the measured mean, so an
accelerometer bias stays in the data as it would on a real run). When no axis
qualifies (a board already gravity-compensated, or one moving hard at the
start) nothing is subtracted and a warning says so. To make the choice
independent of how the stream is cut into chunks, the pipeline holds back
its output until it has seen one second of data (``flush()`` releases a
shorter stream at its end).

Every step carries its state across chunks, so ``process(c1); process(c2)``
gives exactly the numbers of ``process(concat(c1, c2))``; memory does not grow
with the length of the stream.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.profiles import STANDARD_GRAVITY

if TYPE_CHECKING:  # the estimation core is imported when a pipeline is built
    from imu_tui.estimation import FilterConfig, ModelSpec

AXES = ("x", "y", "z")
GRAVITY_WINDOW_S = 1.0  # s of data used to find the vertical axis
TURN_WARN_DEG = 5.0  # a sensor-frame model warns past this rotation from the start, °
GAP_S = 1.0  # a sample interval longer than this is a gap (the turn monitor skips it), s
GRAVITY_TOLERANCE = 0.2  # |mean| must be within 20 % of g to call an axis vertical


def parse_axes(text: str) -> tuple[str, ...]:
    """``"x,y"`` -> ``("x", "y")``; UsageError naming ``--axes`` on anything else."""
    axes = tuple(a.strip().lower() for a in text.split(",") if a.strip())
    bad = [a for a in axes if a not in AXES]
    if not axes or bad:
        raise UsageError(f"--axes: expected a comma-separated subset of x,y,z, got {text!r}")
    if len(set(axes)) != len(axes):
        raise UsageError(f"--axes: an axis is repeated in {text!r}")
    return axes


def _positive(name: str, value: float) -> float:
    if not (np.isfinite(value) and value > 0):
        raise UsageError(f"{name} must be a finite number > 0, got {value}")
    return float(value)


def _variances(name: str, value: float | tuple[float, ...]) -> float | tuple[float, ...]:
    """``--q``/``--r``/``--p0``: each value finite and > 0 (one, or one per axis)."""
    if isinstance(value, tuple):
        return tuple(_positive(name, v) for v in value)
    return _positive(name, value)


#: a chunk without any acceleration value (a gyro-only board's recording)
NO_ACCEL = (
    "no accelerometer data: every acceleration cell is empty or nan "
    "(a gyro-only recording? --allan characterises its gyro)"
)


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the pipeline needs, fixed for a run.

    Attributes:
        axes: the axes to filter, e.g. ``("x", "y")``.
        model: the estimation model (``ModelSpec``; ``n_axes == len(axes)``).
        filters: the filters to run side by side (``FilterConfig`` each).
        calibration: a ``Calibration`` applied to the SI acceleration, or None.
        gravity_mps2: gravity magnitude subtracted on the vertical axis, m/s^2.
        gravity_window_s: seconds at the start used to find the vertical axis.
        stillness: ``StillnessConfig`` of the zero-velocity detector (``zupt`` only).
        notes: lines for the summary about how the run was set up (``zupt``: noise source).
        nav: ``navigation.NavConfig`` of the strapdown model (``ins`` only), else None.
        stance: ``"still"`` (the bench stillness detector) or ``"shoe"`` for ``zupt``.
        shoe: ``ShoeConfig`` when SHOE detects the stops of ``zupt``.
    """

    axes: tuple[str, ...]
    model: ModelSpec
    filters: tuple[FilterConfig, ...]
    calibration: Any = None
    gravity_mps2: float = STANDARD_GRAVITY
    gravity_window_s: float = GRAVITY_WINDOW_S
    stillness: Any = None
    notes: tuple[str, ...] = ()
    nav: Any = None
    stance: str = "still"
    shoe: Any = None

    @property
    def labels(self) -> tuple[str, ...]:
        """The filters' labels (``"kf"``, ``"afkf1"``, ...), in order."""
        return tuple(f.label for f in self.filters)

    @property
    def bias_mps2(self) -> float:
        """Unmodelled acceleration bias added to the data (the model error), m/s^2."""
        return float(getattr(self.model.error, "bias_mps2", 0.0))

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> PipelineConfig:
        """Build from the parsed command line; a bad option raises UsageError naming it,
        an unusable calibration file raises DataError naming the file."""
        from imu_tui.estimation import FilterConfig, ModelError, ModelSpec

        filters = _parse_filters(args, FilterConfig)
        gravity = _positive("--gravity", args.gravity)
        calibration = None
        gravity_note: tuple[str, ...] = ()
        if getattr(args, "calibration", None):
            calibration = load_calibration(args.calibration)
            gravity, gravity_note = _calibration_gravity(args, gravity, calibration)
        if args.model == "ins":
            cfg = cls._ins(args, filters, gravity, calibration)
            return dataclasses.replace(cfg, notes=(*gravity_note, *cfg.notes))
        axes = parse_axes(args.axes)
        try:
            error = ModelError.parse(args.model_error) if args.model_error else ModelError()
        except ValueError as exc:
            raise UsageError(f"--model-error: {exc}") from None
        q = _variances("--q", args.q)
        r = _variances("--r", args.r)
        p0 = _variances("--p0", args.p0)
        qa, qb, stillness, notes = None, None, None, ()
        stance, shoe = "still", None
        if args.model == "zupt":
            qa, qb, stillness, notes = _zupt_options(args, axes, gravity)
            stance = getattr(args, "stance", None) or "still"
            shoe = _shoe_options(args, gravity) if stance == "shoe" else None
        _check_shoe_options(args, stance)
        notes = (*gravity_note, *notes)
        try:
            p0_bias = getattr(args, "p0_bias", None)
            if p0_bias is not None:
                p0_bias = _positive("--p0-bias", p0_bias)
            model = ModelSpec(
                name=args.model, n_axes=len(axes), q=q, r=r, p0=p0, error=error, qa=qa, qb=qb,
                p0_bias=p0_bias,
            )  # fmt: skip
        except ValueError as exc:
            raise UsageError(f"--model {args.model}: {exc}") from None
        return cls(
            axes=axes,
            model=model,
            filters=filters,
            calibration=calibration,
            gravity_mps2=gravity,
            stillness=stillness,
            notes=notes,
            stance=stance,
            shoe=shoe,
        )

    @classmethod
    def _ins(
        cls, args: argparse.Namespace, filters: tuple[Any, ...], gravity: float, calibration: Any
    ) -> PipelineConfig:
        """``--model ins``: the nav-frame axes x, y, z, the strapdown filter's settings."""
        from imu_tui.estimation import ModelSpec
        from imu_tui.navigation import NavConfig

        if parse_axes(args.axes) not in (("x", "y"), ("x", "y", "z")):
            raise UsageError("--axes: --model ins estimates the nav-frame x, y and z together")
        if args.model_error:
            raise UsageError("--model-error applies to the velocity, joint and zupt models")
        r = _variances("--r", args.r)
        if isinstance(r, tuple):
            raise UsageError("--r: --model ins takes one zero-velocity variance")
        ins, notes = _ins_options(args, gravity, r)
        stance = getattr(args, "stance", None) or "shoe"
        _check_shoe_options(args, stance)
        stillness = None
        if stance == "still":
            _, _, stillness, _ = _zupt_options(args, AXES, gravity)
        nav = NavConfig(
            ins=ins,
            stance=stance,
            shoe=_shoe_options(args, gravity) if stance == "shoe" else None,
            stillness=stillness,
            gyro_range_radps=_gyro_range(getattr(args, "sensor", None)),
        )
        return cls(
            axes=AXES,
            model=ModelSpec(name="ins", n_axes=3, r=r),
            filters=filters,
            calibration=calibration,
            gravity_mps2=gravity,
            notes=notes,
            nav=nav,
            stance=stance,
        )


def _calibration_gravity(
    args: argparse.Namespace, gravity: float, calibration: Any
) -> tuple[float, tuple[str, ...]]:
    """The gravity to remove with a calibration file: its own ``gravity_mps2`` (its
    matrix scales |a| to it) unless ``--gravity`` was given; then a note when the two
    differ. Returns (gravity m/s^2, notes)."""
    from imu_tui.units import DefaultFloat

    cal_g = float(calibration.gravity_mps2)
    if isinstance(args.gravity, DefaultFloat):
        return cal_g, ()
    if abs(gravity - cal_g) > 1e-9 * cal_g:
        return gravity, (
            f"--gravity {gravity:g} m/s^2 differs from the calibration's {cal_g:g} m/s^2 "
            f"(its matrix scales |a| to {cal_g:g}): {gravity:g} is removed",
        )
    return gravity, ()


def _parse_filters(args: argparse.Namespace, FilterConfig: Any) -> tuple[Any, ...]:
    """Check each estimation option alone (so the error names it), then build the list."""
    try:
        FilterConfig.parse_list(args.filter)
    except ValueError as exc:
        raise UsageError(f"--filter: {exc}") from None
    checks = (
        ("--fading", {"policy": "ffkf", "fading": args.fading}),
        ("--lambda-max", {"policy": "afkf1", "lambda_max": args.lambda_max}),
        ("--c0", {"policy": "afkf1", "c0": args.c0}),
        ("--warmup", {"policy": "afkf1", "warmup": args.warmup}),
        ("--beta", {"policy": "afkf1", "beta": args.beta}),
    )
    for option, kwargs in checks:
        try:
            FilterConfig(**kwargs)
        except (ValueError, TypeError) as exc:
            raise UsageError(f"{option}: {exc}") from None
    try:
        return tuple(
            FilterConfig.parse_list(
                args.filter,
                fading=args.fading,
                lambda_max=args.lambda_max,
                c0=args.c0,
                warmup=args.warmup,
                beta=args.beta,
            )
        )
    except ValueError as exc:
        raise UsageError(f"--filter: {exc}") from None


def _complete_rows(fn: Any, x: np.ndarray) -> np.ndarray:
    """``fn`` (a 3-axis calibration) on the rows of x (n, 3) that have all three axes;
    the others stay NaN."""
    bad = np.isnan(x).any(axis=1)
    if not bad.any():
        return np.asarray(fn(x), dtype=float)
    out = np.full(x.shape, np.nan)
    out[~bad] = np.asarray(fn(x[~bad]), dtype=float)
    return out


def load_calibration(path: str) -> Any:
    """``Calibration.load(path)``; anything wrong with the file becomes a DataError
    naming it (exit 1)."""
    from imu_tui.calibration import Calibration

    try:
        return Calibration.load(path)
    except DataError:
        raise
    except FileNotFoundError:
        raise DataError.at(path, None, "calibration file not found") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError.at(path, None, f"not a usable calibration: {exc}") from None


@dataclass
class EstimateChunk:
    """The pipeline's output for one chunk (n rows; n may be 0 while it holds back).

    Attributes:
        t_s: (n,) sample times, s.
        dt_s: (n,) the Δt the filters used, s (the first sample of the stream: t[1] − t[0]).
        a_mps2: (n, n_axes) acceleration after calibration, gravity and model-error bias.
        v_meas: (n, n_axes) measured velocity (running integral of a_mps2), m/s.
        filters: ``FilterOutput`` per filter label (x, lam, gain, nis, bias).
        v_true: (n, n_axes) true velocity from truth columns, m/s, or None.
        still: (n,) bool stillness mask (zupt model), or None.
    """

    t_s: np.ndarray
    dt_s: np.ndarray
    a_mps2: np.ndarray
    v_meas: np.ndarray
    filters: dict[str, Any]
    v_true: np.ndarray | None = None
    still: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass
class _Held:
    """Samples held back until the vertical axis is decided."""

    t_s: list[np.ndarray] = field(default_factory=list)
    accel: list[np.ndarray] = field(default_factory=list)
    v_true: list[np.ndarray | None] = field(default_factory=list)
    gyro: list[np.ndarray | None] = field(default_factory=list)

    def span_s(self) -> float:
        if not self.t_s:
            return 0.0
        return float(self.t_s[-1][-1] - self.t_s[0][0]) if len(self.t_s[-1]) else 0.0

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        t = np.concatenate(self.t_s)
        a = np.concatenate(self.accel)
        vt = None if any(v is None for v in self.v_true) else np.concatenate(self.v_true)
        g = None if any(w is None for w in self.gyro) else np.concatenate(self.gyro)
        self.t_s, self.accel, self.v_true, self.gyro = [], [], [], []
        return t, a, vt, g


def _scatter(out: Any, ok: np.ndarray, n: int) -> Any:
    """An ``InsOutput`` of the rows ``ok`` spread to n rows, NaN elsewhere (None: all NaN)."""
    from dataclasses import fields

    from imu_tui.estimation.ins import InsOutput

    values = {}
    for f in fields(InsOutput):
        width = 4 if f.name == "q" else 3
        full = np.full((n, width), np.nan)
        if out is not None:
            full[ok] = getattr(out, f.name)
        values[f.name] = full
    return InsOutput(**values)


class TurnMonitor:
    """Whether the board turned, for the sensor-frame models (velocity, joint, zupt).

    The gyro's rate less its mean over the first second (the rest the vertical axis
    is taken from) turns the attitude from the start (``strapdown.rotation_angles``);
    past ``TURN_WARN_DEG`` the summary warns: a turn moves gravity between the axes.
    """

    def __init__(self) -> None:
        self._bias: np.ndarray | None = None
        self._q = np.array([1.0, 0.0, 0.0, 0.0])  # the attitude from the start
        self.max_deg = 0.0
        self.at_s: float | None = None
        self._t0: float | None = None

    def start(self, gyro_first_s: np.ndarray) -> None:
        """The rate at the start (n, 3) rad/s (NaN: no gyro)."""
        if gyro_first_s.shape[0] and not np.isnan(gyro_first_s).all():
            self._bias = np.nan_to_num(np.nanmean(gyro_first_s, axis=0))

    def update(self, t: np.ndarray, dt: np.ndarray, gyro: np.ndarray) -> None:
        if self._bias is None or np.isnan(gyro).all() or not t.shape[0]:
            return
        from imu_tui.estimation import strapdown
        from imu_tui.jit import compiled

        if self._t0 is None:
            self._t0 = float(t[0])
        angle = np.empty(t.shape[0])
        loop = compiled(strapdown.rotation_angles, strapdown.PER_SAMPLE)
        if loop is strapdown.rotation_angles:  # uncompiled: N Python steps cost ~10 µs each
            loop = strapdown.rotation_angles_scan
        step = np.where(dt > GAP_S, 0.0, dt)  # no rotation across a gap in the data
        loop(np.ascontiguousarray(step, dtype=np.float64), np.nan_to_num(gyro), self._bias,
             self._q, angle)  # fmt: skip
        k = int(np.argmax(angle))
        if np.degrees(angle[k]) > self.max_deg:
            self.max_deg = float(np.degrees(angle[k]))
            self.at_s = float(t[k]) - self._t0

    def warnings(self) -> list[str]:
        if self.max_deg <= TURN_WARN_DEG:
            return []
        return [
            f"the gyro shows the board turned by up to {self.max_deg:.0f}° from its start "
            f"(t = {self.at_s:.1f} s): this model works in the sensor frame, where a turn "
            "moves gravity between the axes; use --model ins"
        ]


class _ShoeStillness:
    """SHOE (``estimation.shoe``) as the zupt model's stop detector: the interface of
    ``StillnessDetector`` (``process(t, a, gyro)``, ``reset``, ``warnings``)."""

    def __init__(self, config: Any) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        self._det: Any = None
        self._still = 0
        self._n = 0
        self.periods = 0  # still periods seen
        self._was_still = False

    def process(self, t: np.ndarray, a: np.ndarray, gyro: np.ndarray | None) -> np.ndarray:
        from imu_tui.estimation.shoe import ShoeDetector

        if self._det is None:
            rate = 1.0 / float(np.median(np.diff(t))) if t.shape[0] > 1 else 100.0
            self._det = ShoeDetector(rate, self.config)
        w = None if gyro is None or np.isnan(gyro).all() else np.nan_to_num(gyro)
        still, _ = self._det.process(a, w)
        starts = np.diff(np.concatenate([[self._was_still], still]).astype(np.int8)) == 1
        self.periods += int(np.count_nonzero(starts))
        if still.shape[0]:
            self._was_still = bool(still[-1])
        self._still += int(np.count_nonzero(still))
        self._n += still.shape[0]
        return still

    @property
    def fraction(self) -> float:
        """Fraction of the samples so far marked still."""
        return self._still / self._n if self._n else 0.0

    def warnings(self) -> list[str]:
        if self._n and self._still == 0:
            return ["no stance found (--stance shoe): zero-velocity updates never apply"]
        return []


def find_vertical_axis(
    accel_mps2: np.ndarray, gravity_mps2: float, tolerance: float = GRAVITY_TOLERANCE
) -> tuple[int, float] | None:
    """The vertical axis of a stretch of acceleration samples.

    Args:
        accel_mps2: (n, 3) specific force, m/s^2; a missing axis is all NaN.
        gravity_mps2: gravity magnitude, m/s^2.
        tolerance: relative band around g that the axis's |mean| must fall in.

    Returns:
        ``(axis index, sign)`` with sign = +1.0 when the axis points up (reads +g),
        or None when no axis reads about ±g.
    """
    if accel_mps2.shape[0] == 0:
        return None
    present = ~np.all(np.isnan(accel_mps2), axis=0)
    if not present.any():
        return None
    mean = np.full(3, 0.0)
    mean[present] = np.nanmean(accel_mps2[:, present], axis=0)
    best = int(np.argmax(np.abs(mean)))
    if abs(abs(mean[best]) - gravity_mps2) <= tolerance * gravity_mps2:
        return best, float(np.sign(mean[best]))
    return None


class VelocityIntegrator:
    """Measured velocity: the trapezoidal running integral of acceleration, per axis.

    ``Δt[k] = t[k] − t[k−1]`` (``Δt[0] = 0`` for the stream's first sample) and
    ``v[k] = v[k−1] + ½ (a[k−1] + a[k]) Δt[k]`` with ``v[0] = 0``. State (the last
    time, acceleration and velocity) carries over between calls, and the sum runs in
    the same order however the stream is cut, so chunked and whole give equal bits.
    """

    def __init__(self, n_axes: int) -> None:
        self.n_axes = n_axes
        self.reset()

    def reset(self) -> None:
        """Back to the start: the next sample is the first (v = 0 there)."""
        self._t_prev: float | None = None  # time of the last sample, s
        self._a_prev = np.zeros(self.n_axes)  # its acceleration, m/s^2
        self._v = np.zeros(self.n_axes)  # measured velocity there, m/s

    @property
    def at_start(self) -> bool:
        """True until the first sample has been integrated."""
        return self._t_prev is None

    def step(self, t_s: np.ndarray, a_mps2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integrate one chunk.

        Args:
            t_s: (n,) strictly increasing sample times, s.
            a_mps2: (n, n_axes) acceleration, m/s^2.

        Returns:
            ``(dt_s (n,), v_mps (n, n_axes))``.
        """
        n = t_s.shape[0]
        dt = np.empty(n)
        v = np.empty((n, self.n_axes))
        if n == 0:
            return dt, v
        dt[0] = 0.0 if self._t_prev is None else t_s[0] - self._t_prev
        dt[1:] = np.diff(t_s)
        a_prev = np.vstack([self._a_prev[None, :], a_mps2[:-1]])
        if self._t_prev is None:
            a_prev[0] = a_mps2[0]
        missing = np.isnan(a_mps2)
        if missing.any():  # a row without this axis: the velocity holds across it
            a_prev = _fill_forward(a_prev)  # a[k−1] = the last sample that had it
            missing = missing | np.isnan(a_prev)
        incr = 0.5 * (a_prev + a_mps2) * dt[:, None]  # ½ (a[k−1] + a[k]) Δt[k], m/s
        if missing.any():
            incr = np.where(missing, 0.0, incr)
        # the carried velocity goes first, so the sum runs in stream order
        v = np.cumsum(np.vstack([self._v[None, :], incr]), axis=0)[1:]
        self._t_prev = float(t_s[-1])
        last = _fill_forward(np.vstack([self._a_prev[None, :], a_mps2]))[-1]
        self._a_prev = np.where(np.isnan(last), self._a_prev, last)
        self._v = v[-1].copy()
        return dt, v


def _fill_forward(a: np.ndarray) -> np.ndarray:
    """(n, k) with each NaN replaced by the last non-NaN value above it in its column
    (NaN where there is none)."""
    ok = ~np.isnan(a)
    if ok.all():
        return a
    idx = np.where(ok, np.arange(a.shape[0])[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    out = a[idx, np.arange(a.shape[1])[None, :]]
    seen = np.maximum.accumulate(ok, axis=0)
    return np.where(seen, out, np.nan)


class Pipeline:
    """Samples -> measured velocity -> the filter bank; streaming (see the module doc)."""

    def __init__(self, config: PipelineConfig, record: bool | str = False) -> None:
        """``record``: the filters also record what a smoother needs per sample: the
        linear models x⁻, P⁻ and P (``estimation.smoother.SmoothedRun``); ``ins`` an
        ``InsBank.record`` mode (``estimation.ins_smoother.InsSmoothedRun``; True: all)."""
        from imu_tui.estimation import FilterBank

        self.config = config
        self.bank: Any = None  # the linear models' filters (every model but ins)
        if config.nav is None:
            self.bank = FilterBank(config.model, config.filters)
            self.bank.record = record
        self._cols = np.array([AXES.index(a) for a in config.axes])
        self._warnings: list[str] = []
        self.detector: Any = None  # the stillness detector (zupt only)
        self.navigator: Any = None  # the strapdown run (ins only)
        if config.nav is not None:
            from imu_tui.estimation.ins import RECORD_ALL, RECORD_NONE
            from imu_tui.navigation import Navigator

            self.navigator = Navigator(config.nav, config.filters)
            if isinstance(record, str):
                self.navigator.bank.record = record
            else:
                self.navigator.bank.record = RECORD_ALL if record else RECORD_NONE
        elif config.model.name == "zupt" and config.stance == "shoe":
            self.detector = _ShoeStillness(config.shoe)
        elif config.model.name == "zupt":
            from imu_tui.estimation.stillness import StillnessDetector

            self.detector = StillnessDetector(config.stillness)
        self.reset()

    @property
    def warnings(self) -> list[str]:
        """Warnings so far (gravity, stillness, turns); the summary prints them."""
        extra = self.detector.warnings() if self.detector is not None else []
        if self._gap_rows:
            extra = [*extra, f"{self._gap_rows} samples without all of f and ω: left out of "
                     "the navigation (the next step spans their interval)"]  # fmt: skip
        return self._warnings + extra + self._turn.warnings()

    # -- state -----------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything: filters, integrator, vertical axis (TUI "reset")."""
        if self.bank is not None:
            self.bank.reset()
        if self.navigator is not None:
            self.navigator.reset()
        if self.detector is not None:
            self.detector.reset()
        self.integrator = VelocityIntegrator(len(self.config.axes))
        self._held = _Held()
        self._decided = False
        self.vertical: tuple[int, float] | None = None  # (axis index, sign) once decided
        self._gravity = np.zeros(3)  # subtracted from every sample, m/s^2
        self._t_first: float | None = None  # the stream's first time (ins), s
        self._nav_held: tuple | None = None  # ins: a first chunk of one sample
        self._gap_rows = 0  # ins: rows without f or ω, left out of the navigation
        self._seen: dict[str, np.ndarray] = {}  # quantity -> axes that had a value so far
        self._turn = TurnMonitor()  # sensor-frame models: did the board turn?

    def _never_seen(self, name: str, values: np.ndarray) -> np.ndarray:
        """The axes of ``values`` (n, 3) that have had no value in this chunk nor in any
        before (bool (3,)). An axis absent from a file is an error at its first chunk;
        once an axis has been seen, a later stretch without it (cut lines, a board
        that lost it for a while) only predicts there."""
        seen = self._seen.setdefault(name, np.zeros(values.shape[1], dtype=bool))
        seen |= ~np.isnan(values).all(axis=0)
        return ~seen

    @property
    def vertical_axis(self) -> str | None:
        """``"+z"``, ``"-x"``, ... once decided; None when no axis read ±g."""
        if self.vertical is None:
            return None
        axis, sign = self.vertical
        return ("+" if sign > 0 else "-") + AXES[axis]

    # -- processing --------------------------------------------------------------
    def process(self, chunk: Any) -> EstimateChunk:
        """Run one chunk through the pipeline (see the module doc for the steps).

        Args:
            chunk: has ``t_s`` (n,) s and ``accel_mps2`` (n, 3) m/s^2 (NaN for a
                missing axis); optional ``vel_true_mps`` (n, 3) and ``gyro_radps`` (n, 3).

        Returns:
            The estimates for the samples released by this call (fewer than n rows
            while the first second is held back, more when it is released).
        """
        t = np.asarray(chunk.t_s, dtype=float)
        a = np.asarray(chunk.accel_mps2, dtype=float)
        if self.config.calibration is not None and len(t):
            a = self._calibrate(a)
        v_true = getattr(chunk, "vel_true_mps", None)
        gyro = getattr(chunk, "gyro_radps", None)
        if gyro is not None and len(t) and getattr(self.config.calibration, "gyro", None):
            gyro = self._calibrate_gyro(np.asarray(gyro, dtype=float))
        if self.navigator is not None:
            return self._navigate(t, a, v_true, gyro)
        if self._decided:
            return self._run(t, a, v_true, gyro)
        self._held.t_s.append(t)
        self._held.accel.append(a)
        self._held.v_true.append(None if v_true is None else np.asarray(v_true, dtype=float))
        self._held.gyro.append(None if gyro is None else np.asarray(gyro, dtype=float))
        if self._held.span_s() < self.config.gravity_window_s:
            return self._empty()
        return self._release()

    def flush(self) -> EstimateChunk:
        """Release what is held back (a stream shorter than the gravity window); with
        ``ins``, add the end-of-stream warnings (a DataError when nothing could be
        aligned)."""
        if self.navigator is not None:
            self._warnings += self.navigator.finish(self._t_first)
            return self._empty()
        if self._decided or not self._held.t_s:
            return self._empty()
        return self._release()

    def _navigate(
        self, t: np.ndarray, a: np.ndarray, v_true: np.ndarray | None, gyro: np.ndarray | None
    ) -> EstimateChunk:
        """``ins``: the strapdown run over the calibrated specific force and the gyro.

        A row missing an axis of f or ω is left out of the navigation (the next step
        spans its interval) and has NaN estimates. A first chunk of one sample is held
        until the next (the first step needs two times).
        """
        w = None if gyro is None else np.asarray(gyro, dtype=float)
        if w is None or (w.size and np.isnan(w).all()):
            raise DataError(
                "--model ins needs the gyro: the file has no gyro columns "
                "(gx_radps, gy_radps, gz_radps, or gx_raw... with --sensor)"
            )
        vt = None if v_true is None else np.asarray(v_true, dtype=float)
        if self._nav_held is not None:  # the held first sample goes first
            ht, ha, hw, hv = self._nav_held
            self._nav_held = None
            t, a, w = np.concatenate([ht, t]), np.vstack([ha, a]), np.vstack([hw, w])
            vt = None if vt is None or hv is None else np.vstack([hv, vt])
        n = t.shape[0]
        if n == 0:
            return self._empty()
        if self._t_first is None:
            if n < 2:
                self._nav_held = (t, a, w, vt)
                return self._empty()
            self._t_first = float(t[0])
        for name, values in (("acceleration", a), ("gyro rate", w)):
            gone = self._never_seen(name, values)
            if name == "acceleration" and gone.all():
                raise DataError(NO_ACCEL)
            if gone.any():
                missing = ",".join(AXES[i] for i in np.flatnonzero(gone))
                raise DataError(f"--model ins needs x, y and z {name}; missing: {missing}")
        ok = ~(np.isnan(a).any(axis=1) | np.isnan(w).any(axis=1))
        if ok.all():
            dt, still, outputs = self.navigator.process(t, a, w)
            v_free = self.navigator.bank.v_free
        else:  # navigate the complete rows; the others get NaN
            self._gap_rows += int(np.count_nonzero(~ok))
            dt = np.full(n, np.nan)
            still = np.zeros(n, dtype=bool)
            v_free = np.full((n, 3), np.nan)
            outputs = {}
            if ok.any():
                dt[ok], still[ok], part = self.navigator.process(t[ok], a[ok], w[ok])
                v_free[ok] = self.navigator.bank.v_free
                outputs = {f: _scatter(out, ok, n) for f, out in part.items()}
            else:
                outputs = {f: _scatter(None, ok, n) for f in self.config.labels}
        return EstimateChunk(
            t_s=t, dt_s=dt, a_mps2=a, v_meas=v_free, filters=outputs, v_true=vt, still=still
        )

    def _calibrate(self, a: np.ndarray) -> np.ndarray:
        """The calibration applied to the complete rows (x, y, z); a row missing an
        axis stays NaN (the matrix mixes the axes). An axis never seen (``_never_seen``)
        is an error."""
        gone = self._never_seen("acceleration", a)
        if gone.any():
            missing = ",".join(AXES[i] for i in np.flatnonzero(gone))
            raise DataError(f"--calibration needs x, y and z acceleration; missing: {missing}")
        return _complete_rows(self.config.calibration.apply, a)

    def _calibrate_gyro(self, w: np.ndarray) -> np.ndarray:
        """The calibration's gyro block, ``ω = M_g (ω_raw − b_g)``, on the complete rows;
        a row missing an axis stays NaN (the matrix mixes the axes)."""
        return _complete_rows(self.config.calibration.apply_gyro, w)

    def _release(self) -> EstimateChunk:
        t, a, v_true, gyro = self._held.take()
        window = t < t[0] + self.config.gravity_window_s
        self.vertical = find_vertical_axis(a[window], self.config.gravity_mps2)
        if self.vertical is None:
            self._warnings.append(
                f"no axis reads about ±{self.config.gravity_mps2:g} m/s^2 over the first "
                f"{self.config.gravity_window_s:g} s: gravity not removed"
            )
        else:
            axis, sign = self.vertical
            self._gravity[axis] = sign * self.config.gravity_mps2
        self._decided = True
        if gyro is not None:
            self._turn.start(gyro[window])
        return self._run(t, a, v_true, gyro)

    def _run(
        self,
        t: np.ndarray,
        a_full: np.ndarray,
        v_true: np.ndarray | None,
        gyro: np.ndarray | None,
    ) -> EstimateChunk:
        n = t.shape[0]
        if n == 0:
            return self._empty()
        a = a_full[:, self._cols] - self._gravity[self._cols] + self.config.bias_mps2
        gone = self._never_seen("acceleration", a_full)
        if gone.all():  # e.g. a gyro-only board's recording
            raise DataError(NO_ACCEL)
        gone = gone[self._cols]
        if gone.any():
            missing = [ax for ax, bad in zip(self.config.axes, gone, strict=True) if bad]
            raise DataError(f"no acceleration for axis {','.join(missing)} (see --axes)")
        first = self.integrator.at_start
        dt, v = self.integrator.step(t, a)
        if first:
            # the filters need Δt > 0: their first prediction spans the first interval
            if n < 2:
                raise DataError("a single sample: at least two are needed to take time steps")
            dt = dt.copy()
            dt[0] = dt[1]
        if gyro is not None:
            self._turn.update(t, dt, np.asarray(gyro, dtype=float))
        still = self._stillness(t, a_full, gyro)
        zupt = self.config.model.name == "zupt"
        gap = np.isnan(a)  # a sample missing an axis: that step only predicts
        if zupt:  # the acceleration is the input (0 where missing), y = 0 while still
            y = np.where(gap, np.nan, 0.0) if gap.any() else np.zeros_like(v)
            u = np.where(gap, 0.0, a) if gap.any() else a
        else:
            y = np.where(gap, np.nan, v) if gap.any() else v
            u = None
        outputs = self.bank.process(dt, y, u=u, has_meas=still)
        vt = None if v_true is None else np.asarray(v_true, dtype=float)[:, self._cols]
        return EstimateChunk(
            t_s=t, dt_s=dt, a_mps2=a, v_meas=v, filters=outputs, v_true=vt, still=still
        )

    def _stillness(
        self, t: np.ndarray, a: np.ndarray, gyro: np.ndarray | None
    ) -> np.ndarray | None:
        """Stillness mask (n,) for the zero-velocity model; None for the other models.

        ``a`` is the calibrated specific force (n, 3), gravity *not* removed.
        """
        if self.detector is None:
            return None
        return self.detector.process(t, a, gyro)

    def _empty(self) -> EstimateChunk:
        k = len(self.config.axes)
        return EstimateChunk(
            t_s=np.empty(0),
            dt_s=np.empty(0),
            a_mps2=np.empty((0, k)),
            v_meas=np.empty((0, k)),
            filters={},
            v_true=None,
            still=None,
        )


def _zupt_options(
    args: Any, axes: tuple[str, ...], gravity_mps2: float
) -> tuple[float | None, float | None, Any, tuple[str, ...]]:
    """(qa, qb, StillnessConfig, notes) from the command line (``--model zupt``).

    ``--noise-from ALLAN.json`` gives qa, qb (``noise_from_allan``); ``--qa`` /
    ``--qb`` given directly win over it; unset ones stay None (the defaults). A
    bad option raises ``UsageError`` naming it; an unusable Allan file a
    ``DataError`` naming the file.
    """
    from imu_tui.estimation.stillness import StillnessConfig
    from imu_tui.estimation.zupt import DEFAULT_QA, DEFAULT_QB

    qa = qb = None
    notes: list[str] = []
    source = getattr(args, "noise_from", None)
    allan = _allan_noise(args, axes)
    if allan is not None:
        qa, qb, extra = allan
        notes += extra
    for key in ("qa", "qb"):
        value = getattr(args, key, None)
        if value is None:
            continue
        if not (math.isfinite(value) and value >= 0):
            raise UsageError(f"--{key} must be a finite number >= 0, got {value}")
        if key == "qa":
            qa = float(value)
        else:
            qb = float(value)
    qa_used = DEFAULT_QA if qa is None else qa
    qb_used = DEFAULT_QB if qb is None else qb
    origin = f"from {Path(source).name}" if source else "given"
    if qa is None and qb is None:
        origin = "defaults"
    notes.append(
        f"zupt noise ({origin}): qa = {qa_used:.3g} (m/s^2)^2/Hz, qb = {qb_used:.3g} (m/s^3)^2/Hz"
    )
    options = {
        "window_s": ("--zupt-window", "zupt_window"),
        "accel_std_mps2": ("--zupt-std", "zupt_std"),
        "gravity_tol_mps2": ("--zupt-gtol", "zupt_gtol"),
        "accel_tol_mps2": ("--zupt-atol", "zupt_atol"),
        "gyro_radps": ("--zupt-gyro", "zupt_gyro"),
        "hold_s": ("--zupt-hold", "zupt_hold"),
    }
    values: dict[str, float] = {"gravity_mps2": gravity_mps2}
    for key, (flag, attr) in options.items():
        value = getattr(args, attr, None)
        if value is None:
            continue
        try:
            StillnessConfig(**{key: value})
        except ValueError:
            rule = ">= 0" if key == "hold_s" else "> 0"
            raise UsageError(f"{flag} must be a finite number {rule}, got {value}") from None
        values[key] = float(value)
    return qa, qb, StillnessConfig(**values), tuple(notes)


def _gyro_range(sensor: str | None) -> float | None:
    """The largest rate the profile's gyro register can hold, rad/s (None: unknown)."""
    if not sensor:
        return None
    from imu_tui.io.profiles import get_profile

    try:
        profile = get_profile(sensor)
    except ValueError:
        return None  # the CLI reports a bad --sensor itself
    if profile.gyro_scale is None or profile.count_max is None:
        return None
    return float(profile.gyro_scale * profile.count_max)


def _allan_noise(
    args: argparse.Namespace, axes: tuple[str, ...], key: str = "axes"
) -> tuple[float, float, list[str]] | None:
    """(N², K², notes) of the noisiest of ``axes`` from ``--noise-from`` (``key``:
    ``"axes"``, the accelerometer, or ``"gyro_axes"``), or None without it (or without
    a gyro block); an unusable file is a DataError naming it."""
    source = getattr(args, "noise_from", None)
    if not source:
        return None
    from imu_tui.calibration.noisefile import noise_from_allan

    try:
        return noise_from_allan(source, axes, key)
    except LookupError:
        return None
    except ValueError as exc:
        raise DataError.at(source, None, str(exc)) from None


def _check_shoe_options(args: argparse.Namespace, stance: str) -> None:
    """``--shoe-gamma``/``--shoe-window`` without the SHOE detector would do nothing: a
    usage error naming the option."""
    if stance == "shoe":
        return
    for flag, attr in (("--shoe-gamma", "shoe_gamma"), ("--shoe-window", "shoe_window")):
        if getattr(args, attr, None) is not None:
            raise UsageError(f"{flag} applies to the SHOE detector (--stance shoe); it is off here")


def _shoe_options(args: argparse.Namespace, gravity_mps2: float) -> Any:
    """``ShoeConfig`` from ``--shoe-gamma`` and ``--shoe-window`` (UsageError naming them)."""
    from imu_tui.estimation.shoe import ShoeConfig

    values: dict[str, float] = {"gravity_mps2": gravity_mps2}
    for key, flag, attr in (("gamma", "--shoe-gamma", "shoe_gamma"),
                            ("window_s", "--shoe-window", "shoe_window")):  # fmt: skip
        value = getattr(args, attr, None)
        if value is not None:
            values[key] = _positive(flag, value)
    return ShoeConfig(**values)


def _ins_options(
    args: argparse.Namespace, gravity_mps2: float, r: float
) -> tuple[Any, tuple[str, ...]]:
    """(InsConfig, notes) from ``--ins-noise``, ``--noise-from``, ``--r``, ``--zaru-after``,
    ``--align``. ``--noise-from ALLAN.json`` sets the accelerometer's N and K, and the
    gyro's where the summary has them (``gyro_axes``; the noisiest axis each);
    ``--ins-noise`` keys given directly win over it."""
    from imu_tui.estimation.ins import InsConfig

    values: dict[str, float] = {}
    notes: list[str] = []
    allan = _allan_noise(args, AXES)
    if allan is not None:
        qa, qb, extra = allan
        values["accel_noise"] = math.sqrt(qa)  # N
        values["accel_bias_walk"] = math.sqrt(qb)  # K
        notes += extra
        gyro = _allan_noise(args, AXES, key="gyro_axes")
        if gyro is not None:
            ng2, kg2, extra = gyro
            values["gyro_noise"] = math.sqrt(ng2)  # the angle random walk, rad/s/√Hz
            values["gyro_bias_walk"] = math.sqrt(kg2)
            notes += extra
    keys = {
        "na": "accel_noise",
        "ng": "gyro_noise",
        "ka": "accel_bias_walk",
        "kg": "gyro_bias_walk",
    }
    text = getattr(args, "ins_noise", None)
    for part in (text or "").split(","):
        if not part.strip():
            continue
        key, eq, val = part.partition("=")
        key = key.strip().lower()
        if not eq or key not in keys:
            raise UsageError(f"--ins-noise: expected na=,ng=,ka=,kg= (key=value), got {part!r}")
        try:
            values[keys[key]] = _positive(f"--ins-noise {key}", float(val))
        except ValueError:
            raise UsageError(f"--ins-noise {key}: not a number: {val.strip()!r}") from None
    for field_name, flag, attr in (("zaru_after_s", "--zaru-after", "zaru_after"),
                                   ("align_s", "--align", "align")):  # fmt: skip
        value = getattr(args, attr, None)
        if value is not None:
            if field_name == "zaru_after_s" and value == math.inf:
                values[field_name] = math.inf
            else:
                values[field_name] = _positive(flag, value)
    try:
        config = InsConfig(zupt_sigma=math.sqrt(r), gravity_mps2=gravity_mps2, **values)
    except ValueError as exc:
        raise UsageError(f"--model ins: {exc}") from None
    n = config.noise
    notes.append(
        "ins noise: N_a {:.3g} m/s^2/sqrt(Hz), N_g {:.3g} rad/s/sqrt(Hz), "
        "K_a {:.3g} m/s^3/sqrt(Hz), K_g {:.3g} rad/s^2/sqrt(Hz) (largest axis)".format(
            *(math.sqrt(v.max()) for v in n)
        )
    )
    return config, tuple(notes)
