"""The TUI's one door to the numbers: a thread-safe adapter over the pipeline.

Every estimate the TUI shows comes from :class:`imu_tui.pipeline.Pipeline`,
built by ``PipelineConfig.from_args`` from the same options ``--batch`` takes,
so the live view and ``imu-tui --batch`` cannot differ. The filter panel edits a
:class:`FilterSettings`; :meth:`Engine.configure` turns it into those options.

Estimates come back as flat named series, with the column names of the
``--batch --out`` CSV (``v_meas_x_mps``, ``v_kf_x_mps``, ``lambda_afkf1_x``,
``nis_kf_x``, ...), so the plots and the estimates file speak the same names.
"""

from __future__ import annotations

import argparse
import copy
import threading
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

FILTERS = ("kf", "ffkf", "afkf1", "afkf2")
ADAPTIVE = ("ffkf", "afkf1", "afkf2")
MODELS = ("velocity", "joint", "zupt", "ins")
#: input rows kept for a what-if until the app sizes it from the rate
DEFAULT_HISTORY_ROWS = 1 << 14
#: the axes of the strapdown model's nav frame (level, z up, x the initial heading)
NAV_AXES = ("x", "y", "z")
#: the strapdown model's attitude angles, as the ``--batch --out`` columns name them
ANGLES = ("roll", "pitch", "yaw")
# model-error presets of the filter panel -> the --model-error spec
MODEL_ERRORS: dict[str, str | None] = {
    "none": None,
    "phi": "phi=0.9",
    "q": "q=1e-4",
}
MODEL_ERROR_LABELS = {"none": "none", "phi": "wrong Φ = 0.9", "q": "Q too small ×1e-4"}


@dataclass(frozen=True)
class FilterSettings:
    """What the filter panel sets (the same meaning as the CLI options).

    Attributes:
        filters: filters that run, from ``FILTERS``.
        model: ``velocity`` | ``joint`` | ``zupt`` | ``ins`` (strapdown: nav-frame
            velocity, position and attitude; no model error).
        error: model-error preset key of ``MODEL_ERRORS``, or ``"custom"`` for the
            command line's own ``--model-error`` spec.
        q: white-acceleration variance per step, (m/s^2)^2 (one, or one per axis).
        r: measured-velocity noise variance, (m/s)^2 (one, or one per axis).
        fading: constant fading factor c >= 1 of ``ffkf``.
        lambda_max: cap on λ.
        axis: axis shown in the plots (one of the filtered axes; with ``ins`` one of
            the nav frame's x, y, z).
    """

    filters: tuple[str, ...] = ("kf", "afkf1", "afkf2")
    model: str = "velocity"
    error: str = "none"
    q: float | tuple[float, ...] = 1.0
    r: float | tuple[float, ...] = 1e-4
    fading: float = 1.02
    lambda_max: float = 1e6
    axis: str = "x"

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> FilterSettings:
        """Start from the command line (``--filter``, ``--model``, ``--q`` ...)."""
        filters = tuple(f.strip() for f in str(args.filter).split(",") if f.strip())
        given = getattr(args, "model_error", None)
        error = "custom" if given else "none"  # a --model-error that is no preset
        for key, spec in MODEL_ERRORS.items():
            if spec is not None and spec == given:
                error = key
        axes = axes_of(args)
        return cls(
            filters=filters,
            model=args.model,
            error=error,
            q=args.q if isinstance(args.q, tuple) else float(args.q),
            r=args.r if isinstance(args.r, tuple) else float(args.r),
            fading=float(args.fading),
            lambda_max=float(args.lambda_max),
            axis=axes[0],
        )

    def to_args(self, base: argparse.Namespace) -> argparse.Namespace:
        """A copy of ``base`` with these settings as CLI options (for PipelineConfig)."""
        args = copy.copy(base)
        args.filter = ",".join(self.filters)
        args.model = self.model
        custom = getattr(base, "model_error", None)
        args.model_error = MODEL_ERRORS[self.error] if self.error != "custom" else custom
        args.q, args.r = self.q, self.r
        args.fading, args.lambda_max = self.fading, self.lambda_max
        return args


