"""The per-sample filter loops, each a loop over the one recursion of ``recursion``.

- ``model_loop``: any linear model (Φ, G Q Gᵀ, B, R per step; one fixed H):
  ``zupt`` (n = 2, m = 1, one control input) and every model that is not
  isotropic. Each step's Δt-dependent entries are built in the loop from the
  sample's coefficients (``step_matrices``), or taken from tables per distinct
  Δt (``STEP_TABLES``, any model). It runs exactly the steps of ``kalman.step``,
  by calling the same functions, and can record x⁻, P⁻ and P per sample for
  the RTS smoother.
- ``velocity_loop``: the isotropic fast path of the ``velocity`` (per axis) and
  ``joint`` (one λ) models, Φ = φ I, G = Δt I, Q = q I, H = I, R = r I. From
  P0 = p0 I every P, P⁻, S and K stays a scalar times I (each step maps c·I to
  c'·I), so the loop carries the scalar P and only the trace of C0::

      tr M = m φ² P,   tr N = tr C0 − m Δt² q − β m r,
      λ(alg 1) = tr(N M⁻¹)/m = tr N / (m φ² P) = tr N / tr M = λ(alg 2).

  The C0 estimate and λ come from the same rules as every other path
  (``recursion.c0_fold``, ``window_fold``, ``fading_factor``) applied to those
  traces. A model with
  unequal noise per axis is not isotropic and runs ``model_loop`` (where the two
  algorithms differ).

``velocity_kernel()`` / ``model_kernel()`` return the loops compiled by numba
(``imu_tui.jit``) when it is available, else the plain functions; both compute
the same numbers (tests/test_estimation_kernels.py).

State layout of one velocity filter of m axes: ``st`` (STATE_LEN + m,) =
``[P, λ(k−1), tr D1, D2, n_updates, wpos, wcount, wsum, x_0 … x_m−1]`` (slots
``S_*``) and the window ring ``wbuf`` (W,) of |z|². Both are updated in place so
chunks stream.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from imu_tui.jit import compiled, numba_available

from . import recursion
from .policies import C0_FORGET, C0_HYBRID, C0_THESIS, C0_WINDOW, M_EPS, POLICY_FFKF, POLICY_KF
from .recursion import (
    c0_fold,
    c0_update,
    correct_state,
    fading_factor_of,
    fading_factor_traces,
    gain,
    innovation,
    joseph,
    mn_matrices,
    phi_p_phit,
    predict_state,
    prior_covariance,
    window_fold,
)

__all__ = [
    "S_LAM",
    "S_P",
    "STATE_LEN",
    "STEP_DIAG",
    "STEP_TABLES",
    "STEP_ZUPT",
    "S_X",
    "model_kernel",
    "model_loop",
    "new_velocity_state",
    "numba_available",
    "lanes_kernel",
    "velocity_kernel",
    "velocity_lanes",
    "velocity_lanes_plain",
    "velocity_loop",
    "velocity_loop_plain",
]

STATE_LEN = 8
S_P, S_LAM, S_D1, S_D2, S_NUPD, S_WPOS, S_WCOUNT, S_WSUM = range(STATE_LEN)
S_X = STATE_LEN  # x_i is st[S_X + i]


def new_velocity_state(p0: float, window: int, m: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Initial (st, wbuf) of one filter of m axes: x = 0, P = p0, λ(0) = 1, D1 = D2 = 0."""
    st = np.zeros(STATE_LEN + m)
    st[S_P] = p0
    st[S_LAM] = 1.0
    return st, np.zeros(max(int(window), 1))


