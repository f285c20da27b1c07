"""Accelerometer calibration fits from static pose means (algorithms.md section 6).

Every fit takes the mean SI reading of each static pose, ``poses`` (k, 3) in
m/s^2, and returns a :class:`Calibration` for ``a = M (a_raw − b)``:

* ``fit_bias_only``: one flat orientation; gravity assumed on the up axis::

      b = m − g·s·e_up        (s = ±1 the sign of the up axis, M = I)

* ``fit_six_position``: ± each axis up; per axis i::

      b_i = (up_i + down_i) / 2,   scale_i = (up_i − down_i) / (2 g),   M = diag(1/scale)

  then refined by least squares on ``|M (m_k − b)| = g`` (M diagonal), which
  removes the small-tilt error of the textbook formula (a pose 3° off vertical
  reads g cos 3° on its axis);

* ``fit_full``: ≥ 9 distinct orientations; ``M = T`` upper triangular
  (misalignment × scale, Tedaldi et al. 2014's convention: a general 3×3 T is
  only defined up to a rotation R, since |R T d| = |T d|, so T is taken as the
  triangular factor) and ``b`` by least squares on::

      r_k(T, b) = |T (m_k − b)| − g  →  min Σ r_k²

  started from an algebraic ellipsoid fit (linear least squares on
  ``mᵀ A m + 2 cᵀ m = 1``) and refined by Levenberg–Marquardt.

A fit from too few or too similar orientations raises DataError with what to
capture next.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from imu_tui.calibration.model import STANDARD_GRAVITY, Calibration
from imu_tui.errors import DataError

AXES = "xyz"
# nearest-axis tilt allowed for a pose that stands for "±axis up"
SIX_POSITION_MAX_TILT_DEG = 25.0
BIAS_ONLY_MAX_TILT_DEG = 10.0
# two poses closer than this (angle between their gravity directions) are "the same"
DISTINCT_MIN_ANGLE_DEG = 15.0
FULL_MIN_ORIENTATIONS = 9
# a pose must read |a| within this fraction of g before calibration (units sanity)
NORM_TOLERANCE = 0.3
# refuse a full fit when 1 mg of pose error can move a parameter by more than this (mg)
MAX_NOISE_GAIN = 30.0


def _poses(poses: np.ndarray, gravity: float, *, min_rows: int = 1) -> np.ndarray:
    if not gravity > 0:
        raise ValueError(f"gravity must be > 0 m/s^2, got {gravity}")
    m = np.atleast_2d(np.asarray(poses, dtype=float))
    if m.ndim != 2 or m.shape[1] != 3:
        raise ValueError(f"poses must have shape (k, 3), got {np.shape(poses)}")
    if not np.all(np.isfinite(m)):
        raise DataError("calibration: a pose mean is not finite (a missing axis in the data?)")
    if len(m) < min_rows:
        raise DataError(f"calibration: {len(m)} pose(s) given, need at least {min_rows}")
    norms = np.linalg.norm(m, axis=1)
    for k, n in enumerate(norms):
        if abs(n - gravity) > NORM_TOLERANCE * gravity:
            raise DataError(
                f"calibration: pose {k + 1} reads |a| = {n:.4g} m/s^2, not near g = {gravity:g}"
                " (wrong units or --sensor profile, or the board was moving?)"
            )
    return m


def _tilt_deg(v: np.ndarray) -> tuple[int, int, float]:
    """Nearest axis of direction v: (axis index, sign ±1, angle to it in degrees)."""
    i = int(np.argmax(np.abs(v)))
    sign = 1 if v[i] > 0 else -1
    cos = abs(v[i]) / np.linalg.norm(v)
    return i, sign, float(np.degrees(np.arccos(min(1.0, cos))))


def axis_label(i: int, sign: int) -> str:
    """``+x``, ``-z``, ... for an axis index and a sign."""
    return f"{'+' if sign > 0 else '-'}{AXES[i]}"


def _directions() -> list[tuple[str, np.ndarray]]:
    """Candidate orientations to suggest: the 6 axes up, then the 8 corners up."""
    out = [(f"{axis_label(i, s)} up", s * np.eye(3)[i]) for i in range(3) for s in (1, -1)]
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                v = np.array([sx, sy, sz]) / np.sqrt(3.0)
                name = "".join(axis_label(i, s) for i, s in enumerate((sx, sy, sz)))
                out.append((f"corner {name} up", v))
    return out


def suggest_next(poses: np.ndarray, n: int = 4, min_angle_deg: float = 45.0) -> list[str]:
    """Up to ``n`` orientations (axis or corner up) that no pose comes within
    ``min_angle_deg`` of: what to capture next."""
    m = np.atleast_2d(np.asarray(poses, dtype=float))
    u = m / np.linalg.norm(m, axis=1, keepdims=True) if len(m) else m
    cos_min = np.cos(np.radians(min_angle_deg))
    cands = [
        (np.max(u @ v) if len(u) else -1.0, k, name) for k, (name, v) in enumerate(_directions())
    ]
    # the least covered first (axes before corners on ties)
    missing = sorted((c, k, name) for c, k, name in cands if c < cos_min)
    return [name for _, _, name in missing[:n]]


def missing_axis_poses(
    poses: np.ndarray, max_tilt_deg: float = SIX_POSITION_MAX_TILT_DEG
) -> list[str]:
    """The ``±axis up`` orientations (+x, −x, +y, −y, +z, −z order) that no pose comes
    within ``max_tilt_deg`` of: what a six-position fit still lacks."""
    m = np.atleast_2d(np.asarray(poses, dtype=float))
    u = m / np.linalg.norm(m, axis=1, keepdims=True) if len(m) else m
    cos_min = np.cos(np.radians(max_tilt_deg))
    return [name for name, v in _directions()[:6] if not (len(u) and np.max(u @ v) >= cos_min)]


def distinct_orientations(
    poses: np.ndarray, min_angle_deg: float = DISTINCT_MIN_ANGLE_DEG
) -> np.ndarray:
    """Cluster label (k,) int per pose: poses whose gravity directions lie within
    ``min_angle_deg`` of a cluster's first pose share its label (greedy, in order)."""
    m = np.atleast_2d(np.asarray(poses, dtype=float))
    u = m / np.linalg.norm(m, axis=1, keepdims=True)
    cos_min = np.cos(np.radians(min_angle_deg))
    labels = np.full(len(u), -1, dtype=int)
    heads: list[int] = []
    for k in range(len(u)):
        for label, h in enumerate(heads):
            if u[k] @ u[h] >= cos_min:
                labels[k] = label
                break
        else:
            labels[k] = len(heads)
            heads.append(k)
    return labels


