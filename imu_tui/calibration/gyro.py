"""Gyro calibration from static poses joined by rotations (numpy only).

The model (interfaces.md, "Calibration file", format 2)::

    ω = M_g (ω_raw − b_g)        ω, ω_raw: (3,) rad/s; b_g: (3,) rad/s; M_g: (3, 3)

* Bias, from every static pose s (n_s samples, mean rate ω̄_s)::

      b_g = Σ_s n_s ω̄_s / Σ_s n_s

  (the Earth's rate, 7.3e-5 rad/s = 0.004 °/s, is left in: below a MEMS bias).

* Scale and misalignment (IMU-TK, Tedaldi et al. 2014): between two static poses
  k and k+1 the gravity direction u (calibrated accelerometer, unit, sensor frame)
  is a world-fixed vector seen from a turning body, ``du/dt = −ω × u``; integrating
  the calibrated gyro over the motion must carry u_k into u_{k+1}::

      ω̄_i  = M_g (½ (ω_raw,i + ω_raw,i+1) − b_g)           (trapezoid rate of step i)
      û    = Π_i exp(−[ω̄_i Δt_i]×) u_k                      (later steps on the left;
                                                              in blocks, see Rotation)
      r_k  = û − u_{k+1}                                     (3,), ≈ radians

* Whole turns (Ferraris): a motion that starts and ends in the same pose and turns
  N whole times (N = round(angle / 2π) of the start value) about an axis fixed in the
  board has ∫ω dt = 2πN n. About the vertical (the raw axis within
  ``TURN_AXIS_MAX_DEG`` of the measured gravity direction u, as on a table) the
  axis is known, n = s u, and the turn fixes a whole column of M_g, which gravity
  alone cannot see::

      r_j = M_g ∫(ω_raw − b_g) dt − s_j 2π N_j u_j           (3,), radians

  (s_j = ±1 the turn's sense); about another axis only its angle is known::

      r_j = |M_g ∫(ω_raw − b_g) dt| − 2π N_j                 (1,), radians

M_g (9 entries, a general 3×3 in the accelerometer's frame) minimises Σ |r|² by
Levenberg–Marquardt, started from the best of the eight diag(±1) (so a gyro
whose axes are wired opposite to the accelerometer's is found). The fit is kept
only when the rotations fix every entry: 1 mrad of error in a gravity direction
may move an entry by at most ``MAX_NOISE_GAIN``·1e-3 (sqrt(diag((JᵀJ)⁻¹)); well
spread rotations give 0.1–0.4, the six faces with three quarter turns about
diagonals 1.1); otherwise the block is bias-only and the reason
says which rotations to add. Quarter turns about the board's own axes (the
six-position tumble) are not enough: turns about y with gravity across y see the
tilts of the gyro's y axis towards x and towards z only as their difference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from imu_tui.calibration.fit import _levenberg_marquardt
from imu_tui.calibration.model import Calibration, GyroCalibration
from imu_tui.calibration.static import StaticSegment, covered, segment_of, window_mean_norm

#: a full fit is refused when 1 rad of direction error can move an entry by more than this
MAX_NOISE_GAIN = 2.0
#: a motion between two poses within TURN_SAME_POSE_DEG that turns more than TURN_MIN_DEG
#: is a whole turn; about the vertical when its raw axis is within TURN_AXIS_MAX_DEG of
#: it (a gyro's own misalignment, ~1°, tilts the raw axis; a turn on a table is vertical)
TURN_SAME_POSE_DEG = 10.0
TURN_MIN_DEG = 270.0
TURN_AXIS_MAX_DEG = 2.0
_FD_STEP = 1e-6  # finite-difference step of the Jacobian (matrix entries)
#: a still-window mean rate further than this from the median still rate is a turn
#: (a turn about the vertical leaves the accelerometer still), rad/s (1 °/s)
GYRO_STILL_RADPS = np.radians(1.0)


@dataclass(frozen=True)
class GyroCapture:
    """One capture for the gyro fit.

    Attributes:
        path: file name (for messages).
        t_s: (n,) s.
        accel_mps2: (n, 3) raw SI acceleration, m/s^2.
        gyro_radps: (n, 3) raw SI rate, rad/s (NaN without a gyro).
        segments: its static segments, in time order.
    """

    path: str
    t_s: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    segments: Sequence[StaticSegment]


#: steps are taken in blocks of about this long, s (one step at 100 Hz, ten at 1 kHz)
BLOCK_S = 0.01


@dataclass
class Rotation:
    """One motion between two static poses, ready for the residuals.

    The steps are taken in blocks of ``k`` (≈ ``BLOCK_S``); with the raw angle
    increments p_i = (½ (ω_raw,i + ω_raw,i+1) − b_g) Δt_i of a block, its rotation
    vector under M_g is, to second order in the block's angle (Baker–Campbell–
    Hausdorff; (M a) × (M b) = cof(M) (a × b), cof(M) = det(M) M⁻ᵀ)::

        φ_block = −M P1 + ½ cof(M) P2,   P1 = Σ_i p_i,   P2 = Σ_{i<j} p_j × p_i

    (the sign: a world-fixed vector turns by −ω Δt in the body). One step per block
    (k = 1) is the plain trapezoid, P2 = 0.

    Attributes:
        where: file and time span (for the report).
        u0, u1: (3,) unit gravity directions before and after (calibrated accel frame).
        p1, p2: (blocks, 3) the block sums P1 and P2 above, rad and rad².
        turn: (sense ±1 about u0, whole turns N, about the vertical) of a whole turn.
    """

    where: str
    u0: np.ndarray
    u1: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    turn: tuple[int, int, bool] | None = None

    @classmethod
    def from_samples(
        cls,
        where: str,
        t_s: np.ndarray,
        gyro_radps: np.ndarray,
        u0: np.ndarray,
        u1: np.ndarray,
        bias: np.ndarray,
    ) -> Rotation:
        """From the samples t_s (m+1,) s and gyro_radps (m+1, 3) rad/s of the motion,
        the gravity directions before (u0) and after (u1) and the gyro bias (3,)."""
        w = np.asarray(gyro_radps, dtype=float)
        t = np.asarray(t_s, dtype=float)
        p = (0.5 * (w[:-1] + w[1:]) - np.asarray(bias, dtype=float)) * np.diff(t)[:, None]
        k = max(1, int(round(BLOCK_S / float(np.median(np.diff(t)))))) if len(t) > 1 else 1
        pad = (-len(p)) % k  # zero increments: no turn, no change
        blocks = np.vstack([p, np.zeros((pad, 3))]).reshape(-1, k, 3)
        before = np.cumsum(blocks, axis=1) - blocks  # Σ_{i<j} p_i within the block
        p2 = np.cross(blocks, before).sum(axis=1)  # Σ_j p_j × Σ_{i<j} p_i
        return cls(where, _unit(np.asarray(u0, float)), _unit(np.asarray(u1, float)),
                   blocks.sum(axis=1), p2)  # fmt: skip

    @property
    def raw_rotation(self) -> np.ndarray:
        """∫(ω_raw − b) dt (3,), rad."""
        return self.p1.sum(axis=0)


@dataclass(frozen=True)
class MotionReport:
    """One motion between poses, as the output reports it (angles in degrees)."""

    where: str
    angle_deg: float  # the rotation angle with the block applied (bias only: M = I), deg
    turn: str  # "" | "turn" (a whole turn) | "vertical turn" (about the vertical)
    before_deg: float  # gravity misfit with the bias only (M = I), deg
    after_deg: float  # gravity misfit with the fit, deg


@dataclass
class GyroFit:
    """The gyro block and what it came from.

    Attributes:
        gyro: the block written to CAL.json.
        poses: static segments used for the bias.
        bias_spread_radps: (3,) std of the per-segment mean rates, rad/s.
        motions: the motions between poses with their misfits.
        turns: how many were whole turns about the vertical (Ferraris turns).
        reason: why the block is bias-only (empty for ``full``).
        gain: the worst noise gain of the full fit (inf when not tried).
    """

    gyro: GyroCalibration
    poses: int
    bias_spread_radps: np.ndarray
    motions: list[MotionReport] = field(default_factory=list)
    turns: int = 0
    reason: str = ""
    gain: float = float("inf")

    def summary(self) -> str:
        """Lines for the ``--calibrate`` output."""
        deg = np.degrees
        out = [
            f"gyro bias from {self.poses} still pose(s); spread between poses "
            + ", ".join(f"{v:.4f}" for v in deg(self.bias_spread_radps))
            + " deg/s"
        ]
        if self.motions:
            # a rejected fit (reason) is not applied: only the bias-only misfit is real
            what = "bias only (the fit rejected, below)" if self.reason else "bias only -> fit"
            out.append(
                f"gyro: {len(self.motions)} rotation(s) between poses ({self.turns} turn(s) "
                f"about the vertical); gravity misfit after each (deg), {what}:"
            )
            for m in self.motions:
                tag = f" {m.turn}" if m.turn else ""
                after = "" if self.reason else f" -> {m.after_deg:7.3f}"
                out.append(f"  {m.where}: {m.angle_deg:7.1f} deg{tag}: {m.before_deg:7.3f}{after}")
        if self.reason:
            out.append(f"gyro: bias-only ({self.reason})")
        else:
            out.append(f"gyro: full (scale and misalignment; noise gain {self.gain:.3g})")
        return "\n".join(out)


def split_turning(
    t_s: np.ndarray,
    accel_mps2: np.ndarray,
    gyro_radps: np.ndarray | None,
    segments: Sequence[StaticSegment],
    window_s: float = 0.5,
    min_duration_s: float = 1.0,
) -> list[StaticSegment]:
    """The still segments with the samples where the gyro turns cut out.

    A turn about the vertical leaves the accelerometer still; the gyro sees it.
    Window means (``window_s``) of the rate are compared with the median rate over
    the segments (≈ the bias); a sample covered by a window further than
    ``GYRO_STILL_RADPS`` from it is turning. What is left of a segment in runs of at
    least ``min_duration_s`` is kept. Without gyro data the segments come back as given.

    Args:
        t_s: (n,) s; accel_mps2: (n, 3) m/s^2; gyro_radps: (n, 3) rad/s or None.
        segments: from ``detect_static_segments`` on the same capture.
    """
    if gyro_radps is None or not segments:
        return list(segments)
    w_all = np.asarray(gyro_radps, dtype=float)
    b0 = np.empty(w_all.shape[1])  # the median rate over the segments, axis by axis
    for i in range(w_all.shape[1]):  # (one (n,) copy at a time, not an (n, 3) one)
        w_in = np.concatenate([w_all[s.start : s.stop, i] for s in segments])
        if not np.isfinite(w_in).all():
            return list(segments)
        b0[i] = np.median(w_in, overwrite_input=True)
    del w_in
    rate = 1.0 / float(np.median(np.diff(t_s), overwrite_input=True))
    w = max(2, int(round(window_s * rate)))
    if len(w_all) < w:
        return list(segments)
    # window i: [i, i+w), its mean rate less the bias (a NaN rate counts as turning)
    turning_win = window_mean_norm(w_all, w, b0, nan=1e9) > GYRO_STILL_RADPS
    # sample j is turning when a turning window covers it: windows j-w+1 .. j
    still = ~covered(turning_win, w)
    out = []
    for s in segments:
        ok = still[s.start : s.stop]
        if ok.all():
            out.append(s)
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        for r0, r1 in zip(edges[::2], edges[1::2], strict=True):
            s0, s1 = s.start + int(r0), s.start + int(r1)
            if s1 - s0 >= 2 and t_s[s1 - 1] - t_s[s0] >= min_duration_s:
                out.append(segment_of(t_s, accel_mps2, s0, s1))
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def gyro_bias(captures: Sequence[GyroCapture]) -> tuple[np.ndarray, np.ndarray, int]:
    """Sample-weighted mean rate over every static segment: (bias (3,) rad/s, spread of
    the segment means (3,) rad/s, segments used); segments with a NaN are left out."""
    means, weights = [], []
    for cap in captures:
        for s in cap.segments:
            w = cap.gyro_radps[s.start : s.stop]
            if len(w) and np.isfinite(w).all():
                means.append(w.mean(axis=0))
                weights.append(len(w))
    if not means:
        return np.full(3, np.nan), np.full(3, np.nan), 0
    m = np.array(means)
    n = np.array(weights, dtype=float)
    bias = (m * n[:, None]).sum(axis=0) / n.sum()
    spread = m.std(axis=0) if len(m) > 1 else np.zeros(3)
    return bias, spread, len(m)


def rotations_between_poses(
    captures: Sequence[GyroCapture], accel: Calibration, bias: np.ndarray
) -> list[Rotation]:
    """Every motion between consecutive static segments of one capture."""
    out = []
    for cap in captures:
        for s0, s1 in zip(cap.segments[:-1], cap.segments[1:], strict=True):
            lo, hi = s0.stop - 1, s1.start  # the last still sample .. the first one
            w = cap.gyro_radps[lo : hi + 1]
            if hi <= lo or not np.isfinite(w).all():
                continue
            u0 = accel.apply(np.asarray(s0.mean_mps2))
            u1 = accel.apply(np.asarray(s1.mean_mps2))
            where = f"{cap.path} t {s0.t_stop_s:.2f}-{s1.t_start_s:.2f} s"
            out.append(Rotation.from_samples(where, cap.t_s[lo : hi + 1], w, u0, u1, bias))
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]× for rows v (m, 3) -> (m, 3, 3)."""
    z = np.zeros(len(v))
    x, y, w = v.T
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def _rotations(phi: np.ndarray) -> np.ndarray:
    """exp([φ]×) per row φ (m, 3) -> (m, 3, 3) (Rodrigues)."""
    th = np.linalg.norm(phi, axis=1)
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(th) / safe)  # sin θ / θ
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(th)) / safe**2)  # (1 − cos θ)/θ²
    K = _skew(phi)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _product(R: np.ndarray) -> np.ndarray:
    """R_m ⋯ R_2 R_1 of a sequence (m, 3, 3), by pairwise reduction (log2 m matmuls)."""
    while len(R) > 1:
        if len(R) % 2:
            R = np.concatenate([R, np.eye(3)[None]])
        R = R[1::2] @ R[0::2]
    return R[0]


