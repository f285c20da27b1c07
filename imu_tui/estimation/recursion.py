"""The filter recursion, written once (algorithms.md sections 1–2).

Every path runs these functions: the reference ``kalman.step`` (plain Python,
frozen dataclasses), the compiled per-sample loops of ``kernels`` and the
strapdown filter. They are small functions on float64 arrays with explicit
loops (so numba compiles them without BLAS, and the plain and compiled paths
compute the same numbers), writing into arrays the caller owns.

One step, in this order (λk needs yk)::

    (1)  x⁻ = Φ x + B u                                   predict_state
         A  = Φ P Φᵀ                                      phi_p_phit
    (8)  z  = y − H x⁻                                    innovation
    (11) C0 = D1/D2 (thesis, forget, hybrid) or a window  c0_update
    (16) M  = H Φ P Φᵀ Hᵀ                                 mn_matrices
    (17) N  = C0 − H G Q Gᵀ Hᵀ − β R                      mn_matrices
    (15) λ  = max(1, tr(N M⁻¹)/m)  (algorithm 1)          fading_factor
    (18) λ  = max(1, tr N / tr M)  (algorithm 2)          fading_factor
    (7)  P⁻ = λ Φ P Φᵀ + G Q Gᵀ                           prior_covariance
         (or λ on the observable block only)              prior_covariance_masked
    (9)  S  = H P⁻ Hᵀ + R,  K = P⁻ Hᵀ S⁻¹                 gain
         x  = x⁻ + K z                                    correct_state
         P  = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ, symmetrised   joseph

The Joseph form gives a symmetric positive semi-definite P for any gain; with
λ > 1 the gain is still the optimal one for the inflated P⁻ the filter uses,
and the form is kept because it is robust to rounding.

The C0 state of one filter is ``c0 = [λ(k−1), D2, n_updates, wpos, wcount]``
(float64, 5) plus the arrays ``D1`` (m, m), ``wsum`` (m, m) and the window ring
``wbuf`` (m, m, W) of z zᵀ; see ``C0_*`` for the slots. The estimators' rules
for one entry are ``c0_fold`` and ``window_fold``; the isotropic fast path calls
them on traces.
"""

from __future__ import annotations

import numpy as np

from .policies import (
    C0_FORGET,
    C0_THESIS,
    C0_WINDOW,
    M_EPS,
    POLICY_AFKF1,
    POLICY_FFKF,
    POLICY_KF,
)

#: slots of the per-filter C0 state vector ``c0`` (float64)
C0_LAM, C0_D2, C0_NUPD, C0_WPOS, C0_WCOUNT = range(5)
C0_LEN = 5


