"""The model registry, the model choice as a value, and the models' checks.

Model: ``x[k+1] = Φ x[k] + B u[k] + G w[k]``, ``y[k] = H x[k] + v[k]``,
``w ~ N(0, Q)``, ``v ~ N(0, R)``, built per sample from the actual Δt by the
model's module (``modelbase.ModelKind``):

- ``velocity``, ``joint`` (``velocity.py``): the thesis's x = [v] per axis, or
  all axes in one filter with one λ;
- ``zupt`` (``zupt.py``): x = [v, b] per axis with acceleration as control input
  and zero-velocity updates while still;
- ``ins`` (``ins.py``): strapdown navigation with a 15-state error-state filter; its
  matrices depend on the navigation state, so it runs in ``ins.InsBank``.

Adding a model: write its module (its ``ModelKind`` with the matrices for one
Δt) and add it to ``MODEL_KINDS`` below.

A deliberately wrong model (``ModelError``) scales Φ, Q and R, to reproduce the
thesis's "wrong model" experiment. ``ModelError.bias_mps2`` is not applied by the
filter: the pipeline adds it to the acceleration data.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .ins import INS
from .modelbase import ModelKind, ModelMatrices, check_dt
from .velocity import JOINT, VELOCITY
from .zupt import ZUPT

#: the registry: every model the filters can run, by ``--model`` name
MODEL_KINDS: dict[str, ModelKind] = {k.name: k for k in (VELOCITY, JOINT, ZUPT, INS)}
MODELS: tuple[str, ...] = tuple(MODEL_KINDS)

__all__ = [
    "MODELS",
    "MODEL_KINDS",
    "ModelError",
    "ModelKind",
    "ModelMatrices",
    "ModelSpec",
    "check_dt",
    "check_observable",
    "initial_covariance",
    "matrices",
    "matrices_many",
    "unobservable_directions",
]


#: the largest factor on Φ a model error may take: Φ = φ with φ > 1 grows every step
#: (1.01^100000 overflows), so a larger one could only turn every estimate into inf
PHI_MAX = 2.0


@dataclass(frozen=True)
class ModelError:
    """Deliberate mis-specification: Φ × phi, Q × q, R × r; bias added to the data.

    Attributes:
        phi: factor on Φ (dimensionless, e.g. 0.9), finite and > 0.
        q: factor on Q (e.g. 1e-4), ≥ 0.
        r: factor on R, > 0.
        bias_mps2: unmodelled accelerometer bias in m/s², added to the data by
            the pipeline (not by the filter).
    """

    phi: float = 1.0
    q: float = 1.0
    r: float = 1.0
    bias_mps2: float = 0.0

    def __post_init__(self) -> None:
        for key in ("phi", "q", "r", "bias_mps2"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"model error {key}: must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"model error {key}: must be finite, got {value}")
            object.__setattr__(self, key, float(value))
        if not 0 < self.phi <= PHI_MAX:
            raise ValueError(
                f"model error phi: the factor on Phi must be in (0, {PHI_MAX:g}], got {self.phi}"
            )
        if self.q < 0:
            raise ValueError(f"model error q: the factor on Q must be >= 0, got {self.q}")
        if self.r <= 0:
            raise ValueError(f"model error r: the factor on R must be > 0, got {self.r}")

    @property
    def is_identity(self) -> bool:
        """True when the model is left as it is."""
        return self == ModelError()

    @classmethod
    def parse(cls, text: str | None) -> ModelError:
        """Parse ``"phi=0.9,q=1e-4,r=10,bias=0.05"`` (any subset; empty → no error).

        ``bias`` and ``bias_mps2`` are the same key. Raises ``ValueError`` naming
        the key at fault.
        """
        if text is None or not str(text).strip():
            return cls()
        aliases = {"phi": "phi", "q": "q", "r": "r", "bias": "bias_mps2", "bias_mps2": "bias_mps2"}
        values: dict[str, float] = {}
        for part in str(text).split(","):
            part = part.strip()
            if not part:
                continue
            key, eq, val = part.partition("=")
            key = key.strip().lower()
            if not eq:
                raise ValueError(f"model error: expected key=value, got {part!r}")
            if key not in aliases:
                raise ValueError(f"model error: unknown key {key!r} (known: phi, q, r, bias)")
            try:
                number = float(val)
            except ValueError:
                raise ValueError(f"model error {key}: not a number: {val.strip()!r}") from None
            if aliases[key] in values:
                raise ValueError(f"model error: {key!r} given twice")
            values[aliases[key]] = number
        return cls(**values)


@dataclass(frozen=True)
class ModelSpec:
    """Which model to build and its noise parameters (SI units).

    Attributes:
        name: a ``MODELS`` name (``velocity`` | ``joint`` | ``zupt``).
        n_axes: number of filtered axes (1–3; ``joint`` needs 2 or 3).
        q: ``velocity``/``joint``: white-acceleration variance per step, (m/s²)²
            (Q = q: the variance of the velocity change over one sample is q Δt²),
            ≥ 0; one value, or one per axis (in ``--axes`` order).
        r: variance of the measurement noise, > 0: ``velocity``/``joint``: of the
            measured velocity, (m/s)²; ``zupt``: of the zero-velocity
            pseudo-measurement, (m/s)². One value, or one per axis where the model
            allows it (``ModelKind.per_axis_values``).
        p0: initial variance of each velocity state, (m/s)², ≥ 0 (zupt: of the
            bias state too, (m/s²)²). One value, or one per axis.
        error: deliberate mis-specification (Φ, Q, R scaled).
        qa: ``zupt``: accelerometer white-noise density², (m/s²)²/Hz.
        qb: ``zupt``: bias random-walk density², (m/s³)²/Hz.
        p0_bias: ``zupt``: initial variance of the bias state, (m/s²)², ≥ 0 (None:
            ``p0``'s value).
    """

    name: str = "velocity"
    n_axes: int = 2
    q: float | tuple[float, ...] = 1.0
    r: float | tuple[float, ...] = 1e-4
    p0: float | tuple[float, ...] = 1.0
    error: ModelError = ModelError()
    qa: float | None = None
    qb: float | None = None
    p0_bias: float | None = None

    def __post_init__(self) -> None:
        if self.name not in MODEL_KINDS:
            raise ValueError(
                f"model: unknown model {self.name!r} (choose from {', '.join(MODELS)})"
            )
        kind = MODEL_KINDS[self.name]
        if isinstance(self.n_axes, bool) or int(self.n_axes) != self.n_axes:
            raise ValueError(f"n_axes: must be an integer, got {self.n_axes!r}")
        if not 1 <= self.n_axes <= 3:
            raise ValueError(f"n_axes: must be 1, 2 or 3, got {self.n_axes}")
        if self.n_axes < kind.min_axes:
            raise ValueError(
                f"n_axes: the {self.name} model needs {kind.min_axes} or 3 axes, got {self.n_axes}"
            )
        object.__setattr__(self, "n_axes", int(self.n_axes))
        for key, strict in (("q", False), ("r", True), ("p0", False)):
            object.__setattr__(self, key, self._variance(key, strict, kind))
        for key in ("qa", "qb"):
            value = getattr(self, key)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{key}: the noise density must be finite and >= 0, got {value}")
        if self.p0_bias is not None and not (math.isfinite(self.p0_bias) and self.p0_bias >= 0):
            raise ValueError(f"p0_bias: the variance must be finite and >= 0, got {self.p0_bias}")
        if not isinstance(self.error, ModelError):
            raise ValueError(f"error: must be a ModelError, got {self.error!r}")

    def _variance(self, key: str, strict: bool, kind: ModelKind) -> float | tuple[float, ...]:
        """A checked q/r/p0: a float, or a tuple of one per axis (collapsed to a float
        when every axis has the same value)."""
        value = getattr(self, key)
        many = isinstance(value, Sequence) and not isinstance(value, str)
        values = list(value) if many else [value]
        if many and len(values) != self.n_axes:
            raise ValueError(
                f"{key}: give one value or one per filtered axis ({self.n_axes}), got {len(values)}"
            )
        out = []
        for v in values:
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise ValueError(f"{key}: the variance must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v) or v < 0 or (strict and v == 0):
                rule = "> 0" if strict else ">= 0"
                raise ValueError(f"{key}: the variance must be finite and {rule}, got {v}")
            out.append(v)
        if len(set(out)) == 1:
            return out[0]
        if key not in kind.per_axis_values:
            raise ValueError(f"{key}: the {self.name} model takes one value for every axis")
        return tuple(out)

    @property
    def kind(self) -> ModelKind:
        """The model's registry entry."""
        return MODEL_KINDS[self.name]

    def axis_value(self, key: str, axis: int) -> float:
        """q, r or p0 of filtered axis number ``axis`` (0-based)."""
        value = getattr(self, key)
        return value[axis] if isinstance(value, tuple) else value

    @property
    def isotropic(self) -> bool:
        """True when q, r and p0 are the same on every axis."""
        return not any(isinstance(getattr(self, k), tuple) for k in ("q", "r", "p0"))

    @property
    def per_axis(self) -> bool:
        """True when each axis gets its own filter (velocity, zupt)."""
        return self.kind.per_axis

    @property
    def state_dim(self) -> int:
        """Size n of the state of one filter instance."""
        return self.kind.state_dim(self.n_axes)

    @property
    def meas_dim(self) -> int:
        """Size m of the measurement of one filter instance."""
        return self.kind.meas_dim(self.n_axes)


def matrices(spec: ModelSpec, dt: float, axis: int = 0) -> ModelMatrices:
    """The (possibly mis-specified) matrices of one filter instance for Δt (s);
    ``axis``: the instance's axis for a per-axis model."""
    return spec.kind.matrices(spec, check_dt(dt), axis)


def matrices_many(spec: ModelSpec, dt: np.ndarray, axis: int = 0) -> ModelMatrices:
    """``matrices`` for many Δt at once: every field gets a leading axis of len(dt).

    Φ (U,n,n), G (U,n,p), Q (U,p,p), H (U,m,n), R (U,m,m), B (U,n,c) or None.
    Uses the model's vectorised ``matrices_many`` where it has one; otherwise
    ``matrices`` is called once per value (same numbers, slower).
    """
    dt = np.asarray(dt, dtype=float).reshape(-1)
    for value in dt[~(np.isfinite(dt) & (dt > 0))][:1]:
        check_dt(value)  # raises, naming dt
    if spec.kind.matrices_many is not None:
        return spec.kind.matrices_many(spec, dt, axis)
    built = [matrices(spec, d, axis) for d in dt]
    has_b = built[0].B is not None if built else False
    return ModelMatrices(
        Phi=np.stack([m.Phi for m in built]),
        G=np.stack([m.G for m in built]),
        Q=np.stack([m.Q for m in built]),
        H=np.stack([m.H for m in built]),
        R=np.stack([m.R for m in built]),
        B=np.stack([m.B for m in built]) if has_b else None,
    )


def initial_covariance(spec: ModelSpec, axis: int = 0) -> np.ndarray:
    """P0 (n,n) of one filter instance: the model's own rule, else p0 on each state
    (per axis where given)."""
    if spec.kind.initial_covariance is not None:
        return spec.kind.initial_covariance(spec, axis)
    if spec.per_axis:
        return spec.axis_value("p0", axis) * np.eye(spec.state_dim)
    return np.diag([spec.axis_value("p0", a) for a in range(spec.n_axes)])


def unobservable_directions(Phi: np.ndarray, H: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Basis (n, d) of the states that y cannot see: the null space of the
    observability matrix O = [H; H Φ; …; H Φⁿ⁻¹] (d = n − rank O; d = 0 ⇒ observable).
    """
    Phi = np.atleast_2d(np.asarray(Phi, dtype=float))
    H = np.atleast_2d(np.asarray(H, dtype=float))
    n = Phi.shape[0]
    blocks = [H]
    for _ in range(n - 1):
        blocks.append(blocks[-1] @ Phi)
    O = np.vstack(blocks)
    _, s, vt = np.linalg.svd(O)
    scale = s[0] if s.size and s[0] > 0 else 1.0
    rank = int(np.sum(s > tol * scale))
    return vt[rank:].T.copy()


def check_observable(Phi: np.ndarray, H: np.ndarray, policy: str, model: str = "model") -> None:
    """Refuse a fading policy on a model whose states are not all observable.

    A fading factor λ > 1 multiplies the covariance of an unobserved state every
    step (nothing in y pulls it back), so it grows without bound and overflows.
    Raises ``ValueError`` saying which state directions y cannot see; ``kf``
    (λ = 1) is always accepted.
    """
    if policy == "kf":
        return
    null = unobservable_directions(Phi, H)
    if null.shape[1] == 0:
        return
    dirs = "; ".join("[" + ", ".join(f"{v:.3g}" for v in col) + "]" for col in null.T)
    raise ValueError(
        f"policy {policy}: model {model!r} has {null.shape[1]} state direction(s) not observable "
        f"from the measurement ({dirs}); a fading factor > 1 would multiply their covariance "
        "every step without bound. Use kf, or a model that measures every state."
    )