def _carried(M: np.ndarray, m: Rotation) -> np.ndarray:
    """û: u0 carried through the motion by the calibrated gyro (3,)."""
    phi = -(m.p1 @ M.T)  # −M P1 per block
    if m.p2.any():
        cof = np.linalg.det(M) * np.linalg.inv(M).T
        phi += 0.5 * (m.p2 @ cof.T)  # + ½ cof(M) P2
    return _product(_rotations(phi)) @ m.u0


def _residuals(p: np.ndarray, motions: list[Rotation]) -> np.ndarray:
    M = p.reshape(3, 3)
    r = []
    for m in motions:
        r.append(_carried(M, m) - m.u1)
        if m.turn is not None:
            sense, n, vertical = m.turn
            if vertical:
                r.append(M @ m.raw_rotation - sense * 2.0 * np.pi * n * m.u0)
            else:
                r.append([np.linalg.norm(M @ m.raw_rotation) - 2.0 * np.pi * n])
    return np.concatenate(r)


def _fun(p: np.ndarray, motions: list[Rotation]) -> tuple[np.ndarray, np.ndarray]:
    """Residuals and their forward-difference Jacobian w.r.t. the 9 entries of M_g."""
    r = _residuals(p, motions)
    J = np.empty((len(r), 9))
    for j in range(9):
        dp = p.copy()
        dp[j] += _FD_STEP
        J[:, j] = (_residuals(dp, motions) - r) / _FD_STEP
    return r, J