def _finish(
    kind: str,
    bias: np.ndarray,
    matrix: np.ndarray,
    poses: np.ndarray,
    gravity: float,
    source_files: Sequence[str],
    orientations: int,
) -> Calibration:
    cal = Calibration(
        kind=kind,
        bias=tuple(bias),
        matrix=matrix,
        gravity_mps2=gravity,
        orientations=orientations,
        source_files=tuple(source_files),
    )
    r = cal.residuals(poses)
    return replace(cal, residual_rms_mps2=float(np.sqrt(np.mean(r**2))))


def fit_bias_only(
    pose: np.ndarray,
    gravity: float = STANDARD_GRAVITY,
    source_files: Sequence[str] = (),
) -> Calibration:
    """Bias from one flat orientation (gravity assumed along the up axis).

    Args:
        pose: (3,) mean reading of the pose, or (n, 3) samples of it (averaged), m/s^2.
        gravity: local gravity magnitude, m/s^2.
    Raises:
        DataError: the board is tilted more than 10° from the nearest axis.
    """
    m = np.asarray(pose, dtype=float)
    m = m.mean(axis=0) if m.ndim == 2 else m
    m = _poses(m, gravity)[0]
    i, sign, tilt = _tilt_deg(m)
    if tilt > BIAS_ONLY_MAX_TILT_DEG:
        raise DataError(
            f"calibration: the board is tilted {tilt:.1f} deg from {axis_label(i, sign)} up; "
            f"a bias-only fit needs one axis vertical (within {BIAS_ONLY_MAX_TILT_DEG:g} deg)"
        )
    up = np.zeros(3)
    up[i] = sign * gravity
    return _finish("bias-only", m - up, np.eye(3), m[None, :], gravity, source_files, 1)


def fit_six_position(
    poses: np.ndarray,
    gravity: float = STANDARD_GRAVITY,
    source_files: Sequence[str] = (),
) -> Calibration:
    """Bias and scale per axis from the ±x, ±y, ±z up poses (extra poses only
    count in the residual).

    Args:
        poses: (k, 3) mean reading per pose, m/s^2, k >= 6, in any order.
        gravity: local gravity magnitude, m/s^2.
    Raises:
        DataError: an axis has no pose pointing up or down within 25°; says which to capture.
    """
    m = _poses(poses, gravity)
    up = np.empty(3)
    down = np.empty(3)
    missing = []
    cos_max = np.cos(np.radians(SIX_POSITION_MAX_TILT_DEG))
    norms = np.linalg.norm(m, axis=1)
    for i in range(3):
        for sign, store in ((1, up), (-1, down)):
            k = int(np.argmax(sign * m[:, i]))
            if sign * m[k, i] < cos_max * norms[k]:
                missing.append(axis_label(i, sign))
            store[i] = m[k, i]
    if missing:
        raise DataError(
            "calibration: a six-position fit needs a still pose with each axis up and down; "
            f"missing: {', '.join(missing)} (capture the board with "
            + ", ".join(f"its {a} axis pointing up" for a in missing)
            + f", within {SIX_POSITION_MAX_TILT_DEG:g} deg)"
        )
    bias = (up + down) / 2.0
    scale = (up - down) / (2.0 * gravity)
    # the textbook values assume each pose exactly vertical; refine bias and scale
    # by least squares on |diag(1/scale) (m_k − b)| = g over all poses (a tilted
    # pose then counts at its true angle; exact data stay exact)
    p, _, _, cost = _levenberg_marquardt(
        lambda q: _diagonal_residual(q, m, gravity), np.concatenate([1.0 / scale, bias]), 50
    )
    if np.isfinite(cost) and np.all(p[:3] > 0):
        scale, bias = 1.0 / p[:3], p[3:]
    n_orient = int(distinct_orientations(m).max() + 1)
    return _finish("six-position", bias, np.diag(1.0 / scale), m, gravity, source_files, n_orient)


