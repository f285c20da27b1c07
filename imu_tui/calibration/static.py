"""Static (still) segments in a capture, and grouping them into poses.

A sample is *still* when it lies in a window of ``w`` samples whose acceleration
standard deviation (largest over the three axes) is below ``threshold_mps2``. The
window is sized in samples, so the test means the same from 1 Hz to several kHz:
``w = max(MIN_WINDOW_SAMPLES, round(window_s · rate))`` (50 samples at least: the
0.5 s default at 100 Hz and above; 5 s at 10 Hz, 50 s at 1 Hz), never more than
the capture. A window of w samples of white noise σ has a standard deviation
s with w s²/σ² ~ χ²(w − 1), so with 50 samples s stays within 0.7–1.3 σ and one
outlier of 1 % of the windows cannot cross the threshold; with the 5 samples of
0.5 s at 10 Hz, s ranged 0.2–1.9 σ and long quiet captures read as motion.

By default the threshold adapts to the capture's own noise floor: 4 × the 10th
percentile of the window standard deviations, kept within [0.01, 0.5] m/s^2 (a
MEMS part at rest reads 0.005–0.15 m/s^2 of noise; a hand moving a board, far
more). Runs of still samples at least ``min_duration_s`` long, trimmed by half a
window at each end, are the static segments. Two poses with no moving sample
between them are cut apart (``_pieces``): at a time gap (a reconnect during a turn,
files joined end to end) and where the still windows on the two sides of a break read
gravity more than ``POSE_MERGE_DEG`` apart.

Memory and speed: the window statistics run per axis over blocks of
``BLOCK_SAMPLES`` (running sums relative to each block's start), so a capture of n
samples needs the (n − w + 1,) result and a few block buffers, never (n, 3)
temporaries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imu_tui.calibration.fit import distinct_orientations

MIN_WINDOW_SAMPLES = 50  # the still test's window is never shorter (unless the capture is)
BLOCK_SAMPLES = 1 << 13  # window statistics in blocks of this many windows (in cache)
AUTO_FACTOR = 4.0
AUTO_MIN_MPS2 = 0.01
AUTO_MAX_MPS2 = 0.5
# segments closer than this (gravity direction) are one pose, measured twice
POSE_MERGE_DEG = 3.0
# a time step longer than this and GAP_INTERVALS sample intervals splits a still run
# (a reconnect or a join: the poses on its two sides are not one)
GAP_S = 1.0
GAP_INTERVALS = 100.0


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

    Per axis, with the axis's mean m removed (x = a − m) and running sums S1, S2 of
    x and x² from the start of each block of windows::

        var_i = (S2[i + w] − S2[i]) / w − ((S1[i + w] − S1[i]) / w)²

    (population variance of samples [i, i + w)), clipped at 0 before the square root.

    Args:
        accel_mps2: (n, k) m/s^2 (k axes, usually 3).
        w: window length in samples (2 <= w <= n).
    Returns:
        (n − w + 1,) m/s^2; entry i covers samples [i, i + w).
    """
    if w < 2:
        raise ValueError(f"window must be >= 2 samples, got {w}")
    a = np.asarray(accel_mps2, dtype=float)
    a = a[:, None] if a.ndim == 1 else a
    n = a.shape[0]
    if n < w:
        raise ValueError(f"window of {w} samples is longer than the {n} samples")
    n_win = n - w + 1
    out = np.zeros(n_win)
    span = min(BLOCK_SAMPLES, n_win)
    x = np.empty(span + w - 1)  # one block of samples, centred
    c1 = np.empty(span + w)  # running sums from the block's start (c[0] = 0)
    c2 = np.empty(span + w)
    s1 = np.empty(span)
    s2 = np.empty(span)
    c1[0] = c2[0] = 0.0
    for col in range(a.shape[1]):
        col_mean = float(a[:, col].mean())  # centre first: the sums of squares lose no precision
        for i0 in range(0, n_win, span):
            i1 = min(n_win, i0 + span)
            m = i1 - i0  # windows in this block, covering samples [i0, i1 + w − 1)
            xb = x[: m + w - 1]
            np.subtract(a[i0 : i1 + w - 1, col], col_mean, out=xb)
            np.cumsum(xb, out=c1[1 : m + w])
            np.multiply(xb, xb, out=xb)
            np.cumsum(xb, out=c2[1 : m + w])
            d1, d2 = s1[:m], s2[:m]
            np.subtract(c1[w : m + w], c1[:m], out=d1)  # S1 of window i
            np.subtract(c2[w : m + w], c2[:m], out=d2)  # S2 of window i
            d1 /= w
            d1 *= d1  # (S1 / w)²
            d2 /= w
            d2 -= d1  # S2 / w − (S1 / w)²
            np.maximum(out[i0:i1], d2, out=out[i0:i1])  # largest over the axes (and >= 0)
    return np.sqrt(out, out=out)