def _mark_turns(motions: list[Rotation], M0: np.ndarray) -> None:
    """Flag the whole turns: same pose at both ends, at least TURN_MIN_DEG."""
    cos_same = np.cos(np.radians(TURN_SAME_POSE_DEG))
    cos_axis = np.cos(np.radians(TURN_AXIS_MAX_DEG))
    for m in motions:
        rot = M0 @ m.raw_rotation
        angle = float(np.linalg.norm(rot))
        if m.u0 @ m.u1 < cos_same or np.degrees(angle) < TURN_MIN_DEG:
            continue
        along = float(rot @ m.u0) / angle
        n = max(1, int(round(angle / (2 * np.pi))))
        m.turn = (1 if along > 0 else -1, n, abs(along) >= cos_axis)


def _misfit_deg(M: np.ndarray, m: Rotation) -> float:
    c = float(np.clip(_carried(M, m) @ m.u1, -1.0, 1.0))
    return float(np.degrees(np.arccos(c)))


def fit_gyro(
    captures: Sequence[GyroCapture], accel: Calibration, max_iter: int = 50
) -> GyroFit | None:
    """The gyro block for ``accel``'s frame from the captures' poses and rotations.

    Args:
        captures: the captures with their static segments (time order).
        accel: the accelerometer calibration (gives the gravity directions).
        max_iter: Levenberg–Marquardt iterations at most.
    Returns:
        None when no capture has gyro data in its still poses; else the fit
        (``full`` when the rotations fix M_g, else ``bias-only`` with the reason).
    """
    bias, spread, n_poses = gyro_bias(captures)
    if n_poses == 0:
        return None
    rotations = rotations_between_poses(captures, accel, bias)
    return fit_rotations(bias, rotations, n_poses, spread, max_iter)