def velocity_loop(
    dt: np.ndarray,
    y: np.ndarray,
    has_meas: np.ndarray,
    a0: int,
    m: int,
    phi: float,
    q: float,
    r: float,
    beta: float,
    policy: int,
    fading: float,
    lambda_max: float,
    c0_kind: int,
    c0_b: float,
    warmup: int,
    st: np.ndarray,
    wbuf: np.ndarray,
    x_out: np.ndarray,
    lam_out: np.ndarray,
    gain_out: np.ndarray,
    nis_out: np.ndarray,
) -> int:
    """Filter columns a0 … a0+m−1 of y jointly (m = 1: one axis of ``velocity``).

    dt (N,) s; y (N, A) m/s (a NaN in those columns makes the row predict-only,
    counted); has_meas (N,) bool (False: predict only). phi, q ((m/s²)² per step) and
    r ((m/s)²) are the (mis-specified) model scalars; policy / c0_kind are the
    integer codes of ``policies``. Writes x, λ, K (diagonal), NIS into the same
    columns of the (N, A) outputs, updates ``st``/``wbuf`` in place; returns the
    number of rows whose measurement was NaN. ``velocity_lanes`` with one lane.
    """
    ipar = np.empty((1, 6), dtype=np.int64)
    ipar[0, L_F], ipar[0, L_A0], ipar[0, L_POLICY] = 0, a0, policy
    ipar[0, L_C0], ipar[0, L_WARMUP], ipar[0, L_W] = c0_kind, warmup, wbuf.shape[0]
    fpar = np.empty((1, 7))
    fpar[0, L_PHI], fpar[0, L_Q], fpar[0, L_R], fpar[0, L_BETA] = phi, q, r, beta
    fpar[0, L_FADING], fpar[0, L_LMAX], fpar[0, L_C0B] = fading, lambda_max, c0_b
    n, a = x_out.shape
    return velocity_lanes(
        dt, y, has_meas, m, ipar, fpar, st.reshape(1, -1), wbuf.reshape(1, -1),
        x_out.reshape(1, n, a), lam_out.reshape(1, n, a), gain_out.reshape(1, n, a),
        nis_out.reshape(1, n, a),
    )  # fmt: skip


#: columns of ``velocity_lanes``' integer lane parameters (L, 6) and float ones (L, 7)
L_F, L_A0, L_POLICY, L_C0, L_WARMUP, L_W = range(6)
L_PHI, L_Q, L_R, L_BETA, L_FADING, L_LMAX, L_C0B = range(7)


