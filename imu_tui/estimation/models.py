"""State-space models, built per sample from the actual Δt, and their checks.

Model: ``x[k+1] = Φ x[k] + B u[k] + G w[k]``, ``y[k] = H x[k] + v[k]``,
``w ~ N(0, Q)``, ``v ~ N(0, R)``.

- ``velocity`` (the thesis's model, one filter per axis): x = [v] (m/s),
  Φ = 1, G = Δt (s), Q = q (white acceleration, (m/s²)² per step), H = 1,
  R = r ((m/s)², noise of the measured velocity).
- ``joint``: the same for 2 or 3 axes in one filter (x = [vx, vy(, vz)], one λ):
  Φ = I, G = Δt I, Q = q I, H = I, R = r I.
- ``zupt``: x = [v, b] per axis with acceleration as control input and
  zero-velocity updates while still (``zupt.py``).

A deliberately wrong model (``ModelError``) scales Φ, Q and R, to reproduce the
thesis's "wrong model" experiment. ``ModelError.bias_mps2`` is not applied by the
filter: the pipeline adds it to the acceleration data.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

MODELS: tuple[str, ...] = ("velocity", "joint", "zupt")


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
        if self.phi <= 0:
            raise ValueError(f"model error phi: the factor on Phi must be > 0, got {self.phi}")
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
        name: ``velocity`` | ``joint`` | ``zupt``.
        n_axes: number of filtered axes (1–3; ``joint`` needs 2 or 3).
        q: white-acceleration variance per step, (m/s²)², ≥ 0.
        r: measured-velocity noise variance, (m/s)², > 0.
        p0: initial variance of each velocity state, (m/s)², ≥ 0.
        error: deliberate mis-specification (Φ, Q, R scaled).
        qa: ``zupt``: accelerometer white-noise density², (m/s²)²/Hz.
        qb: ``zupt``: bias random-walk density², (m/s³)²/Hz.
    """

    name: str = "velocity"
    n_axes: int = 2
    q: float = 1.0
    r: float = 1e-4
    p0: float = 1.0
    error: ModelError = ModelError()
    qa: float | None = None
    qb: float | None = None

    def __post_init__(self) -> None:
        if self.name not in MODELS:
            raise ValueError(
                f"model: unknown model {self.name!r} (choose from {', '.join(MODELS)})"
            )
        if isinstance(self.n_axes, bool) or int(self.n_axes) != self.n_axes:
            raise ValueError(f"n_axes: must be an integer, got {self.n_axes!r}")
        if not 1 <= self.n_axes <= 3:
            raise ValueError(f"n_axes: must be 1, 2 or 3, got {self.n_axes}")
        if self.name == "joint" and self.n_axes < 2:
            raise ValueError(f"n_axes: the joint model needs 2 or 3 axes, got {self.n_axes}")
        for key, strict in (("q", False), ("r", True), ("p0", False)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{key}: the variance must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value < 0 or (strict and value == 0):
                rule = "> 0" if strict else ">= 0"
                raise ValueError(f"{key}: the variance must be finite and {rule}, got {value}")
            object.__setattr__(self, key, value)
        for key in ("qa", "qb"):
            value = getattr(self, key)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{key}: the noise density must be finite and >= 0, got {value}")
        if not isinstance(self.error, ModelError):
            raise ValueError(f"error: must be a ModelError, got {self.error!r}")
        object.__setattr__(self, "n_axes", int(self.n_axes))

    @property
    def per_axis(self) -> bool:
        """True when each axis gets its own filter (velocity, zupt)."""
        return self.name != "joint"

    @property
    def state_dim(self) -> int:
        """Size n of the state of one filter instance."""
        return {"velocity": 1, "joint": self.n_axes, "zupt": 2}[self.name]

    @property
    def meas_dim(self) -> int:
        """Size m of the measurement of one filter instance."""
        return self.n_axes if self.name == "joint" else 1


@dataclass(frozen=True)
class ModelMatrices:
    """Φ (n,n), G (n,p), Q (p,p), H (m,n), R (m,m) and B (n,c) or None, for one Δt."""

    Phi: np.ndarray
    G: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    B: np.ndarray | None = None


def check_dt(dt: float) -> float:
    """Return Δt as a float; ``ValueError`` unless it is finite and > 0 (seconds)."""
    value = float(dt)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"dt: the sample interval must be finite and > 0 s, got {dt}")
    return value


def matrices(spec: ModelSpec, dt: float) -> ModelMatrices:
    """Build the (possibly mis-specified) matrices of one filter instance for Δt (s)."""
    dt = check_dt(dt)
    e = spec.error
    if spec.name == "velocity":
        return ModelMatrices(
            Phi=np.array([[e.phi]]),  # Φ = 1 (× phi error)
            G=np.array([[dt]]),  # G = Δt
            Q=np.array([[spec.q * e.q]]),  # Q = σa² (× q error)
            H=np.array([[1.0]]),  # H = 1
            R=np.array([[spec.r * e.r]]),  # R = σv² (× r error)
        )
    if spec.name == "joint":
        eye = np.eye(spec.n_axes)
        return ModelMatrices(
            Phi=e.phi * eye,
            G=dt * eye,
            Q=(spec.q * e.q) * eye,
            H=eye.copy(),
            R=(spec.r * e.r) * eye,
        )
    from .zupt import zupt_matrices  # x = [v, b] per axis (zupt.py, issue 7)

    return zupt_matrices(spec, dt)


def matrices_many(spec: ModelSpec, dt: np.ndarray) -> ModelMatrices:
    """``matrices`` for many Δt at once: every field gets a leading axis of len(dt).

    Φ (U,n,n), G (U,n,p), Q (U,p,p), H (U,m,n), R (U,m,m), B (U,n,c) or None.
    A model module may provide a vectorised ``<name>_matrices_many(spec, dt)``;
    otherwise ``matrices`` is called once per value (same numbers, slower).
    """
    dt = np.asarray(dt, dtype=float).reshape(-1)
    for value in dt[~(np.isfinite(dt) & (dt > 0))][:1]:
        check_dt(value)  # raises, naming dt
    if spec.name == "zupt":
        from . import zupt

        many = getattr(zupt, "zupt_matrices_many", None)
        if many is not None:
            return many(spec, dt)
    built = [matrices(spec, d) for d in dt]
    has_b = built[0].B is not None if built else False
    return ModelMatrices(
        Phi=np.stack([m.Phi for m in built]),
        G=np.stack([m.G for m in built]),
        Q=np.stack([m.Q for m in built]),
        H=np.stack([m.H for m in built]),
        R=np.stack([m.R for m in built]),
        B=np.stack([m.B for m in built]) if has_b else None,
    )


def initial_covariance(spec: ModelSpec) -> np.ndarray:
    """P0 (n,n) of one filter instance: p0 on each velocity state."""
    return spec.p0 * np.eye(spec.state_dim)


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