def fit_rotations(
    bias: np.ndarray,
    rotations: list[Rotation],
    poses: int = 1,
    spread: np.ndarray | None = None,
    max_iter: int = 50,
) -> GyroFit:
    """M_g from rotations between poses (and turns about the vertical), bias given.

    Args:
        bias: (3,) gyro bias, rad/s (already taken out of each rotation's ``q``).
        rotations: the motions; their ``turn`` is set here.
        poses, spread: still poses behind the bias and the spread of their means
            (for the report).
    """
    spread = np.zeros(3) if spread is None else spread
    bias_only = GyroFit(GyroCalibration("bias-only", tuple(bias)), poses, spread)
    motions = rotations
    if not motions:
        bias_only.reason = "no rotation between still poses within a capture"
        return bias_only
    # start: the diag(±1) that carries gravity best (a gyro wired opposite is found)
    starts = [np.diag([sx, sy, sz]).astype(float) for sx in (1, -1) for sy in (1, -1)
              for sz in (1, -1)]  # fmt: skip
    for m in motions:
        m.turn = None
    costs = [float(np.sum(_residuals(S.ravel(), motions) ** 2)) for S in starts]
    M0 = starts[int(np.argmin(costs))]
    _mark_turns(motions, M0)
    p, _, J, cost = _levenberg_marquardt(lambda q: _fun(q, motions), M0.ravel(), max_iter)
    M = p.reshape(3, 3)
    try:
        gain = float(np.max(np.sqrt(np.abs(np.diag(np.linalg.inv(J.T @ J))))))
    except np.linalg.LinAlgError:
        gain = float("inf")
    accepted = np.isfinite(cost) and np.isfinite(gain) and gain <= MAX_NOISE_GAIN
    applied = M if accepted else np.eye(3)  # a rejected fit is not applied: bias only
    reports = [
        MotionReport(
            m.where,
            float(np.degrees(np.linalg.norm(applied @ m.raw_rotation))),
            "" if m.turn is None else ("vertical turn" if m.turn[2] else "turn"),
            _misfit_deg(M0, m),
            _misfit_deg(M, m),
        )
        for m in motions
    ]
    n_turns = sum(m.turn is not None and m.turn[2] for m in motions)
    bias_only.motions, bias_only.turns, bias_only.gain = reports, n_turns, gain
    if not accepted:
        # (no note on the gyro's sense here: motions that fix no matrix fix no sign)
        bias_only.reason = (
            f"the {len(motions)} rotation(s) between poses do not fix scale and misalignment "
            f"(noise gain {gain:.3g} > {MAX_NOISE_GAIN:g}); quarter turns about "
            "the board's own axes alone leave each axis's tilt unseen: between still poses "
            "also turn it about a diagonal, or make one full turn about each of x, y and z "
            "held vertical (flat on a table, against an edge)"
        )
        return bias_only
    try:
        full = GyroCalibration("full", tuple(bias), M)
    except ValueError as exc:
        bias_only.reason = f"the fit gave no usable matrix ({exc})"
        return bias_only
    return GyroFit(full, poses, spread, reports, n_turns, "", gain)
