"""SHOE stance detector for a foot-mounted IMU (Skog, Händel, Nilsson & Rantakokko,
"Zero-velocity detection — an algorithm evaluation", IEEE TBME 57(11), 2010).

The generalised likelihood-ratio test over a window of W samples j (f specific
force in m/s², ω angular rate in rad/s, both body frame, as the sensor reads them):

    f̄   = (1/W) Σ_j f_j                                             window mean
    T_k = (1/W) Σ_j [ ‖f_j − g f̄/‖f̄‖‖² / σ_a²  +  ‖ω_j‖² / σ_ω² ]    statistic
    still_k = T_k < γ

i.e. the board is still when the specific force stays on a vector of length g (any
direction: the foot need not be level) and the rate stays near zero. The window is
causal, the W samples ending at k (the first W − 1 samples of a stream have
T = NaN and are not still), so a stance is seen W − 1 samples after it starts
and left at once when motion enters the window; every sample marked still has a
whole quiet window behind it.

Defaults (``ShoeConfig``) are OpenShoe's: σ_a = 0.01 m/s², σ_ω = 0.1 °/s,
γ = 3e4, with the window given in seconds (0.05 s: W = 5 at 100 Hz, 10 at
200 Hz, 50 at 1 kHz; at least 3 samples). With them γ stands for a rate of
‖ω‖ ≈ √(γ) σ_ω ≈ 0.30 rad/s (17 °/s) alone, or a specific-force deviation of
√(γ) σ_a ≈ 1.7 m/s² alone: above a MEMS part's noise and its uncalibrated errors
(with the simulator's default sensor, ‖f‖ off g by ~0.4 m/s² and ~1 °/s of gyro
bias, T ≈ 2200 at rest), far below a swing (T > 1e6). They catch the 0.15–0.35 s
stances of the ``walk`` simulation at 100, 200 and 1000 Hz with no tuning, and
every labelled stance of a real foot-mounted walk at 204.8 Hz (tests/test_shoe.py).
A specific force that is steady in direction over the window (a constant push) is
not seen by the test: it suits a foot, where stances end in rotation.

Streaming: ``ShoeDetector.process`` keeps the last W − 1 samples between calls
and every window sum is taken over its own W samples in the same order, so the
output is bitwise the same however the stream is cut into chunks.
``still_summary`` describes the still periods found (count, shortest, longest
moving span) and ``still_warnings`` turns that into messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imu_tui.units import RAD_PER_DEG, STANDARD_GRAVITY

#: fraction of still samples above which the threshold looks too loose
EVERYTHING_STILL = 0.98


@dataclass(frozen=True)
class ShoeConfig:
    """Parameters of the SHOE detector (module docstring), SI units.

    Attributes:
        sigma_a_mps2: σ_a, accelerometer (specific force) noise scale, m/s² (> 0).
        sigma_w_radps: σ_ω, gyro noise scale, rad/s (> 0); 0.1 °/s by default.
        window_s: window length, s (> 0); W = max(min_window, round(window_s · rate)).
        min_window: smallest W, samples (>= 1).
        gamma: threshold γ on T (dimensionless, > 0).
        gravity_mps2: g, m/s² (> 0).
    """

    sigma_a_mps2: float = 0.01
    sigma_w_radps: float = 0.1 * RAD_PER_DEG
    window_s: float = 0.05
    min_window: int = 3
    gamma: float = 0.3e5
    gravity_mps2: float = STANDARD_GRAVITY

    def __post_init__(self) -> None:
        for name in ("sigma_a_mps2", "sigma_w_radps", "window_s", "gamma", "gravity_mps2"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not (int(self.min_window) == self.min_window and self.min_window >= 1):
            raise ValueError(f"min_window must be an integer >= 1, got {self.min_window!r}")

    def window(self, rate_hz: float) -> int:
        """W, samples, at rate_hz (Hz)."""
        return max(int(self.min_window), int(round(self.window_s * rate_hz)))


class ShoeDetector:
    """Streaming SHOE detector at a fixed sample rate.

    Args:
        rate_hz: sample rate, Hz (> 0); sets W from ``config.window_s``.
        config: thresholds (``ShoeConfig()`` by default).
    """

    def __init__(self, rate_hz: float, config: ShoeConfig | None = None):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.config = config if config is not None else ShoeConfig()
        self.rate_hz = float(rate_hz)
        self.window = self.config.window(self.rate_hz)
        self.reset()

    def reset(self) -> None:
        """Forget the past samples (a new stream)."""
        self._f = np.empty((0, 3))
        self._w2 = np.empty(0)  # ‖ω_j‖² / σ_ω² of the kept samples

    def process(self, f: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(still (n,) bool, T (n,) float) for the next n samples.

        f: (n, 3) specific force, m/s²; w: (n, 3) angular rate, rad/s, or None for an
        accelerometer-only test (the ω term left out). T is NaN until the stream
        holds W samples."""
        cfg = self.config
        f = np.asarray(f, dtype=np.float64).reshape(-1, 3)
        n = f.shape[0]
        if w is None:
            w2 = np.zeros(n)
        else:
            w = np.asarray(w, dtype=np.float64).reshape(-1, 3)
            if w.shape[0] != n:
                raise ValueError(f"f has {n} samples but w has {w.shape[0]}")
            w2 = (w[:, 0] ** 2 + w[:, 1] ** 2 + w[:, 2] ** 2) / cfg.sigma_w_radps**2
        fb = np.concatenate([self._f, f])
        wb = np.concatenate([self._w2, w2])
        W = self.window
        m = fb.shape[0] - W + 1  # complete windows ending in this chunk
        T = np.full(n, np.nan)
        if m > 0:
            s = np.zeros((m, 3))
            for j in range(W):  # fixed order: bitwise the same for any chunking
                s = s + fb[j : j + m]
            norm = np.sqrt(s[:, 0] ** 2 + s[:, 1] ** 2 + s[:, 2] ** 2)
            with np.errstate(invalid="ignore", divide="ignore"):
                g_dir = cfg.gravity_mps2 * s / norm[:, None]  # g f̄/‖f̄‖
            acc = np.zeros(m)
            rot = np.zeros(m)
            for j in range(W):
                d = fb[j : j + m] - g_dir
                acc = acc + (d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2)
                rot = rot + wb[j : j + m]
            stat = (acc / cfg.sigma_a_mps2**2 + rot) / W
            T[n - m :] = stat  # window ending at chunk sample n − m + i
        keep = min(W - 1, fb.shape[0])
        self._f = fb[fb.shape[0] - keep :].copy()
        self._w2 = wb[wb.shape[0] - keep :].copy()
        with np.errstate(invalid="ignore"):
            still = T < cfg.gamma
        return still, T


