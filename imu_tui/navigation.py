"""The strapdown face of the pipeline (``--model ins``): stances, the filters, warnings.

Per chunk: the calibrated specific force f (n, 3) m/s² and the rate ω (n, 3)
rad/s go to a stance detector — SHOE (``--stance shoe``, the default: feet,
0.1–0.3 s stances) or the bench stillness detector (``--stance still``) — and
then, with the sample intervals, to ``estimation.ins.InsBank``. Δt[0] of the
stream is t[1] − t[0]. A gap in time (the reader's rule: Δt above
``GAP_FACTOR`` × the stream's median Δt and at least ``GAP_MIN_S``, a lost link)
is bridged as one ordinary interval: the rates at its edges say nothing of the
motion within it, and integrating them over seconds turns the attitude and
velocity by anything (a 5 s gap mid-stride put a 140 m loop's end 30–240 m off).
The motion within the gap is lost instead, and a warning says so. Warnings, for
the summary: where the alignment was
(a late first rest, an alignment gravity far from ``--gravity``), gyro
saturation, and stance periods that cannot bound the drift (none, or long
moving spans against the stops).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from imu_tui.errors import DataError
from imu_tui.io.timeline import GAP_FACTOR, GAP_MIN_S

#: a moving span longer than this between stances is worth a warning, s
LONG_MOVE_S = 5.0
#: a still fraction above this means the detector cannot see the motion
EVERYTHING_STILL = 0.98
#: |mean f| at the alignment may differ from --gravity by this fraction before a warning
GRAVITY_TOLERANCE = 0.02
#: samples whose |f| and |ω| are kept for the unit hint of a failed alignment
HINT_SAMPLES = 20_000


@dataclass(frozen=True)
class NavConfig:
    """What ``--model ins`` needs besides the filters (see ``PipelineConfig``).

    Attributes:
        ins: ``estimation.ins.InsConfig`` (noise, updates, alignment, gravity).
        stance: ``"shoe"`` or ``"still"`` (the bench detector).
        shoe: ``estimation.shoe.ShoeConfig`` (SHOE's σ_a, σ_ω, window, γ).
        stillness: ``estimation.stillness.StillnessConfig`` for ``stance="still"``.
        gyro_range_radps: |ω| at which the gyro saturates (the sensor profile's
            range), rad/s, or None when unknown.
    """

    ins: Any
    stance: str = "shoe"
    shoe: Any = None
    stillness: Any = None
    gyro_range_radps: float | None = None


class Navigator:
    """Streaming strapdown run: ``process(t, f, w)`` -> (dt, still, {label: InsOutput})."""

    def __init__(self, config: NavConfig, filters: tuple[Any, ...]) -> None:
        from imu_tui.estimation.ins import InsBank

        self.config = config
        self.bank = InsBank(config.ins, filters)
        self.reset()

    def reset(self) -> None:
        """Start over: no alignment, no detector state, no stance seen."""
        self.bank.reset()
        self._t_prev: float | None = None
        self._detector: Any = None
        self._stances = 0
        self._still_n = 0
        self._n = 0
        self._moving_s = 0.0  # the current moving span, s
        self._longest_moving_s = 0.0
        self._was_still = False
        self._saturated_at: float | None = None
        self._dt_nominal: float | None = None  # the median Δt of the first chunk, s
        self._gaps = 0  # gaps bridged
        self._gap_s = 0.0  # their total length, s
        self._gap_first: float | None = None  # the time the first one ended, s
        self._f_seen: list[np.ndarray] = []  # |f| and |ω| of the first samples (hints)

    def _bridge(self, t: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """The intervals the navigation steps by: dt (n,) s with each gap replaced by
        the median interval (counted for the warning)."""
        if self._dt_nominal is None:
            pos = dt[dt > 0]
            self._dt_nominal = float(np.median(pos)) if pos.size else 0.0
        nominal = self._dt_nominal
        if not nominal > 0:
            return dt
        gap = dt > max(GAP_FACTOR * nominal, GAP_MIN_S)
        if not gap.any():
            return dt
        if self._gap_first is None:
            self._gap_first = float(t[np.flatnonzero(gap)[0]])
        self._gaps += int(np.count_nonzero(gap))
        self._gap_s += float(dt[gap].sum())
        return np.where(gap, nominal, dt)

    def _detect(self, t: np.ndarray, f: np.ndarray, w: np.ndarray, dt: np.ndarray) -> np.ndarray:
        cfg = self.config
        if self._detector is None:
            if cfg.stance == "shoe":
                from imu_tui.estimation.shoe import ShoeDetector

                rate = 1.0 / float(np.median(dt))
                self._detector = ShoeDetector(rate, cfg.shoe)
            else:
                from imu_tui.estimation.stillness import StillnessDetector

                self._detector = StillnessDetector(cfg.stillness)
        if cfg.stance == "shoe":
            still, _ = self._detector.process(f, w)
            return still
        return self._detector.process(t, f, w)

    def process(
        self, t: np.ndarray, f: np.ndarray, w: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """One chunk: t (n,) s, f (n, 3) m/s², w (n, 3) rad/s (no NaN).

        Returns (dt (n,) s, still (n,) bool, {label: InsOutput}).
        """
        n = t.shape[0]
        if np.isnan(w).any():
            bad = [a for a, b in zip("xyz", np.isnan(w).any(axis=0), strict=True) if b]
            raise DataError(
                f"--model ins needs the gyro: no rate for axis {','.join(bad)} "
                "(columns gx_radps, gy_radps, gz_radps or gx_raw... with --sensor)"
            )
        dt = np.empty(n)
        if self._t_prev is None:
            if n < 2:
                raise DataError("a single sample: at least two are needed to take time steps")
            dt[0] = t[1] - t[0]
        else:
            dt[0] = t[0] - self._t_prev
        dt[1:] = np.diff(t)
        self._t_prev = float(t[-1])
        self._check_saturation(t, w)
        k = HINT_SAMPLES - sum(len(s) for s in self._f_seen)
        if k > 0:  # for a unit hint when no rest is found
            self._f_seen.append(np.c_[np.linalg.norm(f[:k], axis=1), np.linalg.norm(w[:k], axis=1)])
        step = self._bridge(t, dt)
        still = self._detect(t, f, w, step)
        self._track(still, step)
        return dt, still, self.bank.process(step, f, w, still)

    def _check_saturation(self, t: np.ndarray, w: np.ndarray) -> None:
        limit = self.config.gyro_range_radps
        if limit is None or self._saturated_at is not None:
            return
        hit = np.flatnonzero(np.abs(w).max(axis=1) >= 0.999 * limit)
        if hit.size:
            self._saturated_at = float(t[hit[0]])

    def _track(self, still: np.ndarray, dt: np.ndarray) -> None:
        """Stance count, still fraction and the longest moving span, streaming."""
        for k in range(still.shape[0]):
            s = bool(still[k])
            if s and not self._was_still:
                self._stances += 1
            if s:
                self._moving_s = 0.0
            else:
                self._moving_s += dt[k]
                self._longest_moving_s = max(self._longest_moving_s, self._moving_s)
            self._was_still = s
        self._still_n += int(np.count_nonzero(still))
        self._n += still.shape[0]

    @property
    def still_fraction(self) -> float:
        """Fraction of the samples the stance detector marked still."""
        return self._still_n / self._n if self._n else 0.0

    @property
    def stances(self) -> int:
        """Number of still periods seen."""
        return self._stances

    @property
    def fraction(self) -> float:
        """``still_fraction`` (the name the summary reads from a stop detector)."""
        return self.still_fraction

    @property
    def periods(self) -> int:
        """``stances`` (the name the summary reads from a stop detector)."""
        return self._stances

    def finish(self, t_first: float | None) -> list[str]:
        """Warnings for the summary at the end of the stream; a DataError when no rest
        was found to align on (nothing was estimated)."""
        cfg = self.config
        bank = self.bank
        if bank.aligned_at is None:
            raise DataError(
                f"--model ins: no rest of {cfg.ins.align_s:g} s (--align) to align on: "
                f"the board must be still for a moment, ideally at the start "
                f"({self._stances} shorter still period(s) found){self._unit_hint()}"
            )
        out = []
        if self._gaps:
            t0 = 0.0 if t_first is None else t_first
            out.append(
                f"{self._gaps} gap(s) in time ({self._gap_s:.3g} s in all, the first ending at "
                f"t = {self._gap_first - t0:.2f} s): the navigation bridges each as one sample "
                "interval; the motion within a gap is not in the path (the end position is off "
                "by what the board moved then)"
            )
        if self._saturated_at is not None:
            t0 = 0.0 if t_first is None else t_first
            out.append(
                f"the gyro reads its full range ({cfg.gyro_range_radps * 180 / math.pi:.0f} °/s) "
                f"from t = {self._saturated_at - t0:.2f} s: the attitude is wrong after it "
                "(use a wider range, e.g. --sensor NAME:gyro=1000dps)"
            )
        if bank.aligned_at > 0 and bank.aligned_at > 2 * cfg.ins.align_s * self._rate():
            out.append(
                f"no rest at the start: aligned on the first rest found; the first "
                f"{bank.aligned_at} samples have no estimate"
            )
        g = bank.alignment_gravity
        if (
            g is not None
            and abs(g - cfg.ins.gravity_mps2) > GRAVITY_TOLERANCE * cfg.ins.gravity_mps2
        ):
            out.append(
                f"|f| at the alignment rest is {g:.3f} m/s^2, {cfg.ins.gravity_mps2:g} expected "
                "(--gravity): calibrate the accelerometer (--calibrate, then --calibration)"
            )
        if self.still_fraction > EVERYTHING_STILL:
            out.append(
                f"{100 * self.still_fraction:.1f} % of the samples look still to the stance "
                f"detector ({cfg.stance}): it cannot see this motion, and the updates hold "
                "the velocity at 0 (SHOE is for feet: try --stance still, or a lower "
                "--shoe-gamma)"
            )
        elif self._stances <= 1:
            out.append(
                "no stance after the alignment: zero-velocity updates never apply and the "
                "drift is unbounded"
            )
        elif self._longest_moving_s > LONG_MOVE_S:
            out.append(
                f"{self._longest_moving_s:.1f} s without a stance (more than {LONG_MOVE_S:g} s): "
                "the drift grows unchecked there"
            )
        return out

    def _unit_hint(self) -> str:
        """A hint when the first samples' median |f| is far from gravity or the median
        |ω| is large: units the header misstates make every sample look moving."""
        if not self._f_seen:
            return ""
        seen = np.vstack(self._f_seen)
        f_med, w_med = (float(v) for v in np.median(seen, axis=0))
        g = self.config.ins.gravity_mps2
        if not 0.5 * g < f_med < 1.5 * g:
            guess = "g (--units accel=g)" if 0.5 < f_med < 1.5 else "another unit (--units accel=…)"
            return (
                f"; the median |f| of the first samples is {f_med:.3g} m/s^2, not about "
                f"{g:g}: is the accelerometer in {guess}?"
            )
        if w_med > 1.0:
            return (
                f"; the median |ω| of the first samples is {w_med:.3g} rad/s: is the gyro in "
                "deg/s (--units gyro=deg/s)?"
            )
        return ""

    def _rate(self) -> float:
        det = self._detector
        return float(getattr(det, "rate_hz", 100.0)) if det is not None else 100.0
