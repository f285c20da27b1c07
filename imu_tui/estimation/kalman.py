"""One pure filter step with a fading policy (algorithms.md sections 1–2).

The reference face of the one recursion: ``step`` runs the functions of
``recursion`` (the same ones the compiled loops of ``kernels`` run) on copies
of a frozen ``FilterState``, so nothing is shared between steps but the values.

Per step, in this order (λk needs yk):

1. ``x⁻ = Φ x + B u``                                  (prediction of the state)
2. ``z = y − H x⁻``                                     (8) innovation
3. update the C0 estimate with z                        (11)–(14) or a variant
4. ``M = H Φ P Φᵀ Hᵀ``, ``N = C0 − H G Q Gᵀ Hᵀ − β R``  (16), (17)
5. λ from the policy, clipped to λ_max                   (15), (18)
6. ``P⁻ = λ Φ P Φᵀ + G Q Gᵀ``                           (7)
7. ``K = P⁻ Hᵀ S⁻¹`` with ``S = H P⁻ Hᵀ + R``, ``x = x⁻ + K z``,
   ``P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ`` (Joseph form, kept for its robustness
   to rounding; with λ > 1 the gain is optimal for the inflated P⁻), then symmetrised.
8. diagnostics x, λ, K, z, S, NIS = zᵀ S⁻¹ z.

Guards: the adaptive policies use λ = 1 for the first ``warmup`` measurement
steps; when trace(M) ≤ ``M_EPS`` · trace(R) they hold λ(k−1); algorithm 1 uses the
pseudo-inverse of M (symmetric eigen-decomposition), so a singular M (m > 1) does
not crash it.

Predict-only steps (``has_meas=False`` or ``y=None``): step 1 and
``P⁻ = Φ P Φᵀ + G Q Gᵀ`` (no fading: there is no measurement to discount old ones
against); C0 and λ(k−1) are held; diagnostics are NaN. A measurement with a NaN
(a sample missing an axis) is such a predict-only step too, marked ``skipped``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from . import recursion as rec
from .policies import FilterConfig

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
        wbuf: (m, m, W) ring buffer of z zᵀ (``window:W``; W = 1 otherwise).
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

    ``skipped`` is True when the measurement was NaN (the step only predicted).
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
        wbuf=np.zeros((m, m, w)),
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
    Phi, H, R = (np.asarray(a, dtype=float) for a in (Phi, H, R))
    GQG = G @ Q @ G.T
    if B is None:
        B, u_vec = np.zeros((n, 0)), np.zeros(0)
    else:
        B, u_vec = np.asarray(B, dtype=float), np.asarray(u, dtype=float).reshape(-1)
    x_prior, A, T = np.empty(n), np.empty((n, n)), np.empty((n, n))
    rec.predict_state(Phi, x, B, u_vec, x_prior)  # (1) x⁻ = Φ x + B u
    rec.phi_p_phit(Phi, P, T, A)  # A = Φ P Φᵀ
    missing = y is not None and has_meas and bool(np.any(np.isnan(np.asarray(y, dtype=float))))
    if not has_meas or y is None or missing:
        rec.prior_covariance(1.0, A, GQG, T)  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ
        P_prior = (T + T.T) / 2
        return replace(state, x=x_prior, P=P_prior), _nan_diag(x_prior, n, m, missing)
    y = np.asarray(y, dtype=float).reshape(-1)
    z = np.empty(m)
    rec.innovation(y, H, x_prior, z)  # (8) z = y − H x⁻
    c0 = np.array([state.lam, state.D2, state.n_updates, state.wpos, state.wcount], dtype=float)
    D1, wsum, wbuf = state.D1.copy(), state.wsum.copy(), state.wbuf.copy()
    C0, M, N = np.empty((m, m)), np.empty((m, m)), np.empty((m, m))
    spec = config.c0_spec
    rec.c0_update(np.outer(z, z), spec.code, spec.b, c0, D1, wsum, wbuf, C0)  # (11)-(14)
    rec.mn_matrices(H, A, GQG, C0, R, config.beta, M, N)  # (16), (17)
    lam = rec.fading_factor_of(  # (15)/(18), guards, cap
        config.policy_code, config.fading, config.lambda_max, config.warmup, c0, M, N, R
    )
    P_prior = np.empty((n, n))
    rec.prior_covariance(lam, A, GQG, P_prior)  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
    PHt, S, K = np.empty((n, m)), np.empty((m, m)), np.empty((n, m))
    nis = rec.gain(P_prior, H, R, z, PHt, S, K, np.empty((m, m)), np.empty(m))  # (9)
    x_post, P_post = np.empty(n), np.empty((n, n))
    rec.correct_state(x_prior, K, z, x_post)  # x = x⁻ + K z
    rec.joseph(
        P_prior, K, H, R, T, np.empty((m, n)), np.empty((n, m)), P_post
    )  # Joseph form, symmetrised
    new_state = replace(
        state,
        x=x_post,
        P=P_post,
        lam=lam,
        D1=D1,
        D2=float(c0[rec.C0_D2]),
        n_updates=state.n_updates + 1,
        wbuf=wbuf,
        wpos=int(c0[rec.C0_WPOS]),
        wcount=int(c0[rec.C0_WCOUNT]),
        wsum=wsum,
    )
    return new_state, Diagnostics(x=x_post.copy(), lam=lam, K=K, z=z, S=S, nis=float(nis))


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
