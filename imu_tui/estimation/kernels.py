"""Fast per-sample filter loops, proven equal to ``kalman.step``.

Two loops, each plain Python over numpy arrays:

- ``velocity_loop``: the velocity models (``velocity`` per axis, ``joint``);
- ``scalar_meas_loop``: any model with a scalar measurement and at most one
  control input, over tables of per-Δt matrices (``zupt``).

``velocity_kernel()`` / ``scalar_meas_kernel()`` return the very same functions
compiled with ``numba.njit(cache=True)`` when numba is importable (the ``fast`` /
``test`` extras), else the plain functions. Setting the
environment variable ``IMU_TUI_NO_NUMBA=1`` forces the plain path. Numba is only
imported on first use, so importing the package stays cheap.

``velocity_loop`` implements exactly ``kalman.step`` for the models of ``models.matrices``:
Φ = φ I, G = Δt I, Q = q I, H = I, R = r I with m = 1 (``velocity``, one call per
axis) or m = n_axes (``joint``, one λ). Starting from P0 = p0 I, every P, P⁻, S
and K stays a scalar times I (each step maps c·I to c'·I), so the loop carries
the scalar P and only the trace of C0, and

    tr M = m φ² P,  tr N = tr C0 − m Δt² q − β m r,
    λ(alg 1) = tr(N M⁻¹)/m = tr N / (m φ² P) = tr N / tr M = λ(alg 2),

i.e. the two algorithms coincide for these models (they differ only when the
axes have unequal noise; see tests/test_estimation_policies.py).
tests/test_estimation_kernels.py proves the fast, the plain and the generic
matrix paths agree to ~1e-12 for every policy and C0 estimator.

The state of one filter lives in a float64 array ``st`` of length
``STATE_LEN + m``: ``[P, λ(k−1), tr D1, D2, n_updates, wpos, wcount, wsum, x_0 … x_m−1]``
and the window ring ``wbuf`` (W,) of |z|²; both are updated in place so chunks
stream.

The scalar steps both loops share (the C0 estimate, the choice of λ, loading and
storing the state) are the small functions ``_c0_update``, ``_fading_factor``,
``_load_state`` and ``_store_state``. Before a loop is compiled, ``_jit_helpers``
registers them with numba (``register_jitable``, compiled with the loops' own
``njit`` options and inlined), so the compiled loops call compiled helpers while
the plain loops call the very same Python functions.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from .policies import (
    C0_FORGET,
    C0_THESIS,
    C0_WINDOW,
    M_EPS,
    POLICY_FFKF,
    POLICY_KF,
)

STATE_LEN = 8
S_P, S_LAM, S_D1, S_D2, S_NUPD, S_WPOS, S_WCOUNT, S_WSUM = range(STATE_LEN)
S_X = STATE_LEN  # x_i is st[S_X + i]


def new_velocity_state(p0: float, window: int, m: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Initial (st, wbuf) of one filter of m axes: x = 0, P = p0, λ(0) = 1, D1 = D2 = 0."""
    st = np.zeros(STATE_LEN + m)
    st[S_P] = p0
    st[S_LAM] = 1.0
    return st, np.zeros(max(int(window), 1))


def _load_state(st: np.ndarray, o: int) -> tuple[float, float, float, int, int, int, float]:
    """(λ(k−1), D1, D2, n_updates, wpos, wcount, wsum) from st[o] … st[o+6]."""
    return st[o], st[o + 1], st[o + 2], int(st[o + 3]), int(st[o + 4]), int(st[o + 5]), st[o + 6]


def _store_state(
    st: np.ndarray,
    o: int,
    lam_prev: float,
    D1: float,
    D2: float,
    n_upd: int,
    wpos: int,
    wcount: int,
    wsum: float,
) -> None:
    """The inverse of ``_load_state``: write them back to st[o] … st[o+6]."""
    st[o] = lam_prev
    st[o + 1] = D1
    st[o + 2] = D2
    st[o + 3] = n_upd
    st[o + 4] = wpos
    st[o + 5] = wcount
    st[o + 6] = wsum


