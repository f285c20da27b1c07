"""Fast per-sample loop of the scalar ``velocity`` model (one axis, one filter).

``velocity_loop`` is plain Python over numpy arrays; ``velocity_kernel()`` returns
the very same function compiled with ``numba.njit(cache=True)`` when numba is
importable (the ``fast`` / ``test`` extras), else the plain function. Setting the
environment variable ``IMU_TUI_NO_NUMBA=1`` forces the plain path. Numba is only
imported on first use, so importing the package stays cheap.

It implements exactly ``kalman.step`` with Φ = φ, G = Δt, Q = q, H = 1, R = r
(scalars; m = 1, so algorithms 1 and 2 coincide: tr(N M⁻¹)/m = tr N / tr M = N/M);
tests/test_estimation_kernels.py proves the fast, the plain and the generic
matrix paths agree to ~1e-12 for every policy and C0 estimator.

The state of one axis lives in a float64 array ``st`` of length ``STATE_LEN``:
``[x, P, λ(k−1), D1, D2, n_updates, wpos, wcount, wsum]`` and the window ring
``wbuf`` (W,); both are updated in place so chunks stream.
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

STATE_LEN = 9
S_X, S_P, S_LAM, S_D1, S_D2, S_NUPD, S_WPOS, S_WCOUNT, S_WSUM = range(STATE_LEN)


def new_velocity_state(p0: float, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Initial (st, wbuf) of one axis: x = 0, P = p0, λ(0) = 1, D1 = D2 = 0."""
    st = np.zeros(STATE_LEN)
    st[S_P] = p0
    st[S_LAM] = 1.0
    return st, np.zeros(max(int(window), 1))


def velocity_loop(
    dt: np.ndarray,
    y: np.ndarray,
    has_meas: np.ndarray,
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
    """Filter one axis: dt (N,) s, y (N,) m/s (NaN = skip), has_meas (N,) bool.

    phi, q ((m/s²)² per step), r ((m/s)²) are the (mis-specified) model scalars;
    policy / c0_kind are the integer codes of ``policies``. Writes x, λ, K, NIS
    into the (N,) outputs, updates ``st``/``wbuf`` in place; returns the number
    of NaN measurements skipped.
    """
    nan = np.nan
    x = st[0]
    P = st[1]
    lam_prev = st[2]
    D1 = st[3]
    D2 = st[4]
    n_upd = int(st[5])
    wpos = int(st[6])
    wcount = int(st[7])
    wsum = st[8]
    W = wbuf.shape[0]
    skipped = 0
    for k in range(dt.shape[0]):
        G = dt[k]
        GQG = G * q * G  # G Q Gᵀ
        if not has_meas[k]:
            x = phi * x  # (1) x⁻ = Φ x
            P = phi * P * phi + GQG  # predict only: P⁻ = Φ P Φᵀ + G Q Gᵀ
            x_out[k] = x
            lam_out[k] = nan
            gain_out[k] = nan
            nis_out[k] = nan
            continue
        yk = y[k]
        if yk != yk:  # NaN measurement: skipped, state held
            skipped += 1
            x_out[k] = x
            lam_out[k] = nan
            gain_out[k] = nan
            nis_out[k] = nan
            continue
        x_prior = phi * x  # (1) x⁻ = Φ x
        z = yk - x_prior  # (8) z = y − H x⁻
        zz = z * z
        if c0_kind == C0_WINDOW:  # mean of z² over the last W innovations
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
            C0 = wsum / wcount
        else:
            if c0_kind == C0_FORGET:
                D1 = c0_b * D1 + zz  # D1 = b D1 + z²
                D2 = c0_b * D2 + 1.0  # D2 = b D2 + 1
            else:
                if c0_kind == C0_THESIS:
                    d = lam_prev
                else:  # hybrid: divide by max(λ(k−1), 1/b)
                    d = max(lam_prev, 1.0 / c0_b)
                D1 = D1 / d + zz  # (12) D1 = D1/λ(k−1) + z²
                D2 = D2 / d + 1.0  # (13) D2 = D2/λ(k−1) + 1
            C0 = D1 / D2  # (11) C0 = D1/D2
        M = phi * P * phi  # (16) M = H Φ P Φᵀ Hᵀ
        N = C0 - GQG - beta * r  # (17) N = C0 − H G Q Gᵀ Hᵀ − β R
        if policy == POLICY_KF:
            lam = 1.0
        elif policy == POLICY_FFKF:
            lam = fading
        elif n_upd < warmup:
            lam = 1.0  # warm-up
        elif M <= M_EPS * r:
            lam = lam_prev  # trace(M) guard: hold λ(k−1)
        else:
            lam = max(1.0, N / M)  # (15) = (18) for m = 1
        lam = min(lam, lambda_max)
        P_prior = lam * M + GQG  # (7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ
        S = P_prior + r  # (9) S = H P⁻ Hᵀ + R
        K = P_prior / S  # K = P⁻ Hᵀ S⁻¹
        x = x_prior + K * z  # x = x⁻ + K z
        IKH = 1.0 - K
        P = IKH * P_prior * IKH + K * r * K  # Joseph form
        lam_prev = lam
        n_upd += 1
        x_out[k] = x
        lam_out[k] = lam
        gain_out[k] = K
        nis_out[k] = zz / S  # NIS = z² / S
    st[0] = x
    st[1] = P
    st[2] = lam_prev
    st[3] = D1
    st[4] = D2
    st[5] = n_upd
    st[6] = wpos
    st[7] = wcount
    st[8] = wsum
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

    _FAST = numba.njit(cache=True, nogil=True)(velocity_loop)
    return _FAST
