"""Rauch–Tung–Striebel smoothing of the ``zupt`` model's forward pass (``--smooth``).

The forward pass is the filter bank's own run with ``FilterBank.record`` on:
per sample and axis it records the x⁻, P⁻ (λ included) and P the recursion
used (``bank.Recorded``), so nothing is recomputed here. The smoother runs
backwards from the last sample (x̂[N−1] = x[N−1], P̂[N−1] = P[N−1])::

    C[k]  = P[k] Φ[k+1]ᵀ P⁻[k+1]⁻¹                  (RTS gain)
    x̂[k]  = x[k] + C[k] (x̂[k+1] − x⁻[k+1])
    P̂[k]  = P[k] + C[k] (P̂[k+1] − P⁻[k+1]) C[k]ᵀ

so the velocity between two stops is corrected from both ends. With a fading
policy the recorded P⁻ includes λ, i.e. the smoother uses the model the filter
actually ran with. (Φ[k+1] = [[φ, −Δt], [0, 1]] is rebuilt from Δt.)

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

from imu_tui.jit import compiled

from .bank import FilterOutput
from .models import ModelSpec

#: bytes kept per sample, per axis and filter (x, x⁻: 2 floats; P, P⁻: 3 floats)
BYTES_PER_SAMPLE_AXIS = 80
#: bytes kept per sample for Δt
BYTES_PER_SAMPLE = 8


def _packed(P: np.ndarray) -> np.ndarray:
    """(n, A, 2, 2) symmetric covariances as (n, A, 3) rows [P00, P01, P11]."""
    P = np.asarray(P, dtype=np.float64)
    return np.stack([P[:, :, 0, 0], P[:, :, 0, 1], P[:, :, 1, 1]], axis=2)


def check_limit(what: str, samples: int, max_samples: int | None, per_sample: int) -> None:
    """``ValueError`` (one line, naming the limit) when a smoother would hold more than
    ``max_samples`` samples; ``per_sample``: its bytes per sample and filter."""
    if max_samples is not None and samples > max_samples:
        raise ValueError(
            f"{what} keeps the whole forward pass in memory ({per_sample} bytes per sample "
            f"per filter) and stops at {max_samples} samples; run without --smooth or split "
            "the file"
        )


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


def _rts() -> Callable:
    """``rts_loop``, compiled with numba when it is available."""
    return compiled(rts_loop)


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
        self.samples = 0
        self._dt: list[np.ndarray] = []
        self._x: list[np.ndarray] = []  # (n, A, 2)
        self._xp: list[np.ndarray] = []  # (n, A, 2)
        self._P: list[np.ndarray] = []  # (n, A, 3)
        self._Pp: list[np.ndarray] = []  # (n, A, 3)

    @staticmethod
    def bytes_per_sample(n_axes: int) -> int:
        """Memory the smoother keeps per sample for ``n_axes`` axes, bytes."""
        return BYTES_PER_SAMPLE + BYTES_PER_SAMPLE_AXIS * n_axes

    def add(self, dt: np.ndarray, out: FilterOutput) -> None:
        """Record one chunk of the forward pass.

        dt (n,) s: the Δt the filter used; ``out``: the filter's output for the
        chunk, from a bank with ``record`` on (posterior v (n, A) m/s, bias (n, A)
        m/s², and the recorded x⁻, P⁻, P).
        """
        n = int(np.shape(dt)[0])
        check_limit("--smooth", self.samples + n, self.max_samples,
                    self.bytes_per_sample(self.spec.n_axes))  # fmt: skip
        rec = out.recorded
        if rec is None:
            raise ValueError("smoother: the filter bank did not record its covariances")
        x = np.stack([np.asarray(out.x, dtype=float), np.asarray(out.bias, dtype=float)], axis=2)
        self._dt.append(np.array(dt, dtype=np.float64))
        self._x.append(x)
        self._xp.append(np.array(rec.x_prior, dtype=np.float64))
        self._P.append(_packed(rec.P_post))
        self._Pp.append(_packed(rec.P_prior))
        self.samples += n

    def smooth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(v̂ (N, A) m/s, b̂ (N, A) m/s², P̂ (N, A, 3)) over everything added."""
        rts = _rts()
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


