"""One pure filter step with a fading policy (algorithms.md sections 1–2).

Per step, in this order (λk needs yk):

1. ``x⁻ = Φ x + B u``                                  (prediction of the state)
2. ``z = y − H x⁻``                                     (8) innovation
3. update the C0 estimate with z                        (11)–(14) or a variant
4. ``M = H Φ P Φᵀ Hᵀ``, ``N = C0 − H G Q Gᵀ Hᵀ − β R``  (16), (17)
5. λ from the policy, clipped to λ_max                   (15), (18)
6. ``P⁻ = λ Φ P Φᵀ + G Q Gᵀ``                           (7)
7. ``K = P⁻ Hᵀ S⁻¹`` with ``S = H P⁻ Hᵀ + R``, ``x = x⁻ + K z``,
   ``P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ`` (Joseph form: the gain is deliberately
   not optimal when λ > 1), then symmetrised.
8. diagnostics x, λ, K, z, S, NIS = zᵀ S⁻¹ z.

Guards: the adaptive policies use λ = 1 for the first ``warmup`` measurement
steps; when trace(M) ≤ ``M_EPS`` · trace(R) they hold λ(k−1); algorithm 1 uses the
pseudo-inverse of M, so a singular M (m > 1) does not crash it.

Predict-only steps (``has_meas=False`` or ``y=None``): step 1 and
``P⁻ = Φ P Φᵀ + G Q Gᵀ`` (no fading: there is no measurement to discount old ones
against); C0 and λ(k−1) are held; diagnostics are NaN. A measurement with a NaN
is skipped: the whole state is held and the diagnostics are NaN (``skipped``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .policies import (
    C0_FORGET,
    C0_THESIS,
    C0_WINDOW,
    M_EPS,
    POLICY_AFKF1,
    POLICY_FFKF,
    POLICY_KF,
    FilterConfig,
)

__all__ = ["Diagnostics", "FilterState", "init_state", "step", "run_steps"]


@dataclass(frozen=True)
class FilterState:
    """Everything a filter carries from one step to the next.

    Attributes:
        x: (n,) state estimate (posterior).
        P: (n, n) its covariance (posterior).
        lam: λ(k−1), the fading factor of the last measurement step (1 at start).
        D1: (m, m) and D2: scalar, the C0 accumulators of thesis/forget/hybrid.
        n_updates: number of measurement updates done (for the warm-up).
        wbuf: (W, m, m) ring buffer of z zᵀ (``window:W``; W = 1 otherwise).
        wpos: next slot of the ring; wcount: filled slots; wsum: (m, m) their sum.
    """

    x: np.ndarray
    P: np.ndarray
    lam: float
    D1: np.ndarray
    D2: float
    n_updates: int
    wbuf: np.ndarray
    wpos: int
    wcount: int
    wsum: np.ndarray


@dataclass(frozen=True)
class Diagnostics:
    """Per-step output: x (n,), λ, K (n, m), z (m,), S (m, m), NIS = zᵀ S⁻¹ z.

    ``skipped`` is True when a NaN measurement was skipped (state held).
    Without a measurement (predict-only or skipped) λ, K, z, S and NIS are NaN.
    """

    x: np.ndarray
    lam: float
    K: np.ndarray
    z: np.ndarray
    S: np.ndarray
    nis: float
    skipped: bool = False


def init_state(x0: np.ndarray, P0: np.ndarray, m: int, config: FilterConfig) -> FilterState:
    """Initial state: x0 (n,), P0 (n, n), measurement size m; λ(0) = 1, D1 = D2 = 0."""
    x0 = np.array(x0, dtype=float).reshape(-1)
    n = x0.shape[0]
    P0 = np.array(P0, dtype=float)
    if P0.shape != (n, n):
        raise ValueError(f"P0: must have shape ({n}, {n}), got {P0.shape}")
    if not np.all(np.isfinite(P0)) or np.any(np.linalg.eigvalsh((P0 + P0.T) / 2) < -1e-12):
        raise ValueError("P0: must be a finite symmetric positive semi-definite matrix")
    w = config.c0_spec.window
    return FilterState(
        x=x0,
        P=P0,
        lam=1.0,
        D1=np.zeros((m, m)),
        D2=0.0,
        n_updates=0,
        wbuf=np.zeros((w, m, m)),
        wpos=0,
        wcount=0,
        wsum=np.zeros((m, m)),
    )


def _nan_diag(x: np.ndarray, n: int, m: int, skipped: bool) -> Diagnostics:
    nan = float("nan")
    return Diagnostics(
        x=x.copy(),
        lam=nan,
        K=np.full((n, m), nan),
        z=np.full(m, nan),
        S=np.full((m, m), nan),
        nis=nan,
        skipped=skipped,
    )


def _update_c0(state: FilterState, zz: np.ndarray, config: FilterConfig) -> tuple[dict, np.ndarray]:
    """Step 3: fold z zᵀ (m, m) into the C0 estimate; return (new fields, C0)."""
    spec = config.c0_spec
    code = spec.code
    if code != C0_WINDOW:
        if code == C0_FORGET:
            D1 = spec.b * state.D1 + zz  # D1 = b D1 + z zᵀ
            D2 = spec.b * state.D2 + 1.0  # D2 = b D2 + 1
        else:
            # thesis: divide by λ(k−1); hybrid: by max(λ(k−1), 1/b)
            d = state.lam if code == C0_THESIS else max(state.lam, 1.0 / spec.b)
            D1 = state.D1 / d + zz  # (12) D1 = D1/λ(k−1) + z zᵀ
            D2 = state.D2 / d + 1.0  # (13) D2 = D2/λ(k−1) + 1
        return {"D1": D1, "D2": D2}, D1 / D2  # (11) C0 = D1/D2
    # window:W — mean of z zᵀ over the last W innovations (running sum, re-summed
    # exactly each time the ring wraps so rounding cannot accumulate)
    W = spec.window
    wbuf = state.wbuf.copy()
    wsum = state.wsum.copy()
    wcount = state.wcount
    if wcount == W:
        wsum = wsum - wbuf[state.wpos]
    wbuf[state.wpos] = zz
    wsum = wsum + zz
    wcount = min(wcount + 1, W)
    wpos = (state.wpos + 1) % W
    if wpos == 0:
        wsum = wbuf[0].copy()
        for i in range(1, wcount):
            wsum = wsum + wbuf[i]
    return {"wbuf": wbuf, "wsum": wsum, "wcount": wcount, "wpos": wpos}, wsum / wcount


def _fading_factor(
    state: FilterState, M: np.ndarray, N: np.ndarray, R: np.ndarray, config: FilterConfig
) -> float:
    """Step 5: λk from the policy, then the guards and the cap."""
    code = config.policy_code
    if code == POLICY_KF:
        lam = 1.0
    elif code == POLICY_FFKF:
        lam = config.fading
    elif state.n_updates < config.warmup:
        lam = 1.0  # warm-up: the first C0 is a single z zᵀ
    elif np.trace(M) <= M_EPS * np.trace(R):
        lam = state.lam  # trace(M) guard: hold λ(k−1)
    elif code == POLICY_AFKF1:
        m = M.shape[0]
        if m == 1:
            ratio = N[0, 0] / M[0, 0]
        else:
            ratio = np.trace(N @ np.linalg.pinv(M)) / m  # pinv: M may be singular
        lam = max(1.0, float(ratio))  # (15) λ = max(1, tr(N M⁻¹)/m)
    else:
        lam = max(1.0, float(np.trace(N) / np.trace(M)))  # (18) λ = max(1, tr N / tr M)
    return min(lam, config.lambda_max)


def _check_model(n, m, state, y, Phi, G, Q, H, R, B, u) -> None:
    """Shapes and variance signs of one step's inputs; ``ValueError`` naming the culprit."""
    p = G.shape[1] if G.ndim == 2 else -1
    want = {"Phi": (Phi, (n, n)), "G": (G, (n, p)), "Q": (Q, (p, p)), "H": (H, (m, n))}
    want["R"] = (R, (m, m))
    for name, (arr, shape) in want.items():
        if arr.shape != shape:
            raise ValueError(f"{name}: must have shape {shape} for n={n}, m={m}, got {arr.shape}")
    if state.P.shape != (n, n):
        raise ValueError(f"state: P has shape {state.P.shape}, x has {n} element(s)")
    if y is not None and np.size(y) != m:
        raise ValueError(f"y: must have {m} element(s), got {np.shape(y)}")
    if (B is None) != (u is None):
        raise ValueError("B, u: give both the control matrix and the input, or neither")
    if B is not None:
        c = np.size(u)
        if B.shape != (n, c):
            raise ValueError(f"B: must have shape ({n}, {c}) for u of size {c}, got {B.shape}")
    if np.any(np.diagonal(Q) < 0):
        raise ValueError("Q: process noise variances (diagonal) must be >= 0")
    if np.any(np.diagonal(R) <= 0):
        raise ValueError("R: measurement noise variances (diagonal) must be > 0")