def new_c0_state(m: int, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(c0, D1, wsum, wbuf) at the start: λ(0) = 1, D1 = D2 = 0, an empty window ring
    wbuf (m, m, W) (W = 1 for the estimators without a window)."""
    c0 = np.zeros(C0_LEN)
    c0[C0_LAM] = 1.0
    w = max(int(window), 1)
    return c0, np.zeros((m, m)), np.zeros((m, m)), np.zeros((m, m, w))


def predict_state(Phi: np.ndarray, x: np.ndarray, B: np.ndarray, u: np.ndarray, xp: np.ndarray):
    """(1) x⁻ = Φ x + B u into xp (n,). Φ (n, n), x (n,), B (n, c), u (c,) (c may be 0)."""
    n = x.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += Phi[i, j] * x[j]
        for j in range(u.shape[0]):
            s = s + B[i, j] * u[j]
        xp[i] = s


def sparse_times(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A B (r, c) for A (r, q), B (q, c), by rows: out_i = Σ_q A_iq B_q, the
    terms with A_iq = 0 skipped and the rest added in ascending q (as a plain
    triple loop would); the innermost loop runs along a row (it vectorises).
    ``out`` must not be B."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            out[i, j] = 0.0
        for q in range(A.shape[1]):
            a = A[i, q]
            if a != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += a * B[q, j]


def transpose_square(A: np.ndarray) -> None:
    """A ← Aᵀ in place (n, n)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            t = A[i, j]
            A[i, j] = A[j, i]
            A[j, i] = t


def phi_p_phit(Phi: np.ndarray, P: np.ndarray, T: np.ndarray, A: np.ndarray) -> None:
    """A = Φ P Φᵀ (n, n), with T as scratch (n, n).

    Here and below, terms with a zero entry of Φ or H are skipped (they add
    nothing): the strapdown Φ and the selection matrices H are mostly zeros.
    Both products run by rows (``sparse_times``): T = Φ P, then Aᵀ = Φ Tᵀ
    ((Φ Tᵀ)ⱼᵢ = Σ_q Φⱼq Tᵢq = (T Φᵀ)ᵢⱼ, summed in ascending q)."""
    sparse_times(Phi, P, T)  # T = Φ P
    transpose_square(T)  # T ← (Φ P)ᵀ
    sparse_times(Phi, T, A)  # A = Φ (Φ P)ᵀ = (Φ P Φᵀ)ᵀ
    transpose_square(A)  # A = Φ P Φᵀ


def innovation(y: np.ndarray, H: np.ndarray, xp: np.ndarray, z: np.ndarray) -> float:
    """(8) z = y − H x⁻ into z (m,); returns |z|² = tr(z zᵀ). y (m,), H (m, n)."""
    zz = 0.0
    for j in range(z.shape[0]):
        s = 0.0
        for i in range(xp.shape[0]):
            h = H[j, i]
            if h != 0.0:
                s += h * xp[i]
        z[j] = y[j] - s
        zz += z[j] * z[j]
    return zz


def c0_fold(kind: int, b: float, lam_prev: float, D: float, zz: float) -> float:
    """One entry of the thesis / forget / hybrid estimate: D1 (zz = an entry of z zᵀ)
    or D2 (zz = 1). ``kind``/``b``: the estimator (``policies.C0_*``) and its b."""
    if kind == C0_FORGET:
        return b * D + zz  # D1 = b D1 + z zᵀ,  D2 = b D2 + 1
    d = lam_prev if kind == C0_THESIS else max(lam_prev, 1.0 / b)  # hybrid: max(λ, 1/b)
    return D / d + zz  # (12) D1 = D1/λ(k−1) + z zᵀ,  (13) D2 = D2/λ(k−1) + 1


def window_fold(
    ring: np.ndarray, wpos: int, wcount: int, new_pos: int, new_count: int, wsum: float, zz: float
) -> float:
    """One entry of ``window:W``: put zz in the ring (W,) at wpos, return the new sum.

    (wpos, wcount) are the ring's position and fill before this step, (new_pos,
    new_count) after it; the sum is re-added exactly each time the ring wraps
    (new_pos == 0) so rounding cannot accumulate. C0 = sum / new_count.
    """
    if wcount == ring.shape[0]:
        wsum = wsum - ring[wpos]
    ring[wpos] = zz
    wsum = wsum + zz
    if new_pos == 0:
        wsum = ring[0]
        for i in range(1, new_count):
            wsum = wsum + ring[i]
    return wsum


def c0_update(
    zz: np.ndarray,
    kind: int,
    b: float,
    c0: np.ndarray,
    D1: np.ndarray,
    wsum: np.ndarray,
    wbuf: np.ndarray,
    C0: np.ndarray,
) -> None:
    """Fold z zᵀ (m, m) into the innovation covariance estimate; C0 (m, m) out.

    Every entry follows ``c0_fold`` or ``window_fold``. Updates ``c0`` (D2, wpos,
    wcount), D1 and wsum (m, m) and the ring wbuf (m, m, W) in place; λ(k−1) is
    read from ``c0[C0_LAM]``.
    """
    m = zz.shape[0]
    if kind == C0_WINDOW:  # (14) the mean of z zᵀ over the last W innovations
        W = wbuf.shape[2]
        wpos = int(c0[C0_WPOS])
        wcount = int(c0[C0_WCOUNT])
        new_count = min(wcount + 1, W)
        new_pos = (wpos + 1) % W
        for i in range(m):
            for j in range(m):
                wsum[i, j] = window_fold(
                    wbuf[i, j], wpos, wcount, new_pos, new_count, wsum[i, j], zz[i, j]
                )
                C0[i, j] = wsum[i, j] / new_count
        c0[C0_WPOS] = new_pos
        c0[C0_WCOUNT] = new_count
        return
    lam_prev = c0[C0_LAM]
    D2 = c0_fold(kind, b, lam_prev, c0[C0_D2], 1.0)
    c0[C0_D2] = D2
    for i in range(m):
        for j in range(m):
            D1[i, j] = c0_fold(kind, b, lam_prev, D1[i, j], zz[i, j])
            C0[i, j] = D1[i, j] / D2  # (11) C0 = D1/D2


def mn_matrices(
    H: np.ndarray,
    A: np.ndarray,
    GQG: np.ndarray,
    C0: np.ndarray,
    R: np.ndarray,
    beta: float,
    M: np.ndarray,
    N: np.ndarray,
) -> None:
    """(16) M = H Φ P Φᵀ Hᵀ and (17) N = C0 − H G Q Gᵀ Hᵀ − β R, both (m, m).

    H (m, n); A = Φ P Φᵀ and GQG = G Q Gᵀ (n, n); C0, R (m, m).
    """
    m, n = H.shape
    cols = np.empty((m, n), dtype=np.int64)  # the non-zero columns of each row of H
    count = np.zeros(m, dtype=np.int64)
    for j in range(m):
        for i in range(n):
            if H[j, i] != 0.0:
                cols[j, count[j]] = i
                count[j] += 1
    for j in range(m):
        for k in range(m):
            s = 0.0
            g = 0.0
            for c in range(count[j]):
                i = cols[j, c]
                hji = H[j, i]
                for d in range(count[k]):
                    q = cols[k, d]
                    hkq = H[k, q]
                    s += hji * A[i, q] * hkq
                    g += hji * GQG[i, q] * hkq
            M[j, k] = s
            N[j, k] = C0[j, k] - g - beta * R[j, k]


def _trace_n_pinv_m(N: np.ndarray, M: np.ndarray) -> float:
    """tr(N M⁺) for a symmetric positive semi-definite M (m, m): the pseudo-inverse
    from a cyclic Jacobi eigen-decomposition M = V diag(w) Vᵀ, eigenvalues below
    1e-12 · max|w| treated as zero (a singular M does not blow up algorithm 1)."""
    m = M.shape[0]
    a = M.copy()
    V = np.eye(m)
    for _sweep in range(50):
        off = 0.0
        for p in range(m):
            for q in range(p + 1, m):
                off += a[p, q] * a[p, q]
        if off == 0.0:
            break
        for p in range(m):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                h = a[q, q] - a[p, p]
                if abs(h) + 100.0 * abs(apq) == abs(h):
                    t = apq / h  # θ so large that t = 1/(2θ) (θ² would overflow)
                else:
                    theta = 0.5 * h / apq  # t = sgn θ / (|θ| + √(θ² + 1)) zeroes a[p, q]
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0:
                        t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):  # a ← Jᵀ a J
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(m):  # V ← V J
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    wmax = 0.0
    for i in range(m):
        wmax = max(wmax, abs(a[i, i]))
    total = 0.0  # tr(N M⁺) = Σ_i (vᵢᵀ N vᵢ) / wᵢ over the non-zero eigenvalues
    for i in range(m):
        w = a[i, i]
        if w <= 1e-12 * wmax:
            continue
        s = 0.0
        for j in range(m):
            for k in range(m):
                s += V[j, i] * N[j, k] * V[k, i]
        total += s / w
    return total