def _levenberg_marquardt(fun, p: np.ndarray, max_iter: int):
    """Minimise |r(p)|² where ``fun(p) -> (r, J)``; returns (p, r, J, cost)."""
    r, J = fun(p)
    cost = r @ r
    mu = 1e-3
    for _ in range(max_iter):
        JTJ = J.T @ J
        # (LM) (JᵀJ + μ diag(JᵀJ)) δ = −Jᵀ r
        damp = JTJ + mu * np.diag(np.diag(JTJ) + 1e-300)
        try:
            delta = -np.linalg.solve(damp, J.T @ r)
        except np.linalg.LinAlgError:
            break
        r_new, J_new = fun(p + delta)
        cost_new = r_new @ r_new
        if cost_new <= cost:
            small = np.max(np.abs(delta) / (np.abs(p) + 1.0)) < 1e-15
            p, r, J, cost = p + delta, r_new, J_new, cost_new
            mu = max(mu / 10.0, 1e-12)
            if small or cost == 0.0:
                break
        else:
            mu *= 10.0
            if mu > 1e12:
                break
    return p, r, J, cost


def _diagonal_residual(p: np.ndarray, m: np.ndarray, g: float) -> tuple[np.ndarray, np.ndarray]:
    """r (k,) = |k ⊙ (m − b)| − g and J (k, 6) w.r.t. p = [k (3), b (3)]."""
    k, b = p[:3], p[3:]
    d = m - b
    u = d * k
    nu = np.linalg.norm(u, axis=1)
    J = np.empty((len(m), 6))
    J[:, :3] = u * d / nu[:, None]  # ∂|u|/∂k_i = u_i d_i / |u|
    J[:, 3:] = -u * k / nu[:, None]  # ∂|u|/∂b_i = −u_i k_i / |u|
    return nu - g, J