def _merge(batches: list[Any]) -> Any:
    """One batch of several (rows in order)."""
    from imu_tui.tui.session import merge_batches

    return merge_batches(batches)


def axes_of(args: argparse.Namespace) -> tuple[str, ...]:
    """The filtered axes from ``--axes`` (default x,y)."""
    return tuple(a.strip() for a in str(getattr(args, "axes", "x,y")).split(",") if a.strip())


@dataclass
class Estimates:
    """Pipeline output for one batch, as flat named series.

    Attributes:
        t_s: (n,) sample times, seconds.
        series: column name (as in the ``--batch --out`` CSV) -> (n,) float array.
        filters: labels of the filters that produced it.
        axes: filtered axes.
    """

    t_s: np.ndarray
    series: dict[str, np.ndarray] = field(default_factory=dict)
    filters: tuple[str, ...] = ()
    axes: tuple[str, ...] = ()


def series_names(
    filters: tuple[str, ...], axes: tuple[str, ...], model: str = "velocity"
) -> list[str]:
    """Every column an :class:`Estimates` of these filters, axes and model may hold
    (``ins`` adds each filter's position ``p_<f>_<x|y|z>_m`` and attitude
    ``roll_<f>_rad``, ``pitch_<f>_rad``, ``yaw_<f>_rad``, on the nav axes)."""
    if model == "ins":
        axes = NAV_AXES
    names = [f"v_meas_{a}_mps" for a in axes]
    for f in filters:
        for a in axes:
            names += [f"v_{f}_{a}_mps", f"lambda_{f}_{a}", f"gain_{f}_{a}", f"nis_{f}_{a}"]
            names.append(f"bias_{f}_{a}_mps2")  # zupt and ins only (NaN otherwise)
        if model == "ins":
            names += [f"p_{f}_{a}_m" for a in NAV_AXES]
            names += [f"{angle}_{f}_rad" for angle in ANGLES]
    return names + ["still"]  # zupt and ins only: 1 still, 0 moving


