"""Rauch–Tung–Striebel smoothing of the ``zupt`` model's forward pass (``--smooth``).

The forward pass is the filter bank's own output (x = [v, b] and λ per sample
and axis); the smoother rebuilds the covariances the filter used from the same
recursion (it depends only on Δt, λ and which samples had a measurement)::

    P⁻[k] = λ[k] Φ[k] P[k−1] Φ[k]ᵀ + Q[k]          (7)  (λ = 1 on predict-only steps)
    K     = P⁻[k] Hᵀ / (H P⁻[k] Hᵀ + R),  P[k] = (I − K H) P⁻[k] (I − K H)ᵀ + K R Kᵀ
    x⁻[k] = Φ[k] x[k−1] + B[k] u[k]

and runs backwards from the last sample (x̂[N−1] = x[N−1], P̂[N−1] = P[N−1])::

    C[k]  = P[k] Φ[k+1]ᵀ P⁻[k+1]⁻¹                  (RTS gain)
    x̂[k]  = x[k] + C[k] (x̂[k+1] − x⁻[k+1])
    P̂[k]  = P[k] + C[k] (P̂[k+1] − P⁻[k+1]) C[k]ᵀ

so the velocity between two stops is corrected from both ends. With a fading
policy the recorded P⁻ includes λ, i.e. the smoother uses the model the filter
actually ran with.

Memory: the backward pass needs the whole forward pass. Per sample it keeps
Δt (8 bytes) and, per axis, x, x⁻ (2 floats each) and P, P⁻ (3 floats each:
symmetric 2×2): ``BYTES_PER_SAMPLE_AXIS = 80`` bytes per axis and filter, all
float64 arrays (while smoothing, one record at a time is joined into one
array: at most 24 more bytes per sample and axis). ``max_samples`` bounds it:
``add`` raises a ``ValueError`` naming the limit when a stream passes it
(before allocating).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from . import kernels
from .models import ModelSpec
from .zupt import noise_densities

#: bytes kept per sample, per axis and filter (x, x⁻: 2 floats; P, P⁻: 3 floats)
BYTES_PER_SAMPLE_AXIS = 80
#: bytes kept per sample for Δt
BYTES_PER_SAMPLE = 8


def covariance_loop(
    dt: np.ndarray,
    lam: np.ndarray,
    has_meas: np.ndarray,
    phi: float,
    qa: float,
    qb: float,
    r: float,
    p: np.ndarray,
    P_prior: np.ndarray,
    P_post: np.ndarray,
) -> None:
    """The forward covariance recursion of one axis (see the module doc).

    dt (N,) s; lam (N,) λ of each step (NaN or ignored on predict-only steps);
    has_meas (N,) bool; phi: Φ[0, 0]; qa, qb: noise densities already scaled by
    the model error's q; r: R. ``p`` (3,) = [P00, P01, P11] before the first
    sample, updated in place. Writes P⁻ and P as [P00, P01, P11] rows into
    ``P_prior`` and ``P_post`` (N, 3).
    """
    p00, p01, p11 = p[0], p[1], p[2]
    for k in range(dt.shape[0]):
        d = dt[k]
        q00 = qa * d + qb * d * d * d / 3.0  # Q = [[qa Δt + qb Δt³/3, −qb Δt²/2],
        q01 = -qb * d * d / 2.0  #                [−qb Δt²/2, qb Δt]]
        q11 = qb * d
        a00 = phi * phi * p00 - 2.0 * phi * d * p01 + d * d * p11  # Φ P Φᵀ
        a01 = phi * p01 - d * p11
        a11 = p11
        lk = lam[k] if has_meas[k] else 1.0
        m00 = lk * a00 + q00  # (7) P⁻ = λ Φ P Φᵀ + Q
        m01 = lk * a01 + q01
        m11 = lk * a11 + q11
        P_prior[k, 0] = m00
        P_prior[k, 1] = m01
        P_prior[k, 2] = m11
        if has_meas[k]:
            S = m00 + r  # S = H P⁻ Hᵀ + R
            K0 = m00 / S  # K = P⁻ Hᵀ S⁻¹
            K1 = m01 / S
            g = 1.0 - K0
            p00 = g * g * m00 + K0 * K0 * r  # Joseph form, H = [1, 0]
            p01 = g * (m01 - K1 * m00) + K0 * K1 * r
            p11 = K1 * K1 * m00 - 2.0 * K1 * m01 + m11 + K1 * K1 * r
        else:
            p00, p01, p11 = m00, m01, m11
        P_post[k, 0] = p00
        P_post[k, 1] = p01
        P_post[k, 2] = p11
    p[0] = p00
    p[1] = p01
    p[2] = p11


def rts_loop(
    dt: np.ndarray,
    phi: float,
    x: np.ndarray,
    x_prior: np.ndarray,
    P_post: np.ndarray,
    P_prior: np.ndarray,
    xs: np.ndarray,
    Ps: np.ndarray,
) -> None:
    """The backward pass of one axis: x, x⁻ (N, 2), P, P⁻ (N, 3) in; x̂ (N, 2), P̂ (N, 3) out."""
    N = dt.shape[0]
    if N == 0:
        return
    xs[N - 1, 0] = x[N - 1, 0]
    xs[N - 1, 1] = x[N - 1, 1]
    for j in range(3):
        Ps[N - 1, j] = P_post[N - 1, j]
    for k in range(N - 2, -1, -1):
        d = dt[k + 1]
        p00, p01, p11 = P_post[k, 0], P_post[k, 1], P_post[k, 2]
        m00, m01, m11 = P_prior[k + 1, 0], P_prior[k + 1, 1], P_prior[k + 1, 2]
        # P Φᵀ with Φ = [[φ, −Δt], [0, 1]]
        f00 = p00 * phi - p01 * d
        f01 = p01
        f10 = p01 * phi - p11 * d
        f11 = p11
        det = m00 * m11 - m01 * m01
        i00, i01, i11 = m11 / det, -m01 / det, m00 / det  # (P⁻)⁻¹
        c00 = f00 * i00 + f01 * i01  # C = P Φᵀ (P⁻)⁻¹
        c01 = f00 * i01 + f01 * i11
        c10 = f10 * i00 + f11 * i01
        c11 = f10 * i01 + f11 * i11
        e0 = xs[k + 1, 0] - x_prior[k + 1, 0]  # x̂[k+1] − x⁻[k+1]
        e1 = xs[k + 1, 1] - x_prior[k + 1, 1]
        xs[k, 0] = x[k, 0] + c00 * e0 + c01 * e1
        xs[k, 1] = x[k, 1] + c10 * e0 + c11 * e1
        D00 = Ps[k + 1, 0] - m00  # P̂[k+1] − P⁻[k+1]
        D01 = Ps[k + 1, 1] - m01
        D11 = Ps[k + 1, 2] - m11
        t00 = c00 * D00 + c01 * D01  # C D
        t01 = c00 * D01 + c01 * D11
        t10 = c10 * D00 + c11 * D01
        t11 = c10 * D01 + c11 * D11
        Ps[k, 0] = p00 + t00 * c00 + t01 * c01  # P + C D Cᵀ
        Ps[k, 1] = p01 + t00 * c10 + t01 * c11
        Ps[k, 2] = p11 + t10 * c10 + t11 * c11


_FAST: tuple[Callable, Callable] | None = None


def _loops() -> tuple[Callable, Callable]:
    """(covariance_loop, rts_loop), compiled with numba when it is available."""
    global _FAST
    if _FAST is not None:
        return _FAST
    if not kernels.numba_available():
        return covariance_loop, rts_loop
    import numba

    jit = numba.njit(cache=True, nogil=True)
    _FAST = (jit(covariance_loop), jit(rts_loop))
    return _FAST


class ZuptSmoother:
    """Collects one zupt filter's forward pass chunk by chunk; ``smooth()`` runs RTS.

    Args:
        spec: the ``zupt`` ModelSpec the bank ran (noise, R, P0, model error).
        max_samples: refuse (``ValueError``) a stream longer than this.
    """

    def __init__(self, spec: ModelSpec, max_samples: int | None = None) -> None:
        if spec.name != "zupt":
            raise ValueError(f"spec: the smoother is for the zupt model, got {spec.name!r}")
        self.spec = spec
        self.max_samples = max_samples
        A = spec.n_axes
        self.samples = 0
        self._p = [np.array([spec.p0, 0.0, spec.p0]) for _ in range(A)]
        self._x_last = np.zeros((A, 2))
        self._dt: list[np.ndarray] = []
        self._x: list[np.ndarray] = []  # (n, A, 2)
        self._xp: list[np.ndarray] = []  # (n, A, 2)
        self._P: list[np.ndarray] = []  # (n, A, 3)
        self._Pp: list[np.ndarray] = []  # (n, A, 3)

    @staticmethod
    def bytes_per_sample(n_axes: int) -> int:
        """Memory the smoother keeps per sample for ``n_axes`` axes, bytes."""
        return BYTES_PER_SAMPLE + BYTES_PER_SAMPLE_AXIS * n_axes

    def add(
        self,
        dt: np.ndarray,
        u: np.ndarray,
        has_meas: np.ndarray,
        v: np.ndarray,
        bias: np.ndarray,
        lam: np.ndarray,
    ) -> None:
        """Record one chunk of the forward pass.

        dt (n,) s (the Δt the filter used); u (n, A) m/s² input; has_meas (n,) bool;
        v (n, A) m/s and bias (n, A) m/s², the filter's posterior; lam (n, A) its λ.
        """
        n = int(np.shape(dt)[0])
        if self.max_samples is not None and self.samples + n > self.max_samples:
            raise ValueError(
                f"--smooth keeps the whole forward pass in memory "
                f"({self.bytes_per_sample(self.spec.n_axes)} bytes per sample per filter) "
                f"and stops at {self.max_samples} samples; run without --smooth or split the file"
            )
        spec = self.spec
        e = spec.error
        qa, qb = noise_densities(spec)
        cov, _ = _loops()
        dt = np.ascontiguousarray(dt, dtype=np.float64)
        hm = np.ascontiguousarray(has_meas, dtype=np.bool_)
        u = np.asarray(u, dtype=np.float64)
        A = spec.n_axes
        x = np.stack([np.asarray(v, dtype=float), np.asarray(bias, dtype=float)], axis=2)
        prev = np.concatenate([self._x_last[None], x[:-1]], axis=0)  # x[k−1] (n, A, 2)
        xp = np.empty_like(x)
        xp[:, :, 0] = e.phi * prev[:, :, 0] - dt[:, None] * prev[:, :, 1] + dt[:, None] * u
        xp[:, :, 1] = prev[:, :, 1]  # x⁻ = Φ x + B u
        P = np.empty((n, A, 3))
        Pp = np.empty((n, A, 3))
        for a in range(A):
            Pa = np.empty((n, 3))
            Ppa = np.empty((n, 3))
            lam_a = np.ascontiguousarray(lam[:, a], dtype=np.float64)
            cov(dt, lam_a, hm, e.phi, qa * e.q, qb * e.q, spec.r * e.r, self._p[a], Ppa, Pa)
            P[:, a] = Pa
            Pp[:, a] = Ppa
        if n:
            self._x_last = x[-1].copy()
        self._dt.append(dt.copy())
        self._x.append(x)
        self._xp.append(xp)
        self._P.append(P)
        self._Pp.append(Pp)
        self.samples += n

    def smooth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(v̂ (N, A) m/s, b̂ (N, A) m/s², P̂ (N, A, 3)) over everything added."""
        _, rts = _loops()
        A = self.spec.n_axes
        dt = np.concatenate(self._dt) if self._dt else np.empty(0)
        N = dt.shape[0]
        xs = np.empty((N, A, 2))
        Ps = np.empty((N, A, 3))
        if N == 0:
            return xs[:, :, 0], xs[:, :, 1], Ps
        # one record at a time, freeing its chunks: the peak is one extra copy of it
        x = np.concatenate(self._x)
        self._x = [x]
        xp = np.concatenate(self._xp)
        self._xp = [xp]
        P = np.concatenate(self._P)
        self._P = [P]
        Pp = np.concatenate(self._Pp)
        self._Pp = [Pp]
        for a in range(A):
            xa = np.empty((N, 2))
            Pa = np.empty((N, 3))
            rts(
                dt,
                self.spec.error.phi,
                np.ascontiguousarray(x[:, a]),
                np.ascontiguousarray(xp[:, a]),
                np.ascontiguousarray(P[:, a]),
                np.ascontiguousarray(Pp[:, a]),
                xa,
                Pa,
            )
            xs[:, a] = xa
            Ps[:, a] = Pa
        return xs[:, :, 0].copy(), xs[:, :, 1].copy(), Ps