def velocity_lanes(
    dt: np.ndarray,
    y: np.ndarray,
    has_meas: np.ndarray,
    m: int,
    ipar: np.ndarray,
    fpar: np.ndarray,
    st: np.ndarray,
    wbuf: np.ndarray,
    x_out: np.ndarray,
    lam_out: np.ndarray,
    gain_out: np.ndarray,
    nis_out: np.ndarray,
) -> int:
    """L independent velocity filters ("lanes": a filter on one axis, or on all m axes
    for ``joint``) over the same N samples, interleaved: sample k of every lane, then
    sample k + 1. Each lane's recursion is a chain of dependent divisions; running the
    lanes side by side lets the CPU overlap them (about 3× the samples per second of
    one lane after another); each lane's numbers are those it gets alone.

    Lane l: ipar[l] = [filter f, first column a0, policy, C0 kind, warm-up, window W]
    (``L_*``), fpar[l] = [φ, q, r, β, fading, λ max, C0's b]; its state is st[l]
    (STATE_LEN + m,) and its ring of |z|² wbuf[l, :W]. Outputs (F, N, A): x, λ,
    K (diagonal), NIS of filter f on column a. Returns the NaN-measurement steps
    over all lanes (those steps only predict)."""
    nan = np.nan
    skipped = 0
    for k in range(dt.shape[0]):
        G = dt[k]
        for lane in range(ipar.shape[0]):
            f, a0 = ipar[lane, L_F], ipar[lane, L_A0]
            phi, q, r = fpar[lane, L_PHI], fpar[lane, L_Q], fpar[lane, L_R]
            GQG = G * q * G  # G Q Gᵀ (per axis)
            P = st[lane, S_P]
            meas = has_meas[k]
            if meas:
                for i in range(m):
                    if y[k, a0 + i] != y[k, a0 + i]:
                        meas = False
                if not meas:  # NaN measurement: a predict-only step, counted
                    skipped += 1
            if not meas:
                for i in range(m):
                    st[lane, S_X + i] = phi * st[lane, S_X + i]  # (1) x⁻ = Φ x
                    x_out[f, k, a0 + i] = st[lane, S_X + i]
                    lam_out[f, k, a0 + i] = nan
                    gain_out[f, k, a0 + i] = nan
                    nis_out[f, k, a0 + i] = nan
                st[lane, S_P] = phi * P * phi + GQG  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ
                continue
            c0_kind, c0_b = ipar[lane, L_C0], fpar[lane, L_C0B]
            lam_prev = st[lane, S_LAM]
            zz = 0.0
            for i in range(m):
                z = y[k, a0 + i] - phi * st[lane, S_X + i]  # (8) z = y − H x⁻, x⁻ = Φ x
                zz += z * z  # tr(z zᵀ) = |z|²
            if c0_kind == C0_WINDOW:  # (14) tr C0: mean of |z|² over the last W
                W = ipar[lane, L_W]
                wpos, wcount = int(st[lane, S_WPOS]), int(st[lane, S_WCOUNT])
                new_count = min(wcount + 1, W)
                new_pos = (wpos + 1) % W
                wsum = window_fold(
                    wbuf[lane, :W], wpos, wcount, new_pos, new_count, st[lane, S_WSUM], zz
                )
                st[lane, S_WSUM], st[lane, S_WPOS], st[lane, S_WCOUNT] = wsum, new_pos, new_count
                C0 = wsum / new_count
            else:
                D1 = c0_fold(c0_kind, c0_b, lam_prev, st[lane, S_D1], zz)  # (12) tr D1
                D2 = c0_fold(c0_kind, c0_b, lam_prev, st[lane, S_D2], 1.0)  # (13) D2
                st[lane, S_D1], st[lane, S_D2] = D1, D2
                C0 = D1 / D2  # (11) tr C0 = tr D1 / D2
            M = phi * P * phi  # (16) M = H Φ P Φᵀ Hᵀ   (per axis; tr M = m M)
            N = C0 - m * GQG - fpar[lane, L_BETA] * m * r  # (17) tr N = tr C0 − tr HGQGᵀHᵀ − β tr R
            # (15) = (18): λ = max(1, tr N / tr M) (isotropic: M ∝ I), guarded, capped
            lam = fading_factor_traces(
                ipar[lane, L_POLICY], fpar[lane, L_FADING], fpar[lane, L_LMAX],
                ipar[lane, L_WARMUP], st[lane, S_NUPD], lam_prev, m * M, N, m * r,
            )  # fmt: skip
            P_prior = lam * M + GQG  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
            S = P_prior + r  # (9) S = H P⁻ Hᵀ + R
            K = P_prior / S  # K = P⁻ Hᵀ S⁻¹
            IKH = 1.0 - K
            st[lane, S_P] = IKH * P_prior * IKH + K * r * K  # Joseph form
            nis = zz / S  # NIS = zᵀ S⁻¹ z
            for i in range(m):
                x_prior = phi * st[lane, S_X + i]
                st[lane, S_X + i] = x_prior + K * (y[k, a0 + i] - x_prior)  # x = x⁻ + K z
                x_out[f, k, a0 + i] = st[lane, S_X + i]
                lam_out[f, k, a0 + i] = lam
                gain_out[f, k, a0 + i] = K
                nis_out[f, k, a0 + i] = nis
            st[lane, S_LAM] = lam
            st[lane, S_NUPD] += 1
    return skipped


def velocity_lanes_plain(*args: Any) -> int:
    """``velocity_lanes`` for plain Python: the lanes one after another, each by
    ``velocity_loop_plain`` (the same numbers)."""
    dt, y, has_meas, m, ipar, fpar, st, wbuf, x_out, lam_out, gain_out, nis_out = args
    skipped = 0
    for lane in range(ipar.shape[0]):
        f, a0, policy, c0_kind, warmup, W = (int(v) for v in ipar[lane])
        phi, q, r, beta, fading, lambda_max, c0_b = (float(v) for v in fpar[lane])
        skipped += velocity_loop_plain(
            dt, y, has_meas, a0, m, phi, q, r, beta, policy, fading, lambda_max, c0_kind,
            c0_b, warmup, st[lane], wbuf[lane, :W], x_out[f], lam_out[f], gain_out[f],
            nis_out[f],
        )  # fmt: skip
    return skipped