class HeldRun:
    """``--batch --smooth``: holds the pipeline's estimate chunks while a smoother records
    them, then releases them with the smoothed fields of every filter.

    Subclasses give ``_record(est)`` (take one chunk's forward pass; ``ValueError``
    past ``max_samples``) and ``_smoothed(label)`` (``{field: (N, ...) array}`` over the
    whole run, the fields of the filter's output to replace). Memory is bounded by
    ``SMOOTH_MEMORY_BYTES``: ``max_samples`` = it // ``bytes_per_sample``.
    """

    def __init__(self, labels: tuple[str, ...], bytes_per_sample: int) -> None:
        self.labels = labels
        self.max_samples = SMOOTH_MEMORY_BYTES // bytes_per_sample
        #: what the pipeline's filters must record for it (``Pipeline(record=...)``)
        self.record: bool | str = True
        self._held: list = []

    def _record(self, est: Any) -> None:
        raise NotImplementedError

    def _smoothed(self, label: str) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def add(self, est: Any) -> None:
        """Record one chunk (``ValueError`` past ``max_samples``)."""
        if len(est) == 0:
            return
        self._record(est)
        # own copy of t: a reader's t_s may be a view that keeps its whole table alive;
        # the recorded covariances now live in the smoothers (packed), not twice
        filters = {f: replace(out, recorded=None) for f, out in est.filters.items()}
        self._held.append(replace(est, t_s=np.array(est.t_s, dtype=np.float64), filters=filters))

    def release(self) -> Iterator[Any]:
        """The held chunks, in order, with the smoothed fields."""
        smoothed = {f: self._smoothed(f) for f in self.labels}
        start = 0
        held, self._held = self._held, []
        for est in held:
            n = len(est)
            filters = dict(est.filters)
            for f in self.labels:
                rows = {k: v[start : start + n] for k, v in smoothed[f].items()}
                filters[f] = replace(filters[f], **rows)
            start += n
            yield replace(est, filters=filters)


class SmoothedRun(HeldRun):
    """``--batch --model zupt --smooth``: ``HeldRun`` with a ``ZuptSmoother`` per filter.

    ``add(est)`` takes an estimate chunk (fields ``dt_s``, ``a_mps2``, ``still``,
    ``filters`` of ``FilterOutput`` with ``x``, ``bias``, ``lam``) and records it;
    ``release()`` yields the same chunks with ``x`` and ``bias`` of every filter
    replaced by the smoothed ones (λ, gain and NIS stay the forward pass's).
    """

    def __init__(self, spec: ModelSpec, labels: tuple[str, ...]) -> None:
        super().__init__(labels, self.bytes_per_sample(spec.n_axes, len(labels)))
        self.spec = spec
        self._smoothers = {f: ZuptSmoother(spec, self.max_samples) for f in labels}

    @staticmethod
    def bytes_per_sample(n_axes: int, n_filters: int) -> int:
        """Bytes held per sample: the estimates (t, Δt, still; a, v_meas, v_true per axis;
        x, λ, K, NIS, b per axis and filter) plus the smoother's records."""
        held = 8 * (2 + 3 * n_axes + 5 * n_axes * n_filters) + 1
        return held + n_filters * ZuptSmoother.bytes_per_sample(n_axes)

    def _record(self, est: Any) -> None:
        for f in self.labels:
            self._smoothers[f].add(est.dt_s, est.filters[f])

    def _smoothed(self, label: str) -> dict[str, np.ndarray]:
        vs, bs, _ = self._smoothers[label].smooth()
        self._smoothers[label] = ZuptSmoother(self.spec, self.max_samples)  # free the records
        return {"x": vs, "bias": bs}
