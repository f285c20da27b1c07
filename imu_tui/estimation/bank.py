"""FilterBank: several filters over the same stream, chunk by chunk.

``FilterBank(model, filters).process(dt, y)`` runs every configured filter over a
chunk and keeps the state, so ``process(a)`` then ``process(b)`` gives exactly the
numbers of ``process(concat(a, b))``. The isotropic ``velocity`` and ``joint``
models run the fast ``kernels.velocity_lanes`` (every filter on every axis, or on
all axes with one λ, interleaved in one call); every other model runs
``kernels.model_loop``, which builds each step's Φ, G Q Gᵀ, B from the sample's
Δt (``_tables``). Both loops, and the generic ``kalman.step`` that
``FilterBank(..., fast=False)`` runs per sample (the reference), are made of the
functions of ``recursion``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernels
from .kalman import FilterState, init_state, step
from .models import ModelSpec, check_observable, initial_covariance, matrices, matrices_many
from .policies import FilterConfig, unique_labels
from .recursion import new_c0_state
from .zupt import zupt_q_many

#: Δt used for the observability check when a bank is built (s); the models'
#: observability does not depend on the value of Δt > 0.
_CHECK_DT = 0.01


@dataclass(frozen=True)
class FilterOutput:
    """One filter's per-sample output for a chunk of N samples.

    x: (N, n_axes) velocity estimate, m/s; lam: (N, n_axes) fading factor λ
    (joint: the one λ repeated); gain: (N, n_axes) velocity gain K of each axis
    (joint: the diagonal of K); nis: (N, n_axes) normalised innovation squared
    (joint: repeated); bias: (N, n_axes) m/s² or None (zupt only).
    λ, K and NIS are NaN on samples without a measurement update.
    """

    x: np.ndarray
    lam: np.ndarray
    gain: np.ndarray
    nis: np.ndarray
    bias: np.ndarray | None = None
    recorded: Recorded | None = None


@dataclass(frozen=True)
class Recorded:
    """What the forward pass of one filter used, per sample (``FilterBank.record``).

    x_prior (N, I, n): x⁻; P_prior (N, I, n, n): P⁻ (λ included); P_post
    (N, I, n, n): P; I = instances (axes for a per-axis model, else 1). On a
    predict-only step (no measurement, or a NaN one) P⁻ and P are the same
    prediction.
    """

    x_prior: np.ndarray
    P_prior: np.ndarray
    P_post: np.ndarray


class FilterBank:
    """Runs ``filters`` over one model; streaming (state carries over between calls).

    ``fast=False`` runs the generic ``step()`` loop even for the models that have
    the compiled kernel (the reference path; slow, same numbers to ~1e-12).
    """

    def __init__(
        self, model: ModelSpec, filters: Sequence[FilterConfig], fast: bool = True
    ) -> None:
        if not isinstance(model, ModelSpec):
            raise ValueError(f"model: must be a ModelSpec, got {model!r}")
        filters = tuple(filters)
        if not filters:
            raise ValueError("filters: at least one filter is needed")
        for f in filters:
            if not isinstance(f, FilterConfig):
                raise ValueError(f"filters: must be FilterConfig values, got {f!r}")
        unique_labels(filters)
        self.model = model
        self.filters = filters
        mats = matrices(model, _CHECK_DT)  # also refuses a model not built yet
        for f in filters:
            if f.fades:
                check_observable(mats.Phi, mats.H, f.policy, model.name)
        if not fast:
            self._path = "generic"
        elif model.name == "velocity" or (model.name == "joint" and model.isotropic):
            self._path = "velocity"
        else:
            self._path = "model"
        # "velocity": kernels.velocity_lanes (velocity; joint with the same q, r, p0 on
        # every axis);
        # "model": kernels.model_loop over per-Δt tables; "generic": kalman.step per sample
        self._kernel = kernels.lanes_kernel() if self._path == "velocity" else None
        self._model = kernels.model_kernel() if self._path == "model" else None
        #: set True to record x⁻, P⁻ and P per sample in FilterOutput (the RTS smoother)
        self.record = False
        self.reset()

    @property
    def labels(self) -> tuple[str, ...]:
        """The output keys, in the order of ``filters``."""
        return tuple(f.label for f in self.filters)

    def reset(self) -> None:
        """Back to the initial state (x = 0, P = P0, λ = 1, empty C0), skipped = 0."""
        spec = self.model
        self.skipped = 0
        self._gen: dict[str, list[FilterState]] = {}
        self._mod: dict[str, list[tuple[np.ndarray, ...]]] = {}
        for f in self.filters:
            if self._path == "model":
                n, m = spec.state_dim, spec.meas_dim
                count = spec.n_axes if spec.per_axis else 1
                self._mod[f.label] = [
                    (
                        *new_c0_state(m, f.c0_spec.window),  # λ(0) = 1, D1 = D2 = 0
                        np.zeros(n),
                        np.array(initial_covariance(spec, a), dtype=np.float64),
                    )
                    for a in range(count)
                ]
            elif self._path == "generic":
                n, m = spec.state_dim, spec.meas_dim
                count = spec.n_axes if spec.per_axis else 1
                self._gen[f.label] = [
                    init_state(np.zeros(n), initial_covariance(spec, a), m, f) for a in range(count)
                ]
        if self._path == "velocity":
            self._lanes = self._new_lanes()

    def _check(
        self,
        dt: np.ndarray,
        y: np.ndarray,
        u: np.ndarray | None,
        has_meas: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        n_axes = self.model.n_axes
        dt = np.ascontiguousarray(dt, dtype=np.float64)
        if dt.ndim != 1:
            raise ValueError(f"dt: must have shape (N,), got {dt.shape}")
        N = dt.shape[0]
        if not np.all(np.isfinite(dt)) or np.any(dt <= 0):
            bad = int(np.flatnonzero(~(np.isfinite(dt) & (dt > 0)))[0])
            raise ValueError(
                f"dt: sample intervals must be finite and > 0 s (row {bad}: {dt[bad]})"
            )
        y = np.ascontiguousarray(y, dtype=np.float64)
        if y.ndim == 1 and n_axes == 1:
            y = y[:, None]
        if y.shape != (N, n_axes):
            raise ValueError(f"y: must have shape ({N}, {n_axes}), got {y.shape}")
        if np.any(np.isinf(y)):
            raise ValueError("y: measurements must be finite (NaN marks a sample to skip)")
        if u is not None:
            if self.model.name != "zupt":
                raise ValueError(f"u: the {self.model.name} model takes no control input")
            u = np.asarray(u, dtype=np.float64)
            if u.shape != (N, n_axes):
                raise ValueError(f"u: must have shape ({N}, {n_axes}), got {u.shape}")
            if not np.all(np.isfinite(u)):
                raise ValueError("u: the control input must be finite")
        if has_meas is None:
            hm = np.ones(N, dtype=np.bool_)
        else:
            hm = np.asarray(has_meas)
            if hm.shape != (N,) or hm.dtype != np.bool_:
                raise ValueError(f"has_meas: must be a bool array of shape ({N},)")
            hm = np.ascontiguousarray(hm)
        if not y.flags.writeable:  # a read-only view would compile another kernel
            y = y.copy()
        if not dt.flags.writeable:
            dt = dt.copy()
        if not hm.flags.writeable:
            hm = hm.copy()
        return dt, y, u, hm

    def process(
        self,
        dt: np.ndarray,
        y: np.ndarray,
        u: np.ndarray | None = None,
        has_meas: np.ndarray | None = None,
    ) -> dict[str, FilterOutput]:
        """Filter one chunk.

        dt (N,) s between samples (> 0); y (N, n_axes) measured velocity, m/s
        (a NaN makes that axis's sample, or the row for ``joint``, a predict-only step,
        counted in ``skipped``);
        u (N, n_axes) m/s² control input (zupt only); has_meas (N,) bool, False =
        predict only. Returns ``{label: FilterOutput}``.
        """
        dt, y, u, hm = self._check(dt, y, u, has_meas)
        N = dt.shape[0]
        self.skipped += int(np.count_nonzero(np.isnan(y).any(axis=1)))  # rows missing an axis
        if self._path == "velocity" and N:
            return self._run_velocity(dt, y, hm)  # every filter in one call
        out: dict[str, FilterOutput] = {}
        tables = None
        if self._path == "model" and N:
            if self.model.per_axis and not self.model.isotropic:  # each axis its own tables
                tables = [self._tables(dt, a) for a in range(self.model.n_axes)]
            else:
                tables = [self._tables(dt, 0)] * (self.model.n_axes if self.model.per_axis else 1)
        for f in self.filters:
            if N == 0:
                e = np.empty((0, self.model.n_axes))
                b = e.copy() if self.model.name == "zupt" else None
                out[f.label] = FilterOutput(x=e, lam=e.copy(), gain=e.copy(), nis=e.copy(), bias=b)
            elif tables is not None:
                out[f.label] = self._run_model(f, tables, y, u, hm, N)
            else:
                out[f.label] = self._run_generic(f, dt, y, u, hm, N)
        return out

    def _new_lanes(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The velocity filters as ``kernels.velocity_lanes`` lanes: (m, ipar, fpar, st,
        wbuf), one lane per filter and axis (``velocity``) or per filter (``joint``,
        its m axes together), in the order of ``filters``; x = 0, P = p0, λ(0) = 1."""
        spec, e = self.model, self.model.error
        m = 1 if spec.name == "velocity" else spec.n_axes
        lanes = [(i, a) for i in range(len(self.filters)) for a in range(spec.n_axes // m)]
        ipar = np.zeros((len(lanes), 6), dtype=np.int64)
        fpar = np.zeros((len(lanes), 7))
        st = np.zeros((len(lanes), kernels.STATE_LEN + m))
        wbuf = np.zeros((len(lanes), max(max(f.c0_spec.window, 1) for f in self.filters)))
        for lane, (i, a) in enumerate(lanes):
            f = self.filters[i]
            p0 = spec.axis_value("p0", a) if m == 1 else spec.p0
            st0, ring = kernels.new_velocity_state(p0, f.c0_spec.window, m)
            st[lane] = st0
            ipar[lane] = (i, a * m, f.policy_code, f.c0_spec.code, f.warmup, ring.shape[0])
            fpar[lane] = (
                e.phi, spec.axis_value("q", a) * e.q, spec.axis_value("r", a) * e.r, f.beta,
                f.fading, f.lambda_max, f.c0_spec.b,
            )  # fmt: skip
        return m, ipar, fpar, st, wbuf

    def _run_velocity(
        self, dt: np.ndarray, y: np.ndarray, hm: np.ndarray
    ) -> dict[str, FilterOutput]:
        """Every filter over the chunk in one ``velocity_lanes`` call (state carried)."""
        m, ipar, fpar, st, wbuf = self._lanes
        shape = (len(self.filters), dt.shape[0], self.model.n_axes)
        x, lam, gain, nis = (np.empty(shape) for _ in range(4))
        self._kernel(dt, y, hm, m, ipar, fpar, st, wbuf, x, lam, gain, nis)
        return {
            f.label: FilterOutput(x=x[i], lam=lam[i], gain=gain[i], nis=nis[i])
            for i, f in enumerate(self.filters)
        }

    def _tables(self, dt: np.ndarray, axis: int) -> tuple[Any, ...]:
        """(idx (N,), Φ (U,n,n), G Q Gᵀ (U,n,n), B (U,n,c), R (U,m,m), H (m,n), kind,
        coef (N, C)) for ``kernels.model_loop``, for the instance of ``axis``.

        ``zupt`` and ``joint``: the matrices of the chunk's first Δt (U = 1, their
        constant entries) and per-sample coefficients (``kernels.STEP_*``) from
        which the loop builds each step's Δt-dependent entries: no table per
        distinct Δt, so host-clock stamps (nearly every Δt distinct) cost no more
        than a constant rate. The coefficients are the very expressions of the
        model's matrices (``zupt.zupt_q_many``; G Q Gᵀ = Q for zupt's G = I, and
        (Δt qᵢ) Δt on the diagonal for joint's G = Δt I, as the matrix product
        gives them), so the numbers are those of the tables. Other models: tables
        over the U distinct Δt of the chunk (sample k uses model idx[k]).
        """
        name = self.model.name
        if name in ("zupt", "joint"):
            d = dt
            uniq, idx = d[:1], np.zeros(0, dtype=np.int64)
        else:
            uniq, idx = np.unique(dt, return_inverse=True)
        mm = matrices_many(self.model, uniq, axis)
        Phi = np.ascontiguousarray(mm.Phi, dtype=np.float64)
        GQG = np.ascontiguousarray(mm.G @ mm.Q @ np.swapaxes(mm.G, 1, 2), dtype=np.float64)
        if mm.B is None:
            B = np.zeros((len(uniq), self.model.state_dim, 0))
        else:
            B = np.ascontiguousarray(mm.B, dtype=np.float64)
        R = np.ascontiguousarray(mm.R, dtype=np.float64)
        H = np.ascontiguousarray(mm.H[0], dtype=np.float64)
        if name == "zupt":
            q11, q12, q22 = zupt_q_many(self.model, d)
            # + 0.0: the product I Q Iᵀ sums from +0, so a −0 entry of Q reads +0 there
            coef = np.column_stack([d, q11 + 0.0, q12 + 0.0, q22 + 0.0])
            return idx, Phi, GQG, B, R, H, kernels.STEP_ZUPT, coef
        if name == "joint":
            q = np.diagonal(mm.Q[0])  # Q = diag(q) (× q error)
            coef = np.ascontiguousarray((d[:, None] * q[None, :]) * d[:, None])  # (Δt qᵢ) Δt
            return idx, Phi, GQG, B, R, H, kernels.STEP_DIAG, coef
        idx = idx.astype(np.int64).reshape(-1)
        return idx, Phi, GQG, B, R, H, kernels.STEP_TABLES, np.zeros((len(dt), 0))

    def _run_model(
        self,
        f: FilterConfig,
        tables: list[tuple[np.ndarray, ...]],
        y: np.ndarray,
        u: np.ndarray | None,
        hm: np.ndarray,
        N: int,
    ) -> FilterOutput:
        spec = self.model
        n_axes, n, m = spec.n_axes, spec.state_dim, spec.meas_dim
        c = tables[0][3].shape[2]
        x, lam, gain, nis = (np.empty((N, n_axes)) for _ in range(4))
        bias = np.empty((N, n_axes)) if spec.name == "zupt" else None
        rows = N if self.record else 0
        per_axis = spec.per_axis
        count = n_axes if per_axis else 1
        xs, ks = np.empty((N, n)), np.empty((N, n, m))
        lam_a, nis_a = np.empty(N), np.empty(N)
        xp, Pp, Pq = (np.empty((count, rows, n)), np.empty((count, rows, n, n)),
                      np.empty((count, rows, n, n)))  # fmt: skip
        no_u = np.zeros((N, 0))
        for a, (c0, D1, wsum, wbuf, xv, P) in enumerate(self._mod[f.label]):
            idx, Phi, GQG, B, R, H, kind, coef = tables[a]
            cols = slice(a, a + 1) if per_axis else slice(0, n_axes)
            ya = np.ascontiguousarray(y[:, cols])
            if c == 0:
                ua = no_u
            elif u is None:
                ua = np.zeros((N, c))
            else:
                ua = np.ascontiguousarray(u[:, cols], dtype=np.float64)
            self._model(
                idx, Phi, GQG, B, R, H, kind, coef, ua, ya, hm, f.beta, f.policy_code, f.fading,
                f.lambda_max, f.c0_spec.code, f.c0_spec.b, f.warmup, c0, D1, wsum, wbuf,
                xv, P, xs, lam_a, ks, nis_a, xp[a], Pp[a], Pq[a],
            )  # fmt: skip
            if per_axis:
                x[:, a] = xs[:, 0]
                gain[:, a] = ks[:, 0, 0]
                lam[:, a] = lam_a
                nis[:, a] = nis_a
                if bias is not None:
                    bias[:, a] = xs[:, 1]
            else:
                x[:] = xs[:, :n_axes]
                gain[:] = np.diagonal(ks[:, :n_axes, :n_axes], axis1=1, axis2=2)
                lam[:] = lam_a[:, None]
                nis[:] = nis_a[:, None]
        rec = None
        if self.record:
            rec = Recorded(
                x_prior=np.moveaxis(xp, 0, 1),
                P_prior=np.moveaxis(Pp, 0, 1),
                P_post=np.moveaxis(Pq, 0, 1),
            )
        return FilterOutput(x=x, lam=lam, gain=gain, nis=nis, bias=bias, recorded=rec)

    def _run_generic(
        self,
        f: FilterConfig,
        dt: np.ndarray,
        y: np.ndarray,
        u: np.ndarray | None,
        hm: np.ndarray,
        N: int,
    ) -> FilterOutput:
        spec = self.model
        n_axes = spec.n_axes
        x = np.empty((N, n_axes))
        lam = np.empty((N, n_axes))
        gain = np.empty((N, n_axes))
        nis = np.empty((N, n_axes))
        bias = np.empty((N, n_axes)) if spec.name == "zupt" else None
        states = self._gen[f.label]
        for k in range(N):
            mats = matrices(spec, dt[k])
            if spec.per_axis:
                for a in range(n_axes):
                    if a and not spec.isotropic:
                        mats = matrices(spec, dt[k], a)
                    states[a], d = step(
                        states[a],
                        y[k, a : a + 1],
                        mats.Phi,
                        mats.G,
                        mats.Q,
                        mats.H,
                        mats.R,
                        f,
                        B=mats.B,
                        u=None if u is None else u[k, a : a + 1],
                        has_meas=bool(hm[k]),
                    )
                    x[k, a] = d.x[0]
                    lam[k, a] = d.lam
                    gain[k, a] = d.K[0, 0]
                    nis[k, a] = d.nis
                    if bias is not None:
                        bias[k, a] = d.x[1]
            else:
                states[0], d = step(
                    states[0],
                    y[k],
                    mats.Phi,
                    mats.G,
                    mats.Q,
                    mats.H,
                    mats.R,
                    f,
                    has_meas=bool(hm[k]),
                )
                x[k] = d.x
                lam[k] = d.lam
                gain[k] = np.diag(d.K)
                nis[k] = d.nis
        return FilterOutput(x=x, lam=lam, gain=gain, nis=nis, bias=bias)