def shoe(
    f: np.ndarray, w: np.ndarray | None, rate_hz: float, config: ShoeConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """SHOE over a whole recording: (still (N,) bool, T (N,)); f (N, 3) m/s², w (N, 3)
    rad/s or None, rate_hz Hz."""
    return ShoeDetector(rate_hz, config).process(f, w)


@dataclass(frozen=True)
class StillSummary:
    """Still periods of a mask (``still_summary``).

    Attributes:
        periods: number of still periods (runs of still samples).
        still_fraction: still samples / all samples.
        shortest_still_s, longest_still_s: shortest and longest still period, s
            (NaN without one).
        longest_moving_s: longest span without a still sample, s, counting the
            stretches before the first and after the last still period.
        duration_s: the whole mask, s.
    """

    periods: int
    still_fraction: float
    shortest_still_s: float
    longest_still_s: float
    longest_moving_s: float
    duration_s: float


def still_periods(still: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) (int arrays) of the runs of still samples in a mask (N,); run i is
    samples starts[i] .. ends[i] − 1."""
    still = np.asarray(still, dtype=bool).ravel()
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def first_rest(still: np.ndarray, rate_hz: float, min_s: float = 0.5) -> tuple[int, int] | None:
    """(start, end) samples of the first still period lasting at least min_s (s), the
    window to average for ``strapdown.alignment``, or None. A recording's first
    seconds are not always a rest (a walker may already be moving)."""
    starts, ends = still_periods(still)
    long = np.flatnonzero((ends - starts) >= min_s * rate_hz)
    return (int(starts[long[0]]), int(ends[long[0]])) if len(long) else None


def still_summary(still: np.ndarray, rate_hz: float) -> StillSummary:
    """Summary of a still mask (N,) sampled at rate_hz (Hz); lengths are samples / rate."""
    still = np.asarray(still, dtype=bool).ravel()
    n = still.shape[0]
    starts, ends = still_periods(still)
    lengths = (ends - starts) / rate_hz
    gaps = (np.concatenate([starts, [n]]) - np.concatenate([[0], ends])) / rate_hz  # moving
    return StillSummary(
        periods=int(len(starts)),
        still_fraction=float(still.mean()) if n else 0.0,
        shortest_still_s=float(lengths.min()) if len(lengths) else math.nan,
        longest_still_s=float(lengths.max()) if len(lengths) else math.nan,
        longest_moving_s=float(gaps.max()) if len(gaps) else 0.0,
        duration_s=n / rate_hz,
    )


def still_warnings(summary: StillSummary, max_moving_s: float = 5.0) -> list[str]:
    """Messages for the cases where zero-velocity updates cannot do their job: no still
    period at all, a moving span longer than max_moving_s (s) without one (the drift
    between updates grows fast), or (nearly) everything still (γ too loose?)."""
    out = []
    if summary.periods == 0:
        out.append(
            "no still period found: zero-velocity updates never apply and the "
            "strapdown drift is unbounded"
        )
        return out
    if summary.longest_moving_s > max_moving_s:
        out.append(
            f"{summary.longest_moving_s:.2f} s without a still period "
            f"(more than {max_moving_s:g} s): the drift grows unchecked there"
        )
    if summary.still_fraction > EVERYTHING_STILL:
        out.append(
            f"{100 * summary.still_fraction:.0f} % of the samples look still: "
            "the threshold may be too loose"
        )
    return out


__all__ = [
    "EVERYTHING_STILL",
    "ShoeConfig",
    "ShoeDetector",
    "StillSummary",
    "first_rest",
    "shoe",
    "still_periods",
    "still_summary",
    "still_warnings",
]