def _c0_update(
    zz: float,
    c0_kind: int,
    c0_b: float,
    lam_prev: float,
    D1: float,
    D2: float,
    wbuf: np.ndarray,
    wpos: int,
    wcount: int,
    wsum: float,
) -> tuple[float, float, float, int, int, float]:
    """One step of the innovation covariance C0 (trace) from zz = tr(z zᵀ) = |z|².

    Returns (C0, D1, D2, wpos, wcount, wsum); the window ring ``wbuf`` is
    updated in place.
    """
    if c0_kind == C0_WINDOW:  # mean of |z|² over the last W innovations
        W = wbuf.shape[0]
        if wcount == W:
            wsum = wsum - wbuf[wpos]
        wbuf[wpos] = zz
        wsum = wsum + zz
        wcount = min(wcount + 1, W)
        wpos = (wpos + 1) % W
        if wpos == 0:  # re-sum exactly at each wrap
            wsum = wbuf[0]
            for i in range(1, wcount):
                wsum = wsum + wbuf[i]
        return wsum / wcount, D1, D2, wpos, wcount, wsum
    if c0_kind == C0_FORGET:
        D1 = c0_b * D1 + zz  # D1 = b D1 + z zᵀ
        D2 = c0_b * D2 + 1.0  # D2 = b D2 + 1
    else:
        if c0_kind == C0_THESIS:
            d = lam_prev
        else:  # hybrid: divide by max(λ(k−1), 1/b)
            d = max(lam_prev, 1.0 / c0_b)
        D1 = D1 / d + zz  # (12) D1 = D1/λ(k−1) + z zᵀ
        D2 = D2 / d + 1.0  # (13) D2 = D2/λ(k−1) + 1
    return D1 / D2, D1, D2, wpos, wcount, wsum  # (11) C0 = D1/D2   (trace)


def _fading_factor(
    policy: int,
    fading: float,
    lambda_max: float,
    warmup: int,
    n_upd: int,
    lam_prev: float,
    M: float,
    N: float,
    m: int,
    r: float,
) -> float:
    """λ(k) of ``policy``: M per axis, N = tr N, m axes (tr M = m M), r the R per axis."""
    if policy == POLICY_KF:
        lam = 1.0
    elif policy == POLICY_FFKF:
        lam = fading
    elif n_upd < warmup:
        lam = 1.0  # warm-up
    elif M <= M_EPS * r:
        lam = lam_prev  # trace(M) guard: hold λ(k−1)
    else:
        lam = max(1.0, N / (m * M))  # (15) = (18): tr N / tr M
    return min(lam, lambda_max)


_HELPERS_JIT = False