def fading_factor(
    policy: int,
    fading: float,
    lambda_max: float,
    warmup: int,
    n_updates: float,
    lam_prev: float,
    m: int,
    trM: float,
    trN: float,
    trR: float,
    M: np.ndarray,
    N: np.ndarray,
) -> float:
    """λk of ``policy``, then the guards and the cap.

    kf: 1; ffkf: the constant c; afkf1/afkf2: 1 during the first ``warmup``
    measurement steps; λ(k−1) held when tr M ≤ ``M_EPS`` · tr R (M carries no
    information then); else (15) or (18) from the traces and, for algorithm 1
    with m > 1, the matrices M, N (m, m). m = 1 (or an isotropic model, where
    M is a multiple of I and the two algorithms coincide): λ = max(1, tr N / tr M).
    """
    if m > 1 and policy == POLICY_AFKF1 and n_updates >= warmup and trM > M_EPS * trR:
        lam = max(1.0, _trace_n_pinv_m(N, M) / m)  # (15) λ = max(1, tr(N M⁻¹)/m)
        return min(lam, lambda_max)
    return fading_factor_traces(
        policy, fading, lambda_max, warmup, n_updates, lam_prev, trM, trN, trR
    )


def fading_factor_traces(
    policy: int,
    fading: float,
    lambda_max: float,
    warmup: int,
    n_updates: float,
    lam_prev: float,
    trM: float,
    trN: float,
    trR: float,
) -> float:
    """``fading_factor`` from the traces alone: every policy for m = 1 or an isotropic
    model, and every policy but algorithm 1 for m > 1 (scalars only, no matrices)."""
    if policy == POLICY_KF:
        lam = 1.0
    elif policy == POLICY_FFKF:
        lam = fading
    elif n_updates < warmup:
        lam = 1.0  # warm-up: the first C0 is a single z zᵀ
    elif trM <= M_EPS * trR:
        lam = lam_prev  # trace(M) guard: hold λ(k−1)
    else:
        lam = max(1.0, trN / trM)  # (18) λ = max(1, tr N / tr M)   (= (15) for m = 1)
    return min(lam, lambda_max)