class Engine:
    """Thread-safe wrapper of one Pipeline (the reader thread calls ``process``,
    the UI calls ``configure`` / ``reset``). ``axes`` are the running pipeline's
    (``--axes``; with ``ins`` the nav frame's x, y, z).

    Args:
        args: the parsed command line (calibration, gravity, axes, ...).
        settings: the filter panel's initial settings.
    """

    def __init__(self, args: argparse.Namespace, settings: FilterSettings | None = None):
        self._base = args
        self._lock = threading.Lock()
        self.axes = axes_of(args)
        self.settings = settings or FilterSettings.from_args(args)
        self.calibration: Any = None  # imu_tui.calibration.Calibration or None
        self.apply_calibration = False
        self.generation = 0
        self._pipe: Any = None
        # the input batches the running pipeline has seen, newest last, at most
        # history_rows rows (a what-if re-runs new settings over them)
        self.history_rows = DEFAULT_HISTORY_ROWS
        self._history: deque[Any] = deque()
        self._history_n = 0
        self.configure(self.settings)

    def configure(
        self,
        settings: FilterSettings,
        calibration: Any = None,
        apply_calibration: bool | None = None,
    ) -> None:
        """Rebuild the pipeline with new settings (state starts from zero).

        Raises:
            ValueError: settings the pipeline refuses (the message says which).
        """
        if calibration is not None:
            self.calibration = calibration
        if apply_calibration is not None:
            self.apply_calibration = apply_calibration
        pipe = self._build(settings)
        with self._lock:
            self.settings = settings
            self._pipe = pipe
            self.axes = tuple(pipe.config.axes)  # ins: the nav frame's x, y, z
            self.generation += 1
            self._forget()

    def rerun(self, settings: FilterSettings) -> tuple[Estimates | None, int]:
        """What-if: a pipeline with new settings, run over the buffered input (the
        last ``history_rows`` rows the old one saw), that then goes on with the live
        data; returns (estimates of the buffered rows or None if none, generation).
        Atomic with ``process``: every row is in exactly one of the re-run or a
        later batch of the new generation.

        Raises:
            ValueError: settings the pipeline refuses (nothing changes then).
        """
        pipe = self._build(settings)
        with self._lock:
            rows = [b for _, b in self._history]
            est = pipe.process(_merge(rows)) if rows else None
            self.settings = settings
            self._pipe = pipe
            self.axes = tuple(pipe.config.axes)
            self.generation += 1
            return (self._flatten(est) if est is not None else None), self.generation

    def reset(self) -> None:
        """Zero the velocities (the filter panel's reset)."""
        with self._lock:
            self._pipe.reset()
            self.generation += 1
            self._forget()

    def _forget(self) -> None:
        self._history.clear()
        self._history_n = 0

    @property
    def history_len(self) -> int:
        """Rows buffered for a what-if."""
        return self._history_n

    def process(self, batch: Any) -> tuple[Estimates, int]:
        """Run one batch through the pipeline; returns (estimates, generation).

        A one-sample first batch (a replay releases its first row alone) is held by
        the pipeline until the next, for every model.
        """
        with self._lock:
            est = self._pipe.process(batch)
            n = int(np.asarray(batch.t_s).shape[0])
            if n:
                self._history.append((n, batch))
                self._history_n += n
                # whole batches go; the rows kept stay >= history_rows - one batch
                while self._history_n - self._history[0][0] >= self.history_rows:
                    self._history_n -= self._history.popleft()[0]
            return self._flatten(est), self.generation

    def _build(self, settings: FilterSettings) -> Any:
        """A Pipeline for these settings (UsageError / DataError name a bad value)."""
        from imu_tui.pipeline import Pipeline, PipelineConfig

        cfg = PipelineConfig.from_args(settings.to_args(self._base))
        if self.calibration is None and cfg.calibration is not None:  # --calibration
            self.calibration, self.apply_calibration = cfg.calibration, True
        cal = self.calibration if self.apply_calibration else None
        return Pipeline(replace(cfg, calibration=cal))

    def _flatten(self, est: Any) -> Estimates:
        if isinstance(est, Estimates):
            return est
        out = Estimates(t_s=np.asarray(est.t_s), filters=self.settings.filters, axes=self.axes)
        v_meas = np.asarray(est.v_meas)
        for j, a in enumerate(self.axes):
            out.series[f"v_meas_{a}_mps"] = v_meas[:, j]
        outputs = getattr(est, "filters", None) or getattr(est, "outputs", {})
        for label, fo in outputs.items():
            for j, a in enumerate(self.axes):
                out.series[f"v_{label}_{a}_mps"] = np.asarray(fo.x)[:, j]
                out.series[f"lambda_{label}_{a}"] = np.asarray(fo.lam)[:, j]
                out.series[f"gain_{label}_{a}"] = np.asarray(fo.gain)[:, j]
                out.series[f"nis_{label}_{a}"] = np.asarray(fo.nis)[:, j]
                if getattr(fo, "bias", None) is not None:  # zupt, ins: bias estimate, m/s^2
                    out.series[f"bias_{label}_{a}_mps2"] = np.asarray(fo.bias)[:, j]
            if getattr(fo, "p", None) is not None:  # ins: position (m) and attitude (rad)
                for j, a in enumerate(NAV_AXES):
                    out.series[f"p_{label}_{a}_m"] = np.asarray(fo.p)[:, j]
                for j, angle in enumerate(ANGLES):
                    out.series[f"{angle}_{label}_rad"] = np.asarray(fo.rpy)[:, j]
        if getattr(est, "still", None) is not None:  # zupt, ins: stillness mask as 0/1
            out.series["still"] = np.asarray(est.still, dtype=float)
        return out