def step(
    state: FilterState,
    y: np.ndarray | None,
    Phi: np.ndarray,
    G: np.ndarray,
    Q: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    config: FilterConfig,
    B: np.ndarray | None = None,
    u: np.ndarray | None = None,
    has_meas: bool = True,
) -> tuple[FilterState, Diagnostics]:
    """One filter step (pure): returns the new state and the step's diagnostics.

    Shapes: state.x (n,), y (m,) or None, Φ (n, n), G (n, p), Q (p, p), H (m, n),
    R (m, m), B (n, c) and u (c,) or both None. ``has_meas=False`` (or ``y=None``)
    makes it a predict-only step. Wrong shapes, or a negative variance on the
    diagonal of Q or R, raise ``ValueError`` naming the matrix.
    """
    x, P = state.x, state.P
    n = x.shape[0]
    m = state.D1.shape[0]  # the measurement size the state was made for
    _check_model(n, m, state, y, Phi, G, Q, H, R, B, u)
    GQG = G @ Q @ G.T
    x_prior = Phi @ x  # (1) x⁻ = Φ x (+ B u)
    if B is not None:
        x_prior = x_prior + B @ np.asarray(u, dtype=float).reshape(-1)  # + B u
    if not has_meas or y is None:
        P_prior = Phi @ P @ Phi.T + GQG  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ
        P_prior = (P_prior + P_prior.T) / 2
        return replace(state, x=x_prior, P=P_prior), _nan_diag(x_prior, n, m, False)
    y = np.asarray(y, dtype=float).reshape(-1)
    if np.any(np.isnan(y)):
        return state, _nan_diag(x, n, m, True)  # NaN: skipped, state held
    z = y - H @ x_prior  # (8) z = y − H x⁻
    zz = np.outer(z, z)
    c0_fields, C0 = _update_c0(state, zz, config)  # (11) C0 = D1/D2 (or variant)
    PhiPPhi = Phi @ P @ Phi.T
    M = H @ PhiPPhi @ H.T  # (16) M = H Φ P Φᵀ Hᵀ
    N = C0 - H @ GQG @ H.T - config.beta * R  # (17) N = C0 − H G Q Gᵀ Hᵀ − β R
    lam = _fading_factor(state, M, N, R, config)  # (15)/(18), cap, guards
    P_prior = lam * PhiPPhi + GQG  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
    S = H @ P_prior @ H.T + R  # (9) S = H P⁻ Hᵀ + R
    if m == 1:
        K = P_prior @ H.T / S[0, 0]
        nis = float(z[0] * z[0] / S[0, 0])
    else:
        K = np.linalg.solve(S, H @ P_prior).T  # K = P⁻ Hᵀ S⁻¹ (S symmetric)
        nis = float(z @ np.linalg.solve(S, z))  # NIS = zᵀ S⁻¹ z
    x_post = x_prior + K @ z  # x = x⁻ + K z
    IKH = np.eye(n) - K @ H
    P_post = IKH @ P_prior @ IKH.T + K @ R @ K.T  # Joseph form
    P_post = (P_post + P_post.T) / 2  # symmetrise
    new_state = replace(
        state, x=x_post, P=P_post, lam=lam, n_updates=state.n_updates + 1, **c0_fields
    )
    return new_state, Diagnostics(x=x_post.copy(), lam=lam, K=K, z=z, S=S, nis=nis)


def run_steps(
    state: FilterState,
    dt: np.ndarray,
    y: np.ndarray,
    build: Callable[[float], object],
    config: FilterConfig,
    u: np.ndarray | None = None,
    has_meas: np.ndarray | None = None,
) -> tuple[FilterState, list[Diagnostics]]:
    """The reference loop: ``step`` once per sample with matrices ``build(dt[k])``.

    ``build`` returns an object with ``Phi, G, Q, H, R, B`` (``models.ModelMatrices``).
    dt (N,) s, y (N, m), u (N, c) or None, has_meas (N,) bool or None.
    """
    diags: list[Diagnostics] = []
    for k in range(len(dt)):
        mats = build(float(dt[k]))
        state, d = step(
            state,
            y[k],
            mats.Phi,
            mats.G,
            mats.Q,
            mats.H,
            mats.R,
            config,
            B=getattr(mats, "B", None),
            u=None if u is None else u[k],
            has_meas=True if has_meas is None else bool(has_meas[k]),
        )
        diags.append(d)
    return state, diags