def velocity_loop_plain(*args: Any) -> int:
    """``velocity_loop`` for plain Python (no numba): the same arguments, the same numbers.

    For one axis (m = 1, the ``velocity`` model) the per-sample loop runs on Python
    floats and lists (the chunk's columns converted once with ``tolist``), with the
    steps of ``velocity_loop`` written out: numpy scalar indexing costs ~100 ns a
    value, a float operation ~15 ns. Every expression is the one of
    ``velocity_loop`` in the same order (m = 1: m·X = X exactly), so the results
    are bit for bit those of the numpy loop and of its compiled form. m > 1
    (``joint``) runs ``velocity_loop`` itself.
    """
    (dt, y, has_meas, a0, m, phi, q, r, beta, policy, fading, lambda_max, c0_kind, c0_b,
     warmup, st, wbuf, x_out, lam_out, gain_out, nis_out) = args  # fmt: skip
    if m != 1:
        return velocity_loop(*args)
    nan = math.nan
    dts = dt.tolist()
    ys = y[:, a0].tolist()
    hms = has_meas.tolist()
    n_rows = len(dts)
    xs = [0.0] * n_rows
    lams = [nan] * n_rows
    gains = [nan] * n_rows
    niss = [nan] * n_rows
    P = float(st[S_P])
    lam_prev, D1, D2, n_upd = (float(v) for v in st[S_LAM : S_NUPD + 1])
    wpos, wcount, wsum = int(st[S_WPOS]), int(st[S_WCOUNT]), float(st[S_WSUM])
    x = float(st[S_X])
    ring = wbuf.tolist()
    W = len(ring)
    window = c0_kind == C0_WINDOW
    forget = c0_kind == C0_FORGET
    thesis = c0_kind == C0_THESIS
    hyb = 1.0 / c0_b if c0_kind == C0_HYBRID else 0.0  # hybrid: D / max(λ(k−1), 1/b)
    fixed = policy in (POLICY_KF, POLICY_FFKF)  # λ does not depend on the innovations
    lam_fixed = 1.0 if policy == POLICY_KF else fading
    br = beta * r  # β m r, m = 1
    guard = M_EPS * r  # M_EPS · tr R
    skipped = 0
    k = -1
    for G, yk, meas in zip(dts, ys, hms, strict=True):
        k += 1
        GQG = G * q * G  # G Q Gᵀ
        if not meas or yk != yk:  # predict only (a NaN measurement: counted)
            if meas:
                skipped += 1
            x = phi * x  # (1) x⁻ = Φ x
            xs[k] = x
            P = phi * P * phi + GQG  # P⁻ = Φ P Φᵀ + G Q Gᵀ
            continue
        xp = phi * x  # x⁻ = Φ x
        z = yk - xp  # (8) z = y − H x⁻
        zz = z * z
        if window:  # (14) tr C0: mean of |z|² over the last W (recursion.window_fold)
            new_count = wcount + 1 if wcount + 1 < W else W
            new_pos = (wpos + 1) % W
            if wcount == W:
                wsum = wsum - ring[wpos]
            ring[wpos] = zz
            wsum = wsum + zz
            if new_pos == 0:  # re-added exactly each time the ring wraps
                wsum = ring[0]
                for i in range(1, new_count):
                    wsum = wsum + ring[i]
            wpos, wcount = new_pos, new_count
            C0 = wsum / wcount
        else:  # (12), (13) (recursion.c0_fold), (11) C0 = D1 / D2
            if forget:
                D1 = c0_b * D1 + zz
                D2 = c0_b * D2 + 1.0
            elif thesis:
                D1 = D1 / lam_prev + zz
                D2 = D2 / lam_prev + 1.0
            else:
                d = hyb if hyb > lam_prev else lam_prev
                D1 = D1 / d + zz
                D2 = D2 / d + 1.0
            C0 = D1 / D2
        M = phi * P * phi  # (16) M = H Φ P Φᵀ Hᵀ
        # (15) = (18) with the guards of recursion.fading_factor
        if fixed:
            lam = lam_fixed
        elif n_upd < warmup:
            lam = 1.0
        elif M <= guard:
            lam = lam_prev
        else:
            lam = (C0 - GQG - br) / M  # (17) N = C0 − G Q Gᵀ − β R;  λ = N / M
            if not lam > 1.0:  # max(1, ·)
                lam = 1.0
        if lambda_max < lam:
            lam = lambda_max
        P_prior = lam * M + GQG  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
        S = P_prior + r  # (9) S = H P⁻ Hᵀ + R
        K = P_prior / S  # K = P⁻ Hᵀ S⁻¹
        IKH = 1.0 - K
        P = IKH * P_prior * IKH + K * r * K  # Joseph form
        x = xp + K * z  # x = x⁻ + K z
        xs[k] = x
        lams[k] = lam
        gains[k] = K
        niss[k] = zz / S  # NIS = zᵀ S⁻¹ z
        lam_prev = lam
        n_upd += 1
    x_out[:, a0] = xs
    lam_out[:, a0] = lams
    gain_out[:, a0] = gains
    nis_out[:, a0] = niss
    st[S_P], st[S_X] = P, x
    st[S_LAM], st[S_D1], st[S_D2], st[S_NUPD] = lam_prev, D1, D2, n_upd
    st[S_WPOS], st[S_WCOUNT], st[S_WSUM] = wpos, wcount, wsum
    wbuf[:] = ring
    return skipped


