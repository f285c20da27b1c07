"""Static (still) segments in a capture, and grouping them into poses.

A sample is *still* when it lies in a window of ``window_s`` seconds whose
acceleration standard deviation (largest over the three axes) is below
``threshold_mps2``. By default the threshold adapts to the capture's own noise
floor: 4 × the 10th percentile of the window standard deviations, kept within
[0.01, 0.5] m/s^2 (a MEMS part at rest reads 0.005–0.15 m/s^2 of noise; a hand
moving a board, far more). Runs of still samples at least ``min_duration_s``
long, trimmed by half a window at each end, are the static segments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imu_tui.calibration.fit import distinct_orientations

AUTO_FACTOR = 4.0
AUTO_MIN_MPS2 = 0.01
AUTO_MAX_MPS2 = 0.5
# segments closer than this (gravity direction) are one pose, measured twice
POSE_MERGE_DEG = 3.0


@dataclass(frozen=True)
class StaticSegment:
    """One still stretch of a capture.

    Attributes:
        start, stop: sample indices, ``stop`` exclusive.
        t_start_s, t_stop_s: times of the first and last sample, s.
        mean_mps2: (3,) mean reading, m/s^2.
        std_mps2: (3,) standard deviation per axis, m/s^2.
        drift_mps2: largest per-axis difference between the means of the two
            halves, m/s^2 (a slowly tilting board has a small std but a drift).
    """

    start: int
    stop: int
    t_start_s: float
    t_stop_s: float
    mean_mps2: tuple[float, float, float]
    std_mps2: tuple[float, float, float]
    drift_mps2: float

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.stop - self.start

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample, s."""
        return self.t_stop_s - self.t_start_s


def window_std(accel_mps2: np.ndarray, w: int) -> np.ndarray:
    """Standard deviation of each window of ``w`` samples, largest over the axes.

    Args:
        accel_mps2: (n, 3) m/s^2.
        w: window length in samples (>= 2).
    Returns:
        (n − w + 1,) m/s^2; entry i covers samples [i, i + w).
    """
    if w < 2:
        raise ValueError(f"window must be >= 2 samples, got {w}")
    a = np.asarray(accel_mps2, dtype=float)
    a = a - a.mean(axis=0)  # centre first: the sums of squares then lose no precision
    c1 = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    c2 = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(a * a, axis=0)])
    s1 = c1[w:] - c1[:-w]
    s2 = c2[w:] - c2[:-w]
    var = np.maximum(s2 / w - (s1 / w) ** 2, 0.0)
    return np.sqrt(var.max(axis=1))


def auto_threshold(wstd: np.ndarray) -> float:
    """The default still threshold from window standard deviations, m/s^2."""
    if len(wstd) == 0:
        return AUTO_MIN_MPS2
    floor = float(np.percentile(wstd, 10))
    return float(np.clip(AUTO_FACTOR * floor, AUTO_MIN_MPS2, AUTO_MAX_MPS2))


def _rate(t_s: np.ndarray) -> float:
    dt = np.diff(t_s)
    if len(dt) == 0 or not np.median(dt) > 0:
        raise ValueError("t_s must hold at least 2 increasing times")
    return 1.0 / float(np.median(dt))


def still_mask(
    t_s: np.ndarray,
    accel_mps2: np.ndarray,
    window_s: float = 0.5,
    threshold_mps2: float | None = None,
) -> tuple[np.ndarray, float]:
    """Per-sample still flag (n,) bool and the threshold used (m/s^2)."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) != len(t):
        raise ValueError(f"accel_mps2 must be (n, 3) with n = len(t_s); got {a.shape}")
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0 s, got {window_s}")
    w = max(2, int(round(window_s * _rate(t))))
    still = np.zeros(len(a), dtype=bool)
    if len(a) < w:
        return still, threshold_mps2 if threshold_mps2 is not None else AUTO_MIN_MPS2
    s = window_std(a, w)
    thr = auto_threshold(s) if threshold_mps2 is None else float(threshold_mps2)
    ok = s < thr
    # sample j is still when some still window [i, i + w) covers it
    cover = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(len(a))
    lo = np.clip(idx - w + 1, 0, len(ok))
    hi = np.clip(idx + 1, 0, len(ok))
    still = (cover[hi] - cover[lo]) > 0
    return still, thr


def detect_static_segments(
    t_s: np.ndarray,
    accel_mps2: np.ndarray,
    window_s: float = 0.5,
    threshold_mps2: float | None = None,
    min_duration_s: float = 1.0,
) -> list[StaticSegment]:
    """Static segments of one capture.

    Args:
        t_s: (n,) sample times, s, increasing.
        accel_mps2: (n, 3) readings, m/s^2.
        window_s: window of the moving standard deviation, s.
        threshold_mps2: still when the window std is below this, m/s^2
            (None: adapt to the capture's noise floor, see the module doc).
        min_duration_s: shortest segment kept (after trimming), s.
    Returns:
        Segments in time order.
    """
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    if not min_duration_s >= 0:
        raise ValueError(f"min_duration_s must be >= 0 s, got {min_duration_s}")
    still, _ = still_mask(t, a, window_s, threshold_mps2)
    rate = _rate(t)
    trim = int(round(window_s * rate / 2))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    out = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        # trim the edges unless the run touches the capture's own ends
        s0 = start + (trim if start > 0 else 0)
        s1 = stop - (trim if stop < len(a) else 0)
        if s1 - s0 < 2 or t[s1 - 1] - t[s0] < min_duration_s:
            continue
        out.append(segment_of(t, a, int(s0), int(s1)))
    return out


def segment_of(t_s: np.ndarray, accel_mps2: np.ndarray, s0: int, s1: int) -> StaticSegment:
    """The StaticSegment of samples [s0, s1) (s1 − s0 >= 2) of t_s (n,), accel_mps2 (n, 3)."""
    seg = accel_mps2[s0:s1]
    half = (s1 - s0) // 2
    drift = float(np.max(np.abs(seg[:half].mean(axis=0) - seg[half:].mean(axis=0))))
    return StaticSegment(
        start=int(s0),
        stop=int(s1),
        t_start_s=float(t_s[s0]),
        t_stop_s=float(t_s[s1 - 1]),
        mean_mps2=tuple(float(v) for v in seg.mean(axis=0)),
        std_mps2=tuple(float(v) for v in seg.std(axis=0)),
        drift_mps2=drift,
    )


@dataclass(frozen=True)
class Pose:
    """Static segments sharing one orientation, merged.

    Attributes:
        mean_mps2: (3,) sample-weighted mean reading, m/s^2.
        n: samples in all its segments.
        members: indices into the segment list given to :func:`group_poses`.
    """

    mean_mps2: tuple[float, float, float]
    n: int
    members: tuple[int, ...]


def group_poses(
    segments: Sequence[StaticSegment], min_angle_deg: float = POSE_MERGE_DEG
) -> list[Pose]:
    """Merge segments whose gravity directions lie within ``min_angle_deg``."""
    if not segments:
        return []
    means = np.array([s.mean_mps2 for s in segments])
    labels = distinct_orientations(means, min_angle_deg)
    out = []
    for label in range(int(labels.max()) + 1):
        idx = np.flatnonzero(labels == label)
        n = np.array([segments[i].n for i in idx], dtype=float)
        mean = (means[idx] * n[:, None]).sum(axis=0) / n.sum()
        out.append(
            Pose(
                mean_mps2=tuple(float(v) for v in mean),
                n=int(n.sum()),
                members=tuple(int(i) for i in idx),
            )
        )
    return out