#: memory --smooth may use for the held forward pass (estimates + smoother), bytes
SMOOTH_MEMORY_BYTES = 1 << 30


class SmoothedRun:
    """``--batch --smooth``: holds the pipeline's estimate chunks, smooths, releases them.

    ``add(est)`` takes an estimate chunk (fields ``dt_s``, ``a_mps2``, ``still``,
    ``filters`` of ``FilterOutput`` with ``x``, ``bias``, ``lam``) and records it;
    ``release()`` yields the same chunks with ``x`` and ``bias`` of every filter
    replaced by the smoothed ones (λ, gain and NIS stay the forward pass's).
    Memory is bounded by ``SMOOTH_MEMORY_BYTES``: see ``max_samples``.
    """

    def __init__(self, spec: ModelSpec, labels: tuple[str, ...]) -> None:
        self.spec = spec
        self.labels = labels
        self.max_samples = SMOOTH_MEMORY_BYTES // self.bytes_per_sample(spec.n_axes, len(labels))
        self._smoothers = {f: ZuptSmoother(spec, self.max_samples) for f in labels}
        self._held: list = []

    @staticmethod
    def bytes_per_sample(n_axes: int, n_filters: int) -> int:
        """Bytes held per sample: the estimates (t, Δt, still; a, v_meas, v_true per axis;
        x, λ, K, NIS, b per axis and filter) plus the smoother's records."""
        held = 8 * (2 + 3 * n_axes + 5 * n_axes * n_filters) + 1
        return held + n_filters * ZuptSmoother.bytes_per_sample(n_axes)

    def add(self, est: Any) -> None:
        """Record one chunk (``ValueError`` past ``max_samples``)."""
        if len(est) == 0:
            return
        for f in self.labels:
            out = est.filters[f]
            self._smoothers[f].add(
                est.dt_s,
                est.a_mps2,
                est.still,
                out.x,
                out.bias,
                out.lam,
            )
        # own copy of t: a reader's t_s may be a view that keeps its whole table alive
        self._held.append(replace(est, t_s=np.array(est.t_s, dtype=np.float64)))

    def release(self) -> Iterator[Any]:
        """The held chunks, in order, with smoothed velocity and bias."""
        smoothed = {}
        for f in self.labels:
            vs, bs, _ = self._smoothers[f].smooth()
            smoothed[f] = (vs, bs)
            self._smoothers[f] = ZuptSmoother(self.spec, self.max_samples)  # free the records
        start = 0
        held, self._held = self._held, []
        for est in held:
            n = len(est)
            filters = dict(est.filters)
            for f in self.labels:
                vs, bs = smoothed[f]
                filters[f] = replace(
                    filters[f], x=vs[start : start + n], bias=bs[start : start + n]
                )
            start += n
            yield replace(est, filters=filters)