def velocity_kernel() -> Callable:
    """The compiled ``velocity_loop`` (numba) if available, else ``velocity_loop_plain``."""
    fast = compiled(velocity_loop, (*recursion.HELPERS, velocity_lanes))
    return velocity_loop_plain if fast is velocity_loop else fast


def lanes_kernel() -> Callable:
    """The compiled ``velocity_lanes`` (numba) if available, else ``velocity_lanes_plain``."""
    fast = compiled(velocity_lanes, recursion.HELPERS)
    return velocity_lanes_plain if fast is velocity_lanes else fast


#: ``model_loop`` kinds: per-sample model numbers into tables; ``zupt`` (coef row
#: [Δt, (GQGᵀ)₁₁, (GQGᵀ)₁₂, (GQGᵀ)₂₂]); a diagonal G Q Gᵀ (coef row: its diagonal,
#: Φ, B, R constant: ``joint``)
STEP_TABLES, STEP_ZUPT, STEP_DIAG = 0, 1, 2


def step_matrices(
    kind: int, coef: np.ndarray, k: int, Phi: np.ndarray, GQG: np.ndarray, B: np.ndarray
) -> None:
    """Write the Δt-dependent entries of sample k's Φ, G Q Gᵀ and B into table 0 of
    Φ (1, n, n), G Q Gᵀ (1, n, n) and B (1, n, c) from its coefficients
    ``coef[k]`` (``STEP_*``); the other entries are left as the tables hold them.

    ``STEP_ZUPT`` (``zupt.py``): Φ₁₂ = −Δt, B₁ = Δt, G Q Gᵀ = Q (G = I), coef row
    [Δt, Q₁₁, Q₁₂, Q₂₂]. ``STEP_DIAG``: G Q Gᵀ = diag(coef row), off-diagonal 0.
    """
    if kind == STEP_ZUPT:
        d = coef[k, 0]
        Phi[0, 0, 1] = -d  # Φ = [[φ, −Δt], [0, 1]]
        B[0, 0, 0] = d  # B = [Δt, 0]ᵀ
        GQG[0, 0, 0] = coef[k, 1]
        GQG[0, 0, 1] = coef[k, 2]
        GQG[0, 1, 0] = coef[k, 2]
        GQG[0, 1, 1] = coef[k, 3]
    else:
        for i in range(coef.shape[1]):
            GQG[0, i, i] = coef[k, i]


