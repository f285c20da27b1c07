"""Estimation core (numpy only; numba optional): Kalman filter and adaptive fading KF.

- ``policies``: ``FilterConfig`` (kf | ffkf | afkf1 | afkf2, λ cap, C0 estimator,
  warm-up, β) and the C0 estimators (thesis | forget:B | hybrid:B | window:N).
- ``models``: ``ModelSpec``, ``ModelError``, ``matrices(spec, dt)``, observability.
- ``kalman``: the pure ``step(state, y, Phi, G, Q, H, R, config, B, u)``.
- ``kernels``: the fast per-sample loop of the scalar velocity model.
- ``bank``: ``FilterBank`` (streaming runner) and ``FilterOutput``.

See ../shared/docs/algorithms.md sections 1–4 and README.md "Estimation".
"""

from .bank import FilterBank, FilterOutput
from .kalman import Diagnostics, FilterState, init_state, run_steps, step
from .models import (
    ModelError,
    ModelMatrices,
    ModelSpec,
    check_observable,
    initial_covariance,
    matrices,
    unobservable_directions,
)
from .policies import C0Spec, FilterConfig

__all__ = [
    "C0Spec",
    "Diagnostics",
    "FilterBank",
    "FilterConfig",
    "FilterOutput",
    "FilterState",
    "ModelError",
    "ModelMatrices",
    "ModelSpec",
    "check_observable",
    "init_state",
    "initial_covariance",
    "matrices",
    "run_steps",
    "step",
    "unobservable_directions",
]
