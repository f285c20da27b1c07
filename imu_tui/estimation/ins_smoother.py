"""Smoothing the strapdown model's forward pass (``--batch --model ins --smooth``).

Two methods over one filter's recorded forward run (``InsBank.record``):

``rts`` — Rauch–Tung–Striebel on the closed-loop error state. The forward pass
keeps the nominal state x⁺_k (after its injection) and resets δx to 0 after each
update, so its prior error mean is Φ 0 = 0 and its posterior error mean is the
injected δx_inj,k (0 on predict-only samples): x⁺_k = x⁻_k ⊕ δx_inj,k. Write the
smoothed state relative to the forward posterior, xˢ_k = x⁺_k ⊕ δxˢ_k. The RTS
step x̂ˢ_k = x̂_k + C_k (x̂ˢ_{k+1} − x̂⁻_{k+1}) in these error coordinates has
x̂_k ↦ 0 (relative to x⁺_k) and x̂ˢ_{k+1} − x̂⁻_{k+1} ↦ δxˢ_{k+1} + δx_inj,{k+1}
(relative to x⁻_{k+1}, to first order in δθ), so::

    δxˢ_{N−1} = 0,                       Pˢ_{N−1} = P_{N−1}
    C_k   = P_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹    (Cholesky of P⁻_{k+1}; C_kᵀ = P⁻⁻¹ Φ P_k)
    δxˢ_k = C_k (δxˢ_{k+1} + δx_inj,{k+1})
    Pˢ_k  = P_k + C_k (Pˢ_{k+1} − P⁻_{k+1}) C_kᵀ, symmetrised
    xˢ_k  = x⁺_k ⊕ δxˢ_k                 (``strapdown.inject``: p, v, exp(δθ) ⊗ q, biases)

P⁻_{k+1} is the prior the filter used, λ included (a fading factor acts as
extra process noise, so the cross covariance of x_{k+1} and x_k stays Φ P_k);
Φ_{k+1} is rebuilt from the recorded C_m, f − b_a, Δt (``error_transition``).
The zero-velocity updates then correct the velocity, position and attitude of
each stride from both of its stances.

``linear`` — x-io's Gait-Tracking drift removal, on our forward pass: velocity
0 over every still sample; over each moving span s..e−1 between two stances
(e the first still sample after it) the forward velocity minus a ramp that
is 0 at the span's start (the time of sample s − 1) and reaches
d = v⁻_e, the velocity the forward pass predicted for the stance start before
its update (v⁺_e − δv_inj,e), at t_e::

    v_k = v⁺_k − d (Σ_{j=s..k} Δt_j) / (Σ_{j=s..e} Δt_j)      (so v_e = 0)

then position re-integrated from the first aligned sample,
p_k = p_{k−1} + ½ (v_{k−1} + v_k) Δt_k (the forward mechanisation's update for a
constant acceleration over the interval). A moving span with no stance after it
(the end of the recording) keeps the forward velocity. Attitude and biases stay
the forward pass's.

Memory: the backward pass needs the whole forward run. ``rts`` keeps per sample
and filter the packed P and P⁻ (2 × 120 floats), δx_inj (15) and C_m, f − b_a,
Δt (13): ``RTS_BYTES = 2144`` bytes; ``linear`` keeps δx_inj: ``LINEAR_BYTES = 120``.
While smoothing, one filter's records are joined into one array chunk by chunk
(each chunk freed once copied) and its output δxˢ and diag Pˢ (30 floats, 240
bytes) is written; the nominal state is smoothed in place.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from imu_tui.jit import compiled

from .ins import RECORD_ALL, RECORD_INJECTIONS, InsOutput, euler_angles
from .recursion import sparse_times
from .smoother import HeldRun, check_limit
from .strapdown import (
    I_V,
    PACKED,
    STATE_DIM,
    error_transition,
    inject,
    quat_exp,
    quat_mul,
    quat_normalize,
    unpack_upper,
)

#: bytes ``rts`` keeps per sample and filter (P, P⁻ packed; δx_inj; C_m, f − b_a, Δt)
RTS_BYTES = 8 * (2 * PACKED + STATE_DIM + 13)
#: bytes ``linear`` keeps per sample and filter (δx_inj)
LINEAR_BYTES = 8 * STATE_DIM
#: bytes of one filter's smoothing output per sample (δxˢ, diag Pˢ)
OUTPUT_BYTES = 8 * 2 * STATE_DIM
METHODS = ("rts", "linear")
#: what ``InsSmoother`` keeps per field: (the shape of a row, dtype)
_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "dt": ((), np.float64),
    "still": ((), np.bool_),
    "nav": ((16,), np.float64),
    "dx": ((STATE_DIM,), np.float64),
    "P": ((PACKED,), np.float64),
    "P_prior": ((PACKED,), np.float64),
    "phi": ((13,), np.float64),
}


def _cholesky(M: np.ndarray, L: np.ndarray) -> None:
    """M = L Lᵀ (n, n), L lower triangular, for a symmetric positive definite M."""
    n = M.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
        for j in range(i + 1, n):
            L[i, j] = 0.0


def _cholesky_solve_rows(L: np.ndarray, B: np.ndarray, X: np.ndarray) -> None:
    """X = (L Lᵀ)⁻¹ B (n, n) for the factor L of ``_cholesky``, every column of B at
    once: forward substitution L Y = B, then back substitution Lᵀ X = Y, by rows (the
    inner loops run along a row, so they vectorise). X may be B."""
    n = L.shape[0]
    for i in range(n):  # L Y = B:  Y_i = (B_i − Σ_{k<i} L_ik Y_k) / L_ii
        for j in range(n):
            X[i, j] = B[i, j]
        for k in range(i):
            a = L[i, k]
            for j in range(n):
                X[i, j] -= a * X[k, j]
        d = L[i, i]
        for j in range(n):
            X[i, j] /= d
    for i in range(n - 1, -1, -1):  # Lᵀ X = Y:  X_i = (Y_i − Σ_{k>i} L_ki X_k) / L_ii
        for k in range(i + 1, n):
            a = L[k, i]
            for j in range(n):
                X[i, j] -= a * X[k, j]
        d = L[i, i]
        for j in range(n):
            X[i, j] /= d


def ins_rts_loop(
    P_post: np.ndarray,
    P_prior: np.ndarray,
    phi: np.ndarray,
    dx_inj: np.ndarray,
    dxs: np.ndarray,
    ps_diag: np.ndarray,
) -> None:
    """The backward pass (module doc) over N aligned samples of one filter.

    P_post, P_prior (N, 120) packed P_k, P⁻_k; phi (N, 13) C_m, f − b_a (m/s²), Δt (s)
    of Φ_k; dx_inj (N, 15) the injected δx. Writes dxs (N, 15) δxˢ_k (relative to
    the forward posterior, [m, m/s, rad, m/s², rad/s]) and ps_diag (N, 15) diag Pˢ_k.
    The gain is kept transposed, X = C_kᵀ = (P⁻_{k+1})⁻¹ Φ_{k+1} P_k, so that every
    product below runs along rows.
    """
    n = STATE_DIM
    N = P_post.shape[0]
    if N == 0:
        return
    Pk = np.zeros((n, n))
    Mk = np.zeros((n, n))
    Ps = np.zeros((n, n))
    Phi = np.zeros((n, n))
    X = np.zeros((n, n))
    L = np.zeros((n, n))
    CD = np.zeros((n, n))
    e = np.zeros(n)
    Cm = np.zeros((3, 3))
    ab = np.zeros(3)
    zero3 = np.zeros(3)
    unpack_upper(P_post[N - 1], Ps)  # Pˢ_{N−1} = P_{N−1}
    for i in range(n):
        dxs[N - 1, i] = 0.0  # δxˢ_{N−1} = 0
        ps_diag[N - 1, i] = Ps[i, i]
    for k in range(N - 2, -1, -1):
        unpack_upper(P_post[k], Pk)
        unpack_upper(P_prior[k + 1], Mk)
        for i in range(3):
            for j in range(3):
                Cm[i, j] = phi[k + 1, 3 * i + j]
            ab[i] = phi[k + 1, 9 + i]
        error_transition(Cm, ab, zero3, phi[k + 1, 12], Phi)  # Φ_{k+1}
        sparse_times(Phi, Pk, X)  # X ← Φ P_k
        _cholesky(Mk, L)  # P⁻_{k+1} = L Lᵀ
        _cholesky_solve_rows(L, X, X)  # X = C_kᵀ = P⁻⁻¹ Φ P_k
        for i in range(n):
            e[i] = dxs[k + 1, i] + dx_inj[k + 1, i]  # δxˢ_{k+1} + δx_inj,{k+1}
        for i in range(n):
            dxs[k, i] = 0.0
        for q in range(n):  # δxˢ_k = C_k e = Xᵀ e
            a = e[q]
            for i in range(n):
                dxs[k, i] += X[q, i] * a
        for i in range(n):  # Ps ← D = Pˢ_{k+1} − P⁻_{k+1}
            for j in range(n):
                Ps[i, j] -= Mk[i, j]
        for i in range(n):  # CD = C D:  row i = Σ_q X_qi D_q
            for j in range(n):
                CD[i, j] = 0.0
            for q in range(n):
                a = X[q, i]
                for j in range(n):
                    CD[i, j] += a * Ps[q, j]
        for i in range(n):  # Pk ← Pˢ_k = P_k + CD Cᵀ:  row i += Σ_q CD_iq X_q
            for q in range(n):
                a = CD[i, q]
                for j in range(n):
                    Pk[i, j] += a * X[q, j]
        for i in range(n):  # symmetrised
            for j in range(n):
                Ps[i, j] = 0.5 * (Pk[i, j] + Pk[j, i])
            ps_diag[k, i] = Ps[i, i]


def apply_loop(nav: np.ndarray, dxs: np.ndarray, out: np.ndarray) -> None:
    """out = nav ⊕ δxˢ per sample: nav, out (N, 16) [p, v, q, b_a, b_g]; dxs (N, 15)."""
    for k in range(nav.shape[0]):
        for i in range(16):
            out[k, i] = nav[k, i]
        inject(out[k, 0:3], out[k, 3:6], out[k, 6:10], out[k, 10:13], out[k, 13:16], dxs[k])


def linear_drift_loop(
    dt: np.ndarray,
    still: np.ndarray,
    v: np.ndarray,
    dv_inj: np.ndarray,
    p0: np.ndarray,
    v_out: np.ndarray,
    p_out: np.ndarray,
) -> None:
    """``linear`` (module doc) over N aligned samples: dt (N,) s, still (N,) bool, v (N, 3)
    forward posterior velocity, dv_inj (N, 3) its injected δv, p0 (3,) the forward
    position at the first sample, m. Writes v_out (N, 3) m/s and p_out (N, 3) m."""
    N = dt.shape[0]
    k = 0
    while k < N:
        if still[k]:
            for i in range(3):
                v_out[k, i] = 0.0
            k += 1
            continue
        e = k
        while e < N and not still[e]:
            e += 1
        if e == N:  # no stance after it: unchanged
            for j in range(k, N):
                for i in range(3):
                    v_out[j, i] = v[j, i]
        else:
            den = 0.0
            for j in range(k, e + 1):
                den += dt[j]  # t_e − t_{s−1}
            num = 0.0
            for j in range(k, e):
                num += dt[j]  # t_j − t_{s−1}
                for i in range(3):
                    d = v[e, i] - dv_inj[e, i]  # v⁻_e: before the stance's first update
                    v_out[j, i] = v[j, i] - d * (num / den)
        k = e
    for k in range(N):
        for i in range(3):
            if k == 0:
                p_out[k, i] = p0[i]
            else:
                p_out[k, i] = p_out[k - 1, i] + 0.5 * (v_out[k - 1, i] + v_out[k, i]) * dt[k]


_HELPERS = (
    sparse_times,
    _cholesky,
    _cholesky_solve_rows,
    error_transition,
    unpack_upper,
    inject,
    quat_exp,
    quat_mul,
    quat_normalize,
)


def rts_kernel() -> Callable:
    """``ins_rts_loop``, compiled with numba when it is available."""
    return compiled(ins_rts_loop, _HELPERS)


def apply_kernel() -> Callable:
    """``apply_loop``, compiled with numba when it is available."""
    return compiled(apply_loop, _HELPERS)


def linear_kernel() -> Callable:
    """``linear_drift_loop``, compiled with numba when it is available."""
    return compiled(linear_drift_loop)


def record_mode(method: str) -> str:
    """The ``InsBank.record`` a method needs."""
    if method not in METHODS:
        raise ValueError(f"smoothing method: one of {', '.join(METHODS)}, got {method!r}")
    return RECORD_ALL if method == "rts" else RECORD_INJECTIONS


def bytes_per_sample(method: str) -> int:
    """Bytes one filter's records keep per sample for ``method``."""
    return RTS_BYTES if record_mode(method) == RECORD_ALL else LINEAR_BYTES