def auto_threshold(wstd: np.ndarray) -> float:
    """The default still threshold from window standard deviations, m/s^2."""
    if len(wstd) == 0:
        return AUTO_MIN_MPS2
    floor = float(np.percentile(wstd, 10))
    return float(np.clip(AUTO_FACTOR * floor, AUTO_MIN_MPS2, AUTO_MAX_MPS2))


def _rate(t_s: np.ndarray) -> float:
    """1 / median Δt of the stamps (Hz); the Δt are partitioned in place (no copy)."""
    dt = np.diff(t_s)
    if len(dt) == 0:
        raise ValueError("t_s must hold at least 2 increasing times")
    median = float(np.median(dt, overwrite_input=True))
    if not median > 0:
        raise ValueError("t_s must hold at least 2 increasing times")
    return 1.0 / median


def window_samples(window_s: float, rate_hz: float, n: int) -> int:
    """The still test's window in samples: ``round(window_s · rate_hz)``, at least
    ``MIN_WINDOW_SAMPLES`` (and 2), at most ``n`` (the whole capture)."""
    return int(min(max(MIN_WINDOW_SAMPLES, 2, round(window_s * rate_hz)), max(n, 2)))


def still_mask(
    t_s: np.ndarray,
    accel_mps2: np.ndarray,
    window_s: float = 0.5,
    threshold_mps2: float | None = None,
    rate_hz: float | None = None,
) -> tuple[np.ndarray, float]:
    """Per-sample still flag (n,) bool and the threshold used (m/s^2).

    ``rate_hz``: the sample rate (Hz) sizing the window; None: 1 / the median Δt of
    ``t_s``. The window is :func:`window_samples` samples long."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    ok, w, thr = still_windows(t, a, window_s, threshold_mps2, rate_hz)
    if not len(ok):
        return np.zeros(len(a), dtype=bool), thr
    return covered(ok, w), thr


def still_windows(
    t_s: np.ndarray,
    accel_mps2: np.ndarray,
    window_s: float,
    threshold_mps2: float | None,
    rate_hz: float | None,
) -> tuple[np.ndarray, int, float]:
    """The window test under :func:`still_mask`: per window [i, i + w) whether its std
    is below the threshold (n − w + 1,) bool, the window w (samples), the threshold
    (m/s^2). Fewer samples than a window: no windows."""
    a = np.asarray(accel_mps2, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) != len(t_s):
        raise ValueError(f"accel_mps2 must be (n, 3) with n = len(t_s); got {a.shape}")
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0 s, got {window_s}")
    n = len(a)
    w = window_samples(window_s, _rate(t_s) if rate_hz is None else rate_hz, n)
    if n < w:  # (fewer than 2 samples)
        thr = AUTO_MIN_MPS2 if threshold_mps2 is None else float(threshold_mps2)
        return np.zeros(max(n - w + 1, 0), dtype=bool), w, thr
    s = window_std(a, w)
    thr = auto_threshold(s) if threshold_mps2 is None else float(threshold_mps2)
    ok = s < thr
    del s
    return ok, w, thr


def covered(flags: np.ndarray, w: int) -> np.ndarray:
    """Per sample (n = len(flags) + w − 1,) bool: some flagged window [i, i + w) covers
    it. Each run of flagged windows [r0, r1) covers samples [r0, r1 − 1 + w); the runs
    open at sample j are counted with one int32 running sum (no (n,) index arrays)."""
    n = len(flags) + w - 1
    edges = np.flatnonzero(np.diff(flags.view(np.int8), prepend=0, append=0))
    starts, stops = edges[::2], edges[1::2] + (w - 1)
    opened = np.zeros(n + 1, dtype=np.int32)
    opened[starts] += 1  # run starts are distinct, and so are their (shifted) ends
    opened[stops] -= 1
    np.cumsum(opened, out=opened)
    return opened[:n] > 0


def window_mean_norm(x: np.ndarray, w: int, offset: np.ndarray, nan: float) -> np.ndarray:
    """|mean of (x − offset) over each window of ``w`` samples| (norm over the axes).

    Args:
        x: (n, k) samples (e.g. the gyro rate, rad/s); offset: (k,) subtracted first;
        nan: the value a NaN sample counts as (after the offset).
        w: window length (1 <= w <= n).
    Returns:
        (n − w + 1,); entry i covers samples [i, i + w). Per axis over blocks of
        ``BLOCK_SAMPLES`` windows with running sums from each block's start.
    """
    n, k = x.shape
    n_win = n - w + 1
    out = np.zeros(n_win)
    span = min(BLOCK_SAMPLES, n_win)
    xb = np.empty(span + w - 1)
    c = np.empty(span + w)
    m = np.empty(span)
    c[0] = 0.0
    for col in range(k):
        for i0 in range(0, n_win, span):
            i1 = min(n_win, i0 + span)
            cnt = i1 - i0
            d = xb[: cnt + w - 1]
            np.subtract(x[i0 : i1 + w - 1, col], offset[col], out=d)
            np.nan_to_num(d, copy=False, nan=nan)
            np.cumsum(d, out=c[1 : cnt + w])
            mb = m[:cnt]
            np.subtract(c[w : cnt + w], c[:cnt], out=mb)
            mb /= w  # window mean of axis col
            mb *= mb
            out[i0:i1] += mb
    return np.sqrt(out, out=out)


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
    rate = _rate(t) if len(t) > 1 else 1.0
    ok, w, _ = still_windows(t, a, window_s, threshold_mps2, rate)
    still = covered(ok, w) if len(ok) else np.zeros(len(a), dtype=bool)
    # half a window (as round(window_s · rate / 2) when the window is not lengthened)
    trim = max(int(round(window_s * rate / 2)), window_samples(window_s, rate, len(a)) // 2)
    gap_s = max(GAP_S, GAP_INTERVALS / rate)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    out = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        for s0, s1, trim0, trim1 in _pieces(t, a, ok, w, int(start), int(stop), gap_s):
            # trim the edges unless the piece touches the capture's own ends or a gap
            s0 += trim if trim0 and s0 > 0 else 0
            s1 -= trim if trim1 and s1 < len(a) else 0
            if s1 - s0 < 2 or t[s1 - 1] - t[s0] < min_duration_s:
                continue
            out.append(segment_of(t, a, int(s0), int(s1)))
    return out


def _pieces(
    t: np.ndarray, a: np.ndarray, ok: np.ndarray, w: int, start: int, stop: int, gap_s: float
) -> list[tuple[int, int, bool, bool]]:
    """The still run of samples [start, stop) cut where two poses meet with no moving
    sample between them: (s0, s1, trim at s0, trim at s1) per piece.

    - A time gap (Δt > ``gap_s``: a reconnect, a paused or joined recording) cuts
      between its two samples (no trim: the windows on each side were still).
    - A break in the still windows (windows [u0, u1) not still although the samples
      around them are all covered) where the window before (u0 − 1) and the window
      after (u1) read gravity more than ``POSE_MERGE_DEG`` apart cuts at the middle
      of the break (trimmed like any other edge): the board jumped from one pose to
      another (a turn cut out, or parts of a capture joined end to end).
    """
    cuts: list[tuple[int, bool]] = []  # (first sample of the next piece, trimmed)
    gaps = np.flatnonzero(np.diff(t[start:stop]) > gap_s) + start + 1
    cuts += [(int(j), False) for j in gaps]
    hi = stop - w + 1  # the run's windows are [start, hi); the first and last are still
    if hi - start > 2:
        quiet = ~ok[start:hi]
        e = np.flatnonzero(np.diff(quiet.view(np.int8), prepend=0, append=0)) + start
        for u0, u1 in zip(e[::2], e[1::2], strict=True):
            before = a[u0 - 1 : u0 - 1 + w].mean(axis=0)
            after = a[u1 : u1 + w].mean(axis=0)
            cos = float(before @ after) / max(
                float(np.linalg.norm(before) * np.linalg.norm(after)), 1e-300
            )
            if cos < np.cos(np.radians(POSE_MERGE_DEG)):  # another pose
                mid = (int(u0) - 1 + w + int(u1)) // 2
                if not any(abs(mid - j) < w for j, _ in cuts):  # (a gap cut it already)
                    cuts.append((mid, True))
    cuts.sort()
    out = []
    s0, trim0 = start, True
    for j, trimmed in cuts:
        out.append((s0, j, trim0, trimmed))
        s0, trim0 = j, trimmed
    out.append((s0, stop, trim0, True))
    return out


def segment_of(t_s: np.ndarray, accel_mps2: np.ndarray, s0: int, s1: int) -> StaticSegment:
    """The StaticSegment of samples [s0, s1) (s1 − s0 >= 2) of t_s (n,), accel_mps2 (n, 3)."""
    seg = accel_mps2[s0:s1]
    half = (s1 - s0) // 2
    drift = float(np.max(np.abs(seg[:half].mean(axis=0) - seg[half:].mean(axis=0))))
    mean = seg.mean(axis=0)
    return StaticSegment(
        start=int(s0),
        stop=int(s1),
        t_start_s=float(t_s[s0]),
        t_stop_s=float(t_s[s1 - 1]),
        mean_mps2=tuple(float(v) for v in mean),
        std_mps2=_axis_std(seg, mean),
        drift_mps2=drift,
    )


def _axis_std(seg: np.ndarray, mean: np.ndarray) -> tuple[float, float, float]:
    """Population standard deviation per column of ``seg`` (m, 3) about ``mean`` (3,),
    one column at a time (one (m,) temporary, not an (m, 3) one)."""
    out = []
    for j in range(seg.shape[1]):
        d = seg[:, j] - mean[j]
        np.multiply(d, d, out=d)
        out.append(float(np.sqrt(d.mean())))
    return (out[0], out[1], out[2])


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
