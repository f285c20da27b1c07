"""Stillness detector for zero-velocity updates (the ``zupt`` model).

A sample k is *still* when, over the trailing window of ``window_s`` seconds
(the samples j with t[k] − window_s < t[j] ≤ t[k]):

1. every accelerometer axis varies little: std_j(a[j, i]) ≤ ``accel_std_mps2``
   for each axis i present (the vector, not only its magnitude: a sideways
   push barely changes |a| but moves a horizontal axis);
2. the magnitude of the window's mean acceleration is near gravity:
   | ‖mean_j a[j]‖ − g | ≤ ``gravity_tol_mps2`` (needs x, y and z);
3. the gyro rate is low, where there is a gyro: ‖ω[j]‖ ≤ ``gyro_radps`` for every j;
4. the stream already spans the window: t[k] − t[0] ≥ window_s;
5. the window's mean acceleration *vector* is within ``accel_tol_mps2`` of the
   rest reference: the mean at the first still sample of the last still period
   (a steady push of 0.5 m/s² along x passes tests 1–3, since |a| changes by only
   0.01 m/s², but moves the x reading by 0.5 m/s²). The first time 1–4 hold the
   reference is taken there (a recording starts at rest); when 1–4 have held for
   ``rearm_s`` seconds with the mean steady (within ``accel_tol_mps2`` of itself)
   but 5 fails, the board was put down in a new pose and that mean becomes the
   reference;
6. tests 1–5 have held for ``hold_s`` seconds without a break (a slow stroke
   whose acceleration passes through its rest value looks quiet for a moment);
   not needed while the board has been quiet since the stream began (a
   recording starts at rest, as the pipeline's gravity check assumes too).

Defaults suit a MinIMU-9 class board at about 100 Hz (a real MinIMU-9 v5 at rest
shows a per-axis std of 0.04–0.08 m/s²).

The window is causal (only past samples), so the detector streams: ``process``
keeps the samples of the last window between calls and gives the same mask
however the stream is cut into chunks. Means and variances come from running
sums over the window (O(n) per chunk, values taken relative to a reference
sample so the sums do not cancel). Acceleration is the calibrated specific
force in m/s² (gravity *not* removed), ω in rad/s.

``warnings()`` reports the bad cases: no still period at all (zupt
cannot bound the drift: the estimate falls back to plain integration), still
periods shorter than the window (seen by a shadow detector on a quarter
window), and thresholds that mark (nearly) everything still.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from imu_tui.jit import compiled
from imu_tui.units import STANDARD_GRAVITY

#: fraction of still samples above which the thresholds look too loose
EVERYTHING_STILL = 0.98


@dataclass(frozen=True)
class StillnessConfig:
    """Thresholds of the stillness detector (SI units; see the module doc).

    Attributes:
        window_s: trailing window, s (> 0).
        accel_std_mps2: largest std of each accelerometer axis over the window, m/s² (> 0).
        gravity_tol_mps2: largest | ‖mean a‖ − g | over the window, m/s² (> 0).
        gyro_radps: largest ‖ω‖ in the window, rad/s (> 0; ignored without a gyro).
        accel_tol_mps2: largest distance of the window's mean acceleration vector
            from the rest reference, m/s² (> 0).
        rearm_s: tests 1–4 holding this long, s, re-take the rest reference (> 0).
        hold_s: tests 1–5 must hold this long before a sample is still, s (>= 0).
        gravity_mps2: g, m/s² (> 0).
    """

    window_s: float = 0.25
    accel_std_mps2: float = 0.1
    gravity_tol_mps2: float = 1.0
    gyro_radps: float = 0.35
    accel_tol_mps2: float = 0.1
    rearm_s: float = 1.5
    hold_s: float = 0.5
    gravity_mps2: float = STANDARD_GRAVITY

    def __post_init__(self) -> None:
        for key in (
            "window_s",
            "accel_std_mps2",
            "gravity_tol_mps2",
            "gyro_radps",
            "accel_tol_mps2",
            "rearm_s",
            "gravity_mps2",
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{key}: must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{key}: must be finite and > 0, got {value}")
            object.__setattr__(self, key, float(value))
        h = self.hold_s
        if (
            isinstance(h, bool)
            or not isinstance(h, int | float)
            or not (math.isfinite(h) and h >= 0)
        ):
            raise ValueError(f"hold_s: must be finite and >= 0, got {h!r}")
        object.__setattr__(self, "hold_s", float(h))


class _Window:
    """Causal windowed means / variances of a (n, c) signal over time, streaming."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self.t = np.empty(0)
        self.v: np.ndarray | None = None  # carried samples (the last window)
        self.t0: float | None = None

    def stats(self, t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(count (n,), mean (n, c), var (n, c)) over each sample's trailing window."""
        n = t.shape[0]
        if self.t0 is None and n:
            self.t0 = float(t[0])
        carry = self.t.shape[0]
        T = np.concatenate([self.t, t])
        V = v if self.v is None else np.vstack([self.v, v])
        ref = V[0] if len(V) else np.zeros(v.shape[1])
        D = np.nan_to_num(V - ref)  # relative to one sample: the sums do not cancel
        c1 = np.vstack([np.zeros((1, D.shape[1])), np.cumsum(D, axis=0)])
        c2 = np.vstack([np.zeros((1, D.shape[1])), np.cumsum(D * D, axis=0)])
        hi = np.arange(carry, carry + n) + 1  # window = rows [lo, hi)
        lo = np.searchsorted(T, T[carry:] - self.window_s, side="right")
        count = (hi - lo).astype(float)
        s1 = (c1[hi] - c1[lo]) / count[:, None]
        s2 = (c2[hi] - c2[lo]) / count[:, None]
        var = np.maximum(s2 - s1 * s1, 0.0)  # E[d²] − E[d]²
        mean = s1 + ref
        keep = T > T[-1] - self.window_s if len(T) else np.zeros(0, dtype=bool)
        self.t, self.v = T[keep], V[keep]
        return count, mean, var

    def full(self, t: np.ndarray) -> np.ndarray:
        """(n,) bool: the stream spans a whole window at each sample."""
        if self.t0 is None:
            return np.zeros(t.shape[0], dtype=bool)
        return t - self.t0 >= self.window_s * (1 - 1e-12)


def anchor_loop(
    t: np.ndarray,
    base: np.ndarray,
    mean: np.ndarray,
    tol2: float,
    rearm_s: float,
    hold_s: float,
    t_full: float,
    st: np.ndarray,
    out: np.ndarray,
) -> None:
    """Tests 5 and 6 over one chunk (see the module doc).

    t (n,) s; base (n,) tests 1–4; mean (n, 3) window means, m/s²; tol2 =
    accel_tol² ((m/s²)²); t_full: the time the stream first spans a window (s);
    ``st`` (11,) carries [have ref, ref (3), candidate (3), candidate since (s),
    near since (s), last still, run of 1–4 since (s)] between chunks (NaN: no run;
    updated in place); writes the still mask into ``out`` (n,).
    """
    have, last = st[0] > 0.5, st[9] > 0.5
    r0, r1, r2 = st[1], st[2], st[3]
    c0, c1, c2 = st[4], st[5], st[6]
    cand_since, near_since, base_since = st[7], st[8], st[10]
    for k in range(t.shape[0]):
        if not base[k]:
            cand_since = np.nan  # tests 1–4 broke: the runs restart
            near_since = np.nan
            base_since = np.nan
            last = False
            out[k] = False
            continue
        if base_since != base_since:
            base_since = t[k]
        m0, m1, m2 = mean[k, 0], mean[k, 1], mean[k, 2]
        if not have:  # the first quiet window of the stream: the first reference
            r0, r1, r2 = m0, m1, m2
            have = True
        # a candidate pose: the mean held within tol for the current run
        dc = (m0 - c0) ** 2 + (m1 - c1) ** 2 + (m2 - c2) ** 2
        if cand_since != cand_since or dc > tol2:
            c0, c1, c2 = m0, m1, m2
            cand_since = t[k]
        near = (m0 - r0) ** 2 + (m1 - r1) ** 2 + (m2 - r2) ** 2 <= tol2  # 5.
        if not near and not last and t[k] - cand_since >= rearm_s:
            r0, r1, r2 = c0, c1, c2  # quiet and steady for rearm_s: a new pose
            near = (m0 - r0) ** 2 + (m1 - r1) ** 2 + (m2 - r2) ** 2 <= tol2
        if not near:
            near_since = np.nan
            base_since = np.inf  # the quiet-since-the-start privilege of 6 ends here
            ok = False
        else:
            if near_since != near_since:
                near_since = t[k]
            # 6. held long enough; not needed while quiet since the stream began
            ok = t[k] - near_since >= hold_s * (1 - 1e-12) or base_since <= t_full
        if ok and not last:
            r0, r1, r2 = m0, m1, m2  # the first still sample of a period: the reference
        out[k] = ok
        last = ok
    st[0] = 1.0 if have else 0.0
    st[1], st[2], st[3] = r0, r1, r2
    st[4], st[5], st[6] = c0, c1, c2
    st[7], st[8] = cand_since, near_since
    st[9] = 1.0 if last else 0.0
    st[10] = base_since


def _anchor_fn() -> Callable:
    """``anchor_loop``, compiled with numba when it is available."""
    return compiled(anchor_loop)


class StillnessDetector:
    """Streaming stillness mask (see the module doc); ``reset()`` starts over."""

    def __init__(self, config: StillnessConfig | None = None) -> None:
        self.config = config if config is not None else StillnessConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the stream (window contents and counts)."""
        c = self.config
        self._acc = _Window(c.window_s)
        self._gyr = _Window(c.window_s)
        self._short = _Window(c.window_s / 4)
        self._short_gyr = _Window(c.window_s / 4)
        self.samples = 0
        self.still_samples = 0
        self.short_still_samples = 0
        self.periods = 0  # still periods started (rising edges)
        self._last = False  # the last sample was still
        # tests 5–6 state (see anchor_loop): reference, candidate pose, run starts, last still
        self._anchor_state = np.array([0.0] * 7 + [np.nan, np.nan, 0.0, np.nan])
        self.no_magnitude = False  # a missing axis: |a| test skipped
        self.t_first: float | None = None
        self.t_last: float | None = None

    def process(
        self, t_s: np.ndarray, accel_mps2: np.ndarray, gyro_radps: np.ndarray | None = None
    ) -> np.ndarray:
        """Still mask (n,) bool for one chunk.

        Args:
            t_s: (n,) strictly increasing times, s.
            accel_mps2: (n, 3) specific force, m/s² (gravity not removed; NaN: axis missing).
            gyro_radps: (n, 3) angular rate, rad/s, or None / NaN without a gyro.
        """
        t = np.asarray(t_s, dtype=float)
        a = np.asarray(accel_mps2, dtype=float)
        n = t.shape[0]
        if n == 0:
            return np.zeros(0, dtype=bool)
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        g = None if gyro_radps is None else np.asarray(gyro_radps, dtype=float)
        base, mean = self._mask(self._acc, self._gyr, t, a, g)
        still = self._anchor(t, base, mean)
        short, _ = self._mask(self._short, self._short_gyr, t, a, g)
        self.samples += n
        self.still_samples += int(np.count_nonzero(still))
        self.short_still_samples += int(np.count_nonzero(short))
        prev = np.concatenate([[self._last], still[:-1]])
        self.periods += int(np.count_nonzero(still & ~prev))
        self._last = bool(still[-1])
        return still

    def _anchor(self, t: np.ndarray, base: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """Tests 5–6 (stateful, per sample): near the rest reference, for long enough."""
        c = self.config
        out = np.zeros(base.shape[0], dtype=np.bool_)
        st = self._anchor_state
        _anchor_fn()(
            np.ascontiguousarray(t, dtype=np.float64),
            np.ascontiguousarray(base, dtype=np.bool_),
            np.ascontiguousarray(np.nan_to_num(mean), dtype=np.float64),
            c.accel_tol_mps2**2,
            c.rearm_s,
            c.hold_s,
            np.nan if self._acc.t0 is None else self._acc.t0 + c.window_s * (1 + 1e-12),
            st,
            out,
        )
        return out

    def _mask(
        self, win: _Window, gwin: _Window, t: np.ndarray, a: np.ndarray, g: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        present = ~np.isnan(a).all(axis=0)
        _, mean, var = win.stats(t, a)
        still = win.full(t)
        still &= np.all(var[:, present] <= c.accel_std_mps2**2, axis=1)  # 1. every axis
        if present.all():
            mag = np.sqrt(np.sum(mean * mean, axis=1))
            still &= np.abs(mag - c.gravity_mps2) <= c.gravity_tol_mps2  # 2. |a| near g
        else:
            self.no_magnitude = True
        if g is not None and not np.isnan(g).all():
            over = (np.sqrt(np.nansum(g * g, axis=1)) > c.gyro_radps).astype(float)[:, None]
            _, frac_over, _ = gwin.stats(t, over)
            still &= frac_over[:, 0] == 0.0  # 3. gyro rate low at every sample of the window
        return still, mean

    @property
    def fraction(self) -> float:
        """Fraction of the samples so far marked still (0 before any sample)."""
        return self.still_samples / self.samples if self.samples else 0.0

    def warnings(self) -> list[str]:
        """The summary's warnings about this stream's stillness (may be empty)."""
        c = self.config
        out: list[str] = []
        if self.samples == 0:
            return out
        if self.no_magnitude:
            out.append(
                "zupt: the stillness test needs x, y and z acceleration for |a| ≈ g; "
                "tested the variance of the axes present only"
            )
        span = (self.t_last or 0.0) - (self.t_first or 0.0)
        if self.still_samples == 0:
            if self.short_still_samples > 0:
                out.append(
                    f"zupt: still periods are shorter than the {c.window_s:g} s window "
                    f"(--zupt-window): none was used; zupt cannot bound the drift here and "
                    "falls back to plain integration"
                )
            else:
                out.append(
                    f"zupt: no still period found in {span:.3g} s (window {c.window_s:g} s, "
                    f"std <= {c.accel_std_mps2:g} m/s^2, | |a| - g | <= "
                    f"{c.gravity_tol_mps2:g} m/s^2, gyro <= {c.gyro_radps:g} rad/s): zupt "
                    "cannot bound the drift here and falls back to plain integration"
                )
        elif self.fraction >= EVERYTHING_STILL:
            out.append(
                f"zupt: {100 * self.fraction:.1f} % of the samples are marked still; the "
                "thresholds may be too loose (--zupt-std, --zupt-gtol, --zupt-gyro): "
                "velocity is held near zero throughout"
            )
        elif self.short_still_samples > 2 * self.still_samples:
            out.append(
                f"zupt: many still periods are shorter than the {c.window_s:g} s window "
                "(--zupt-window) and were not used"
            )
        return out