class InsSmoother:
    """Collects one strapdown filter's forward pass chunk by chunk; ``smooth()`` runs
    ``method`` (``"rts"`` or ``"linear"``) over it.

    Args:
        method: ``"rts"`` or ``"linear"`` (module doc).
        max_samples: refuse (``ValueError``) a stream longer than this.
    """

    def __init__(self, method: str = "rts", max_samples: int | None = None) -> None:
        self.mode = record_mode(method)
        self.method = method
        self.max_samples = max_samples
        self.samples = 0
        # per field, the chunks: dt, still, nav (n, 16) = the forward posterior
        # [p, v, q, b_a, b_g], and the records dx (+ P, P_prior, phi for rts)
        self._parts: dict[str, list] = {k: [] for k in _FIELDS}

    def add(self, dt: np.ndarray, still: np.ndarray, out: InsOutput) -> None:
        """Record one chunk: dt (n,) s and still (n,) bool as the filter used them, and
        its ``InsOutput`` from a bank recording ``record_mode(method)``."""
        n = int(np.shape(dt)[0])
        check_limit(f"--smooth {self.method}", self.samples + n, self.max_samples,
                    bytes_per_sample(self.method))  # fmt: skip
        rec = out.recorded
        if rec is None or (self.mode == RECORD_ALL and rec.P.shape[0] != n):
            raise ValueError(
                f"smoother: the strapdown bank did not record what {self.method} needs"
            )
        parts = self._parts
        parts["dt"].append(np.array(dt, dtype=np.float64))
        parts["still"].append(np.array(still, dtype=np.bool_))
        parts["nav"].append(np.hstack([out.p, out.v, out.q, out.bias, out.gyro_bias]))
        parts["dx"].append(rec.dx)
        if self.mode == RECORD_ALL:
            parts["P"].append(rec.P)
            parts["P_prior"].append(rec.P_prior)
            parts["phi"].append(rec.phi)
        self.samples += n

    def _join(self, name: str) -> np.ndarray:
        """One field's chunks as one array, each chunk freed once copied (the peak is
        the joined array plus one chunk, not two copies of the field)."""
        parts = self._parts[name]
        self._parts[name] = []
        shape, dtype = _FIELDS[name]
        out = np.empty((sum(len(c) for c in parts), *shape), dtype=dtype)
        at = 0
        for i in range(len(parts)):
            n = len(parts[i])
            out[at : at + n] = parts[i]
            parts[i] = None  # free it
            at += n
        return out

    def smooth(self) -> dict[str, np.ndarray]:
        """Smoothed navigation over everything added, NaN where the forward pass is:
        ``p`` (N, 3) m, ``v`` (N, 3) m/s, ``q`` (N, 4), ``rpy`` (N, 3) rad, ``bias``
        (N, 3) m/s², ``gyro_bias`` (N, 3) rad/s; ``rts`` adds ``dx`` (N, 15) δxˢ and
        ``P_diag`` (N, 15) diag Pˢ (NaN before the alignment). It consumes the
        records: call it once."""
        out = self._join("nav")  # smoothed in place
        N = out.shape[0]
        aligned = np.flatnonzero(np.isfinite(out[:, 0]))
        k0 = int(aligned[0]) if aligned.size else N
        dt = self._join("dt")[k0:]
        still = self._join("still")[k0:]
        dx_inj = self._join("dx")[k0:]
        extra: dict[str, np.ndarray] = {}
        if self.method == "rts":
            P = self._join("P")[k0:]
            Pp = self._join("P_prior")[k0:]
            phi = self._join("phi")[k0:]
            dxs = np.full((N, STATE_DIM), np.nan)
            pd = np.full((N, STATE_DIM), np.nan)
            rts_kernel()(P, Pp, phi, dx_inj, dxs[k0:], pd[k0:])
            del P, Pp, phi
            apply_kernel()(out[k0:], dxs[k0:], out[k0:])  # x⁺ ⊕ δxˢ (out may be nav)
            extra = {"dx": dxs, "P_diag": pd}
        elif N > k0:
            v_out = np.empty((N - k0, 3))
            p_out = np.empty((N - k0, 3))
            linear_kernel()(dt, still, np.ascontiguousarray(out[k0:, 3:6]),
                            np.ascontiguousarray(dx_inj[:, I_V : I_V + 3]),
                            out[k0, 0:3].copy(), v_out, p_out)  # fmt: skip
            out[k0:, 0:3] = p_out
            out[k0:, 3:6] = v_out
        return {
            "p": out[:, 0:3],
            "v": out[:, 3:6],
            "q": out[:, 6:10],
            "rpy": euler_angles(out[:, 6:10]),
            "bias": out[:, 10:13],
            "gyro_bias": out[:, 13:16],
            **extra,
        }