def _jit_helpers() -> None:
    """Register the shared helpers with numba before a loop that calls them is compiled.

    ``register_jitable`` leaves the Python functions as they are (the plain loops
    keep calling them) and has numba compile them with the loops' options
    (``njit(cache=True, nogil=True)``) wherever a compiled loop calls them.
    ``inline="always"`` puts them into the loop body before LLVM sees it: as calls,
    the ``kf`` velocity loop ran ~15 % slower (benchmarks/filter_throughput.py).
    """
    global _HELPERS_JIT
    if _HELPERS_JIT:
        return
    from numba.extending import register_jitable

    for fn in (_load_state, _store_state, _c0_update, _fading_factor):
        register_jitable(inline="always", cache=True, nogil=True)(fn)
    _HELPERS_JIT = True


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

    dt (N,) s; y (N, A) m/s (a NaN in those columns skips the row, state held);
    has_meas (N,) bool (False: predict only). phi, q ((m/s²)² per step) and
    r ((m/s)²) are the (mis-specified) model scalars; policy / c0_kind are the
    integer codes of ``policies``. Writes x, λ, K (diagonal), NIS into the same
    columns of the (N, A) outputs, updates ``st``/``wbuf`` in place; returns the
    number of rows skipped for a NaN.
    """
    nan = np.nan
    P = st[0]
    lam_prev, D1, D2, n_upd, wpos, wcount, wsum = _load_state(st, 1)
    skipped = 0
    for k in range(dt.shape[0]):
        G = dt[k]
        GQG = G * q * G  # G Q Gᵀ (per axis)
        if not has_meas[k]:
            for i in range(m):
                st[8 + i] = phi * st[8 + i]  # (1) x⁻ = Φ x
                x_out[k, a0 + i] = st[8 + i]
                lam_out[k, a0 + i] = nan
                gain_out[k, a0 + i] = nan
                nis_out[k, a0 + i] = nan
            P = phi * P * phi + GQG  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ
            continue
        has_nan = False
        for i in range(m):
            if y[k, a0 + i] != y[k, a0 + i]:
                has_nan = True
        if has_nan:  # NaN measurement: skipped, state held
            skipped += 1
            for i in range(m):
                x_out[k, a0 + i] = st[8 + i]
                lam_out[k, a0 + i] = nan
                gain_out[k, a0 + i] = nan
                nis_out[k, a0 + i] = nan
            continue
        zz = 0.0
        for i in range(m):
            z = y[k, a0 + i] - phi * st[8 + i]  # (8) z = y − H x⁻, x⁻ = Φ x
            zz += z * z  # tr(z zᵀ) = |z|²
        C0, D1, D2, wpos, wcount, wsum = _c0_update(  # (11)-(13) C0 = D1/D2   (trace)
            zz, c0_kind, c0_b, lam_prev, D1, D2, wbuf, wpos, wcount, wsum
        )
        M = phi * P * phi  # (16) M = H Φ P Φᵀ Hᵀ   (per axis; tr M = m M)
        N = C0 - m * GQG - beta * m * r  # (17) tr N = tr C0 − tr H G Q Gᵀ Hᵀ − β tr R
        # (15) = (18): λ = max(1, tr N / tr M), guarded, capped at lambda_max
        lam = _fading_factor(policy, fading, lambda_max, warmup, n_upd, lam_prev, M, N, m, r)
        P_prior = lam * M + GQG  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
        S = P_prior + r  # (9) S = H P⁻ Hᵀ + R
        K = P_prior / S  # K = P⁻ Hᵀ S⁻¹
        IKH = 1.0 - K
        P = IKH * P_prior * IKH + K * r * K  # Joseph form
        nis = zz / S  # NIS = zᵀ S⁻¹ z
        for i in range(m):
            x_prior = phi * st[8 + i]
            st[8 + i] = x_prior + K * (y[k, a0 + i] - x_prior)  # x = x⁻ + K z
            x_out[k, a0 + i] = st[8 + i]
            lam_out[k, a0 + i] = lam
            gain_out[k, a0 + i] = K
            nis_out[k, a0 + i] = nis
        lam_prev = lam
        n_upd += 1
    st[0] = P
    _store_state(st, 1, lam_prev, D1, D2, n_upd, wpos, wcount, wsum)
    return skipped


_FAST: Callable | None = None


def numba_available() -> bool:
    """True when numba can be imported and is not disabled by IMU_TUI_NO_NUMBA."""
    if os.environ.get("IMU_TUI_NO_NUMBA", "") not in ("", "0"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def velocity_kernel() -> Callable:
    """The compiled ``velocity_loop`` (numba) if available, else the plain one."""
    global _FAST
    if _FAST is not None:
        return _FAST
    if not numba_available():
        return velocity_loop
    import numba

    _jit_helpers()
    _FAST = numba.njit(cache=True, nogil=True)(velocity_loop)
    return _FAST


def scalar_meas_loop(
    idx: np.ndarray,
    Phi: np.ndarray,
    GQG: np.ndarray,
    B: np.ndarray,
    R: np.ndarray,
    h: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    has_meas: np.ndarray,
    a: int,
    beta: float,
    policy: int,
    fading: float,
    lambda_max: float,
    c0_kind: int,
    c0_b: float,
    warmup: int,
    st: np.ndarray,
    x: np.ndarray,
    P: np.ndarray,
    wbuf: np.ndarray,
    x_out: np.ndarray,
    lam_out: np.ndarray,
    gain_out: np.ndarray,
    nis_out: np.ndarray,
) -> int:
    """Any model with an n-state and a scalar measurement (m = 1), e.g. ``zupt``.

    The model of sample k is number ``idx[k]`` of the tables Φ (U, n, n),
    G Q Gᵀ (U, n, n), B (U, n) (one control input) and R (U,); h (n,) is the
    measurement row H. u (N, A) and y (N, A) are read in column ``a`` (y NaN:
    skipped, state held); has_meas (N,) bool (False: predict only). ``st`` =
    ``[λ(k−1), D1, D2, n_updates, wpos, wcount, wsum]``, x (n,) and P (n, n) are
    updated in place. Writes x (N, n), λ (N,), K (N, n), NIS (N,); returns the
    number of NaN measurements skipped. The same steps as ``kalman.step``.
    """
    nan = np.nan
    n = x.shape[0]
    lam_prev, D1, D2, n_upd, wpos, wcount, wsum = _load_state(st, 0)
    xp = np.zeros(n)  # x⁻
    A = np.zeros((n, n))  # Φ P Φᵀ, then P⁻
    T = np.zeros((n, n))  # scratch
    PHt = np.zeros(n)
    skipped = 0
    for k in range(idx.shape[0]):
        j = idx[k]
        yk = y[k, a]
        if has_meas[k] and yk != yk:  # NaN measurement: skipped, state held
            skipped += 1
            for i in range(n):
                x_out[k, i] = x[i]
                gain_out[k, i] = nan
            lam_out[k] = nan
            nis_out[k] = nan
            continue
        for i in range(n):  # (1) x⁻ = Φ x + B u
            s = 0.0
            for l in range(n):
                s += Phi[j, i, l] * x[l]
            xp[i] = s + B[j, i] * u[k, a]
        for i in range(n):  # T = Φ P
            for l in range(n):
                s = 0.0
                for q in range(n):
                    s += Phi[j, i, q] * P[q, l]
                T[i, l] = s
        for i in range(n):  # A = Φ P Φᵀ
            for l in range(n):
                s = 0.0
                for q in range(n):
                    s += T[i, q] * Phi[j, l, q]
                A[i, l] = s
        if not has_meas[k]:  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ (symmetrised)
            for i in range(n):
                for l in range(n):
                    T[i, l] = A[i, l] + GQG[j, i, l]
            for i in range(n):
                x[i] = xp[i]
                x_out[k, i] = x[i]
                gain_out[k, i] = nan
                for l in range(n):
                    P[i, l] = (T[i, l] + T[l, i]) / 2.0
            lam_out[k] = nan
            nis_out[k] = nan
            continue
        Hx = 0.0
        for i in range(n):
            Hx += h[i] * xp[i]
        z = yk - Hx  # (8) z = y − H x⁻
        zz = z * z
        C0, D1, D2, wpos, wcount, wsum = _c0_update(  # (11)-(13) C0 = D1/D2
            zz, c0_kind, c0_b, lam_prev, D1, D2, wbuf, wpos, wcount, wsum
        )
        M = 0.0  # (16) M = H Φ P Φᵀ Hᵀ
        HGQGH = 0.0
        for i in range(n):
            for l in range(n):
                M += h[i] * A[i, l] * h[l]
                HGQGH += h[i] * GQG[j, i, l] * h[l]
        r = R[j]
        N = C0 - HGQGH - beta * r  # (17) N = C0 − H G Q Gᵀ Hᵀ − β R
        # (15) = (18) for m = 1: λ = max(1, N / M), guarded, capped at lambda_max
        lam = _fading_factor(policy, fading, lambda_max, warmup, n_upd, lam_prev, M, N, 1, r)
        for i in range(n):  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
            for l in range(n):
                A[i, l] = lam * A[i, l] + GQG[j, i, l]
        S = r  # (9) S = H P⁻ Hᵀ + R
        for i in range(n):
            s = 0.0
            for l in range(n):
                s += A[i, l] * h[l]
            PHt[i] = s
            S += h[i] * s
        for i in range(n):
            K = PHt[i] / S  # K = P⁻ Hᵀ S⁻¹
            gain_out[k, i] = K
            x[i] = xp[i] + K * z  # x = x⁻ + K z
            x_out[k, i] = x[i]
        # Joseph form: P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ, with K = PHt / S
        for i in range(n):  # T = (I − K H) P⁻
            for l in range(n):
                s = A[i, l]
                for q in range(n):
                    s -= (PHt[i] / S) * h[q] * A[q, l]
                T[i, l] = s
        for i in range(n):
            for l in range(n):
                s = T[i, l]
                for q in range(n):
                    s -= T[i, q] * h[q] * (PHt[l] / S)
                A[i, l] = s + (PHt[i] / S) * r * (PHt[l] / S)
        for i in range(n):  # symmetrise
            for l in range(n):
                P[i, l] = (A[i, l] + A[l, i]) / 2.0
        lam_out[k] = lam
        nis_out[k] = zz / S  # NIS = z² / S
        lam_prev = lam
        n_upd += 1
    _store_state(st, 0, lam_prev, D1, D2, n_upd, wpos, wcount, wsum)
    return skipped


_FAST_SCALAR: Callable | None = None


def scalar_meas_kernel() -> Callable:
    """The compiled ``scalar_meas_loop`` (numba) if available, else the plain one."""
    global _FAST_SCALAR
    if _FAST_SCALAR is not None:
        return _FAST_SCALAR
    if not numba_available():
        return scalar_meas_loop
    import numba

    _jit_helpers()
    _FAST_SCALAR = numba.njit(cache=True, nogil=True)(scalar_meas_loop)
    return _FAST_SCALAR