def model_loop(
    idx: np.ndarray,
    Phi: np.ndarray,
    GQG: np.ndarray,
    B: np.ndarray,
    R: np.ndarray,
    H: np.ndarray,
    kind: int,
    coef: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    has_meas: np.ndarray,
    beta: float,
    policy: int,
    fading: float,
    lambda_max: float,
    c0_kind: int,
    c0_b: float,
    warmup: int,
    c0: np.ndarray,
    D1: np.ndarray,
    wsum: np.ndarray,
    wbuf: np.ndarray,
    x: np.ndarray,
    P: np.ndarray,
    x_out: np.ndarray,
    lam_out: np.ndarray,
    gain_out: np.ndarray,
    nis_out: np.ndarray,
    xp_out: np.ndarray,
    Pp_out: np.ndarray,
    P_out: np.ndarray,
) -> int:
    """One filter of n states and m measurements over N samples (``kalman.step``'s steps).

    ``kind`` ``STEP_TABLES``: the model of sample k is number ``idx[k]`` of the
    tables Φ (U, n, n), G Q Gᵀ (U, n, n), B (U, n, c) and R (U, m, m). Other kinds
    build the Δt-dependent entries of each step's matrices in the loop from the
    sample's row of ``coef`` (N, C) into table 0 (``step_matrices``; the tables
    hold the constant entries, U = 1, and are overwritten), so a jittered Δt
    costs no more than a constant one. H (m, n) is fixed. u (N, c)
    control input (c may be 0), y (N, m) measurement (a NaN: predict only,
    counted), has_meas (N,) bool (False: predict only). The filter's state, updated
    in place: ``c0`` (recursion.C0_LEN,), D1 and wsum (m, m), wbuf (W, m, m),
    x (n,), P (n, n). Writes x (N, n), λ (N,), K (N, n, m) and NIS (N,) (λ, K,
    NIS NaN without an update); when ``xp_out`` has N rows also x⁻ (N, n),
    P⁻ (N, n, n) and P (N, n, n) (pass 0-row arrays not to record them). Returns
    the number of NaN measurements (those steps only predict).
    """
    nan = np.nan
    n = x.shape[0]
    m = H.shape[0]
    record = xp_out.shape[0] == y.shape[0]
    xp = np.zeros(n)  # x⁻
    A = np.zeros((n, n))  # Φ P Φᵀ
    Pp = np.zeros((n, n))  # P⁻
    T = np.zeros((n, n))  # scratch
    z = np.zeros(m)
    zz = np.zeros((m, m))
    C0 = np.zeros((m, m))
    M = np.zeros((m, m))
    N = np.zeros((m, m))
    PHt = np.zeros((n, m))
    S = np.zeros((m, m))
    K = np.zeros((n, m))
    L = np.zeros((m, m))
    w = np.zeros(m)
    HP = np.zeros((m, n))
    TH = np.zeros((n, m))
    skipped = 0
    for k in range(y.shape[0]):
        if kind == STEP_TABLES:
            j = idx[k]
        else:
            j = 0
            step_matrices(kind, coef, k, Phi, GQG, B)
        yk = y[k]
        meas = has_meas[k]
        if meas:
            for a in range(m):
                if yk[a] != yk[a]:
                    meas = False
            if not meas:  # NaN measurement: a predict-only step, counted
                skipped += 1
        predict_state(Phi[j], x, B[j], u[k], xp)  # (1) x⁻ = Φ x + B u
        phi_p_phit(Phi[j], P, T, A)  # Φ P Φᵀ
        if not meas:  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ (symmetrised), no fading
            prior_covariance(1.0, A, GQG[j], T)
            for i in range(n):
                x[i] = xp[i]
                x_out[k, i] = x[i]
                for a in range(m):
                    gain_out[k, i, a] = nan
                for l in range(n):
                    P[i, l] = (T[i, l] + T[l, i]) / 2.0
            lam_out[k] = nan
            nis_out[k] = nan
            if record:
                for i in range(n):
                    xp_out[k, i] = xp[i]
                    for l in range(n):
                        Pp_out[k, i, l] = P[i, l]
                        P_out[k, i, l] = P[i, l]
            continue
        innovation(yk, H, xp, z)  # (8) z = y − H x⁻
        for a in range(m):
            for b in range(m):
                zz[a, b] = z[a] * z[b]
        c0_update(zz, c0_kind, c0_b, c0, D1, wsum, wbuf, C0)  # (11)-(14)
        mn_matrices(H, A, GQG[j], C0, R[j], beta, M, N)  # (16), (17)
        lam = fading_factor_of(policy, fading, lambda_max, warmup, c0, M, N, R[j])  # (15)/(18)
        prior_covariance(lam, A, GQG[j], Pp)  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
        if record:
            for i in range(n):
                xp_out[k, i] = xp[i]
                for l in range(n):
                    Pp_out[k, i, l] = Pp[i, l]
        nis = gain(Pp, H, R[j], z, PHt, S, K, L, w)  # (9) S, K = P⁻ Hᵀ S⁻¹
        correct_state(xp, K, z, x)  # x = x⁻ + K z
        joseph(Pp, K, H, R[j], T, HP, TH, P)  # P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ
        for i in range(n):
            x_out[k, i] = x[i]
            for a in range(m):
                gain_out[k, i, a] = K[i, a]
            if record:
                for l in range(n):
                    P_out[k, i, l] = P[i, l]
        lam_out[k] = lam
        nis_out[k] = nis
        c0[recursion.C0_LAM] = lam
        c0[recursion.C0_NUPD] += 1
    return skipped


def model_kernel() -> Callable:
    """The compiled ``model_loop`` (numba) if available, else the plain one."""
    return compiled(model_loop, (*recursion.HELPERS, step_matrices))