class InsSmoothedRun(HeldRun):
    """``--batch --model ins --smooth [rts|linear]``: ``HeldRun`` with an ``InsSmoother``
    per filter. ``release()`` yields the chunks with v (x), p, q, rpy and the biases of
    every filter smoothed (``linear``: v and p change, the rest is the forward pass's);
    λ, gain and NIS stay the forward pass's."""

    def __init__(self, labels: tuple[str, ...], method: str = "rts") -> None:
        super().__init__(labels, self.bytes_per_sample(len(labels), method))
        self.method = method
        self.record = record_mode(method)
        self._smoothers = {f: InsSmoother(method, self.max_samples) for f in labels}

    @staticmethod
    def bytes_per_sample(n_filters: int, method: str = "rts") -> int:
        """Bytes held per sample: the estimates (t, Δt, still; a, v_meas, v_true (3 each);
        per filter v, λ, K, NIS, b_a, p, rpy, b_g (3 each) and q (4)), per filter the
        smoother's copy of the nominal state (16), Δt, still and its records, and while
        one filter is smoothed, its output (δxˢ, diag Pˢ, rpy) and the velocity
        columns ``linear`` copies (6 floats)."""
        held = 8 * (2 + 9) + 1
        per_filter = 8 * 28 + 8 * 16 + 9 + bytes_per_sample(method)
        return held + n_filters * per_filter + OUTPUT_BYTES + 8 * (3 + 6)

    def _record(self, est: Any) -> None:
        for f in self.labels:
            self._smoothers[f].add(est.dt_s, est.still, est.filters[f])

    def _smoothed(self, label: str) -> dict[str, np.ndarray]:
        s = self._smoothers[label].smooth()
        self._smoothers[label] = InsSmoother(self.method, self.max_samples)  # free the records
        return {
            "x": s["v"],
            "p": s["p"],
            "q": s["q"],
            "rpy": s["rpy"],
            "bias": s["bias"],
            "gyro_bias": s["gyro_bias"],
        }