def fading_factor_of(
    policy: int,
    fading: float,
    lambda_max: float,
    warmup: int,
    c0: np.ndarray,
    M: np.ndarray,
    N: np.ndarray,
    R: np.ndarray,
) -> float:
    """``fading_factor`` for the matrices M, N, R (m, m) and the C0 state ``c0``."""
    m = M.shape[0]
    trM = 0.0
    trN = 0.0
    trR = 0.0
    for i in range(m):
        trM += M[i, i]
        trN += N[i, i]
        trR += R[i, i]
    return fading_factor(
        policy, fading, lambda_max, warmup, c0[C0_NUPD], c0[C0_LAM], m, trM, trN, trR, M, N
    )


def prior_covariance(lam: float, A: np.ndarray, GQG: np.ndarray, Pp: np.ndarray) -> None:
    """(7) P⁻ = λ Φ P Φᵀ + G Q Gᵀ into Pp (n, n); A = Φ P Φᵀ."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            Pp[i, j] = lam * A[i, j] + GQG[i, j]


def prior_covariance_masked(
    lam: float, fade: np.ndarray, A: np.ndarray, GQG: np.ndarray, Pp: np.ndarray
) -> None:
    """(7) on the faded block only: P⁻ = Λ^½ Φ P Φᵀ Λ^½ + G Q Gᵀ into Pp (n, n), with
    Λ = diag(λ where fade[i] > 0, else 1) (fade (n,) of 0/1). For a model whose states
    are not all observable (strapdown: position, yaw): λ inflates only the block the
    measurements correct, so the unobserved covariance is not multiplied every step.
    A congruence, so P⁻ stays symmetric positive semi-definite."""
    n = A.shape[0]
    root = np.sqrt(lam)
    for i in range(n):
        si = root if fade[i] > 0 else 1.0
        for j in range(n):
            sj = root if fade[j] > 0 else 1.0
            Pp[i, j] = si * sj * A[i, j] + GQG[i, j]


def _cholesky_solve(S: np.ndarray, b: np.ndarray, L: np.ndarray, out: np.ndarray) -> None:
    """out = S⁻¹ b for a symmetric positive definite S (m, m) and b (m,); L scratch."""
    m = S.shape[0]
    for i in range(m):  # S = L Lᵀ
        for j in range(i + 1):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    for i in range(m):  # L w = b
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):  # Lᵀ out = w
        s = out[i]
        for k in range(i + 1, m):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


def gain(
    Pp: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    PHt: np.ndarray,
    S: np.ndarray,
    K: np.ndarray,
    L: np.ndarray,
    w: np.ndarray,
) -> float:
    """(9) S = H P⁻ Hᵀ + R and K = P⁻ Hᵀ S⁻¹; returns NIS = zᵀ S⁻¹ z.

    Pp (n, n), H (m, n), R (m, m), z (m,); writes PHt = P⁻ Hᵀ (n, m), S (m, m),
    K (n, m); L (m, m) and w (m,) are scratch.
    """
    m, n = H.shape
    for i in range(n):  # P⁻ Hᵀ
        for j in range(m):
            s = 0.0
            for q in range(n):
                h = H[j, q]
                if h != 0.0:
                    s += Pp[i, q] * h
            PHt[i, j] = s
    for j in range(m):  # S = R + H (P⁻ Hᵀ)
        for k in range(m):
            s = R[j, k]
            for i in range(n):
                h = H[j, i]
                if h != 0.0:
                    s += h * PHt[i, k]
            S[j, k] = s
    if m == 1:
        for i in range(n):
            K[i, 0] = PHt[i, 0] / S[0, 0]  # K = P⁻ Hᵀ / S
        return z[0] * z[0] / S[0, 0]  # NIS = z² / S
    for i in range(n):  # row i of K solves S kᵢ = (P⁻ Hᵀ)ᵢ (S symmetric)
        for j in range(m):
            w[j] = PHt[i, j]
        _cholesky_solve(S, w, L, K[i])
    _cholesky_solve(S, z, L, w)
    nis = 0.0
    for j in range(m):
        nis += z[j] * w[j]  # NIS = zᵀ S⁻¹ z
    return nis


def correct_state(xp: np.ndarray, K: np.ndarray, z: np.ndarray, x: np.ndarray) -> None:
    """x = x⁻ + K z into x (n,); K (n, m), z (m,)."""
    for i in range(xp.shape[0]):
        s = K[i, 0] * z[0]
        for j in range(1, z.shape[0]):
            s += K[i, j] * z[j]
        x[i] = xp[i] + s


def joseph(
    Pp: np.ndarray,
    K: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    T: np.ndarray,
    HP: np.ndarray,
    TH: np.ndarray,
    P: np.ndarray,
) -> None:
    """P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ, then symmetrised, into P (n, n).

    Computed as T = P⁻ − K (H P⁻), then T − (T Hᵀ) Kᵀ + K R Kᵀ: O(n² m), for a
    measurement much smaller than the state (m = 1, the strapdown's m = 3 of 15).
    When m ≥ 2 and 2m ≥ n, ``_joseph_dense`` forms I − K H first instead: with a large
    fading factor P⁻ is far larger than P, and the subtractions above would lose the
    small eigenvalues to rounding (a property test found P slightly indefinite).
    Pp (n, n) is overwritten (scratch); T (n, n), HP (m, n), TH (n, m) scratch.
    Each entry's terms are added in the order of the plain loops
    s = T − Σ_a (T Hᵀ)_ia K_ja, r = Σ_(a,c) K_ia R_ac K_jc (R_ac = 0 skipped except
    (0, 0)), P⁻ ← s + r; the loops over j run innermost (they vectorise).
    """
    n, m = K.shape
    if m >= 2 and 2 * m >= n:  # H about as wide as the state: I − K H first (below)
        _joseph_dense(Pp, K, H, R, T, P)
        return
    Kt = np.empty((m, n))  # Kᵀ: the rows the inner loops run along
    for i in range(n):
        for a in range(m):
            Kt[a, i] = K[i, a]
    sparse_times(H, Pp, HP)  # H P⁻
    for i in range(n):  # T = (I − K H) P⁻ = P⁻ − K (H P⁻)
        for j in range(n):
            T[i, j] = Pp[i, j]
        for a in range(m):
            k = K[i, a]
            for j in range(n):
                T[i, j] -= k * HP[a, j]
    for i in range(n):  # T Hᵀ
        for a in range(m):
            s = 0.0
            for q in range(n):
                h = H[a, q]
                if h != 0.0:
                    s += T[i, q] * h
            TH[i, a] = s
    r = HP[0]  # H P⁻ is used up: its first row holds r (n,)
    for i in range(n):  # Pp = T (I − K H)ᵀ + K R Kᵀ = T − (T Hᵀ) Kᵀ + K R Kᵀ
        for a in range(m):  # s (in T's row i) = T − (T Hᵀ) Kᵀ
            t = TH[i, a]
            for j in range(n):
                T[i, j] -= t * Kt[a, j]
        k = K[i, 0] * R[0, 0]
        for j in range(n):
            r[j] = k * Kt[0, j]
        for a in range(m):
            for c in range(m):
                if a + c > 0 and R[a, c] != 0.0:
                    k = K[i, a] * R[a, c]
                    for j in range(n):
                        r[j] += k * Kt[c, j]
        for j in range(n):
            Pp[i, j] = T[i, j] + r[j]
    for i in range(n):  # symmetrise
        for j in range(n):
            P[i, j] = (Pp[i, j] + Pp[j, i]) / 2.0


def _joseph_dense(
    Pp: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray, T: np.ndarray, P: np.ndarray
) -> None:
    """The textbook Joseph form: A = I − K H (n, n), P = A P⁻ Aᵀ + K R Kᵀ, symmetrised.

    O(n³); its entries of A are small when the measurement pins the state, so the
    products keep P positive semi-definite to rounding. Pp (n, n) is overwritten, T
    scratch."""
    n, m = K.shape
    A = np.empty((n, n))
    for i in range(n):  # A = I − K H
        for j in range(n):
            s = 1.0 if i == j else 0.0
            for a in range(m):
                s -= K[i, a] * H[a, j]
            A[i, j] = s
    for i in range(n):  # T = A P⁻
        for j in range(n):
            s = 0.0
            for q in range(n):
                s += A[i, q] * Pp[q, j]
            T[i, j] = s
    for i in range(n):  # P = T Aᵀ + K R Kᵀ
        for j in range(n):
            s = 0.0
            for q in range(n):
                s += T[i, q] * A[j, q]
            for a in range(m):
                for c in range(m):
                    s += K[i, a] * R[a, c] * K[j, c]
            Pp[i, j] = s
    for i in range(n):  # symmetrise
        for j in range(n):
            P[i, j] = (Pp[i, j] + Pp[j, i]) / 2.0


#: every function above, for ``imu_tui.jit.compiled(loop, HELPERS)``
HELPERS = (
    predict_state,
    sparse_times,
    transpose_square,
    phi_p_phit,
    innovation,
    c0_fold,
    window_fold,
    c0_update,
    mn_matrices,
    _trace_n_pinv_m,
    fading_factor_traces,
    fading_factor,
    fading_factor_of,
    prior_covariance,
    prior_covariance_masked,
    _cholesky_solve,
    gain,
    correct_state,
    joseph,
    _joseph_dense,
)