# ---- full fit ------------------------------------------------------------------------
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _pack(T: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([T[i, j] for i, j in _UPPER] + list(b))


def _unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T = np.zeros((3, 3))
    for v, (i, j) in zip(p[:6], _UPPER, strict=True):
        T[i, j] = v
    return T, p[6:].copy()


def _residual_jacobian(p: np.ndarray, m: np.ndarray, g: float) -> tuple[np.ndarray, np.ndarray]:
    """r (k,) = |T (m − b)| − g and its Jacobian J (k, 9) w.r.t. p = [T upper, b]."""
    T, b = _unpack(p)
    d = m - b  # (k, 3)
    u = d @ T.T  # (k, 3)  u_k = T d_k
    nu = np.linalg.norm(u, axis=1)  # |u_k|
    r = nu - g
    J = np.empty((len(m), 9))
    for c, (i, j) in enumerate(_UPPER):
        J[:, c] = u[:, i] * d[:, j] / nu  # ∂|u|/∂T_ij = u_i d_j / |u|
    J[:, 6:] = -(u @ T) / nu[:, None]  # ∂|u|/∂b = −Tᵀ u / |u|
    return r, J


def _ellipsoid_start(m: np.ndarray, g: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Algebraic ellipsoid fit: (m − b)ᵀ A (m − b) = g², A = Tᵀ T, T = chol(A)ᵀ."""
    x, y, z = m.T
    D = np.column_stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z])
    coef, *_ = np.linalg.lstsq(D, np.ones(len(m)), rcond=None)
    A0 = np.array(
        [[coef[0], coef[3], coef[4]], [coef[3], coef[1], coef[5]], [coef[4], coef[5], coef[2]]]
    )
    try:
        b = -np.linalg.solve(A0, coef[6:])
        scale = 1.0 + b @ A0 @ b  # (m−b)ᵀ A0 (m−b) = 1 + bᵀ A0 b
        A = A0 * g * g / scale
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return None
    if not (scale > 0 and np.all(np.isfinite(L))):
        return None
    return L.T, b


def fit_full(
    poses: np.ndarray,
    gravity: float = STANDARD_GRAVITY,
    source_files: Sequence[str] = (),
    max_iter: int = 100,
) -> Calibration:
    """Full model ``a = T (m − b)``, T upper triangular with a positive diagonal.

    Args:
        poses: (k, 3) mean reading per pose, m/s^2, from >= 9 distinct orientations
            spread over the sphere.
        gravity: local gravity magnitude, m/s^2.
        max_iter: Levenberg–Marquardt iterations at most.
    Raises:
        DataError: too few distinct orientations, or ones too similar to fix all 9
            parameters (the message lists orientations to capture next).
    """
    m = _poses(poses, gravity)
    labels = distinct_orientations(m)
    n_orient = int(labels.max() + 1)
    if n_orient < FULL_MIN_ORIENTATIONS:
        nxt = ", ".join(suggest_next(m, n=FULL_MIN_ORIENTATIONS - n_orient + 1))
        raise DataError(
            f"calibration: {n_orient} distinct orientation(s) (poses closer than "
            f"{DISTINCT_MIN_ANGLE_DEG:g} deg count once); a full fit needs "
            f"{FULL_MIN_ORIENTATIONS}; capture next: {nxt}"
        )
    start = _ellipsoid_start(m, gravity)
    if start is None:
        T0, b0 = np.eye(3), np.zeros(3)
    else:
        T0, b0 = start
    p, r, J, cost = _levenberg_marquardt(
        lambda q: _residual_jacobian(q, m, gravity), _pack(T0, b0), max_iter
    )
    # identifiability: how far a unit error in the pose means moves the parameters,
    # sqrt(diag((JᵀJ)⁻¹)) with the T entries times g (both then in m/s^2 per m/s^2)
    try:
        gain = np.sqrt(np.abs(np.diag(np.linalg.inv(J.T @ J))))
        gain[:6] *= gravity
        worst = float(np.max(gain)) if np.all(np.isfinite(gain)) else np.inf
    except np.linalg.LinAlgError:
        worst = np.inf
    if not np.isfinite(cost) or not worst <= MAX_NOISE_GAIN:
        nxt = ", ".join(suggest_next(m)) or "orientations between the ones captured"
        raise DataError(
            f"calibration: the {n_orient} orientations are too similar to fix a full fit "
            f"(1 mg of noise in a pose would move it by {worst:.3g} mg); spread them over "
            f"the sphere, capture next: {nxt}"
        )
    T, b = _unpack(p)
    signs = np.sign(np.diag(T))  # T and −T fit alike; keep a positive diagonal
    T = T * signs[:, None]
    return _finish("full", b, T, m, gravity, source_files, n_orient)


def triangular_equivalent(T: np.ndarray) -> np.ndarray:
    """The upper-triangular, positive-diagonal U with |U d| = |T d| for all d
    (T = Q U): what ``fit_full`` can recover of a general misalignment-scale T."""
    _, U = np.linalg.qr(np.asarray(T, dtype=float))
    return U * np.sign(np.diag(U))[:, None]


def held_out_residuals(
    kind: str, pose_samples: Sequence[np.ndarray], gravity: float = STANDARD_GRAVITY
) -> np.ndarray:
    """Per pose, the residual ``|a| − g`` on samples the fit did not see (m/s^2, (k,)).

    Each pose's samples are cut in halves; the ``kind`` fit from the first halves
    of every pose is applied to the mean of each second half, and the other way
    round; the result is the RMS of the two. Unlike the in-sample residual (0 by
    construction when the poses are as many as the parameters, six-position from
    six poses) it shows noise, drift and a board that moved.

    Args:
        kind: ``bias-only`` | ``six-position`` | ``full``.
        pose_samples: per pose an (n_i, 3) array of readings, m/s^2, n_i >= 2.
    Raises:
        DataError: a half-data fit failed (too few samples, or the fit itself).
    """
    fits = {"six-position": fit_six_position, "full": fit_full}
    halves = []
    for s in pose_samples:
        a = np.asarray(s, dtype=float)
        if len(a) < 2:
            raise DataError("calibration: a pose with fewer than 2 samples has no held-out half")
        halves.append((a[: len(a) // 2].mean(axis=0), a[len(a) // 2 :].mean(axis=0)))
    out = np.empty((2, len(halves)))
    for h in (0, 1):
        seen = np.array([p[h] for p in halves])
        unseen = np.array([p[1 - h] for p in halves])
        try:
            cal = (
                fit_bias_only(seen[0], gravity)
                if kind == "bias-only"
                else fits[kind](seen, gravity)
            )
        except ValueError as exc:
            raise DataError(f"calibration: the half-data {kind} fit failed ({exc})") from None
        out[h] = cal.residuals(unseen)
    return np.sqrt(np.mean(out**2, axis=0))
