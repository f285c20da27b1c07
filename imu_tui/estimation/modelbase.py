"""What a model module provides: its matrices for one Δt, and its registry entry.

A model is ``x[k] = Φ x[k−1] + B u[k] + G w``, ``y[k] = H x[k] + v``,
``w ~ N(0, Q)``, ``v ~ N(0, R)``, built per sample from the actual Δt. A model
module (``velocity.py``, ``zupt.py``, …) defines one or more ``ModelKind``
values; ``models.MODEL_KINDS`` lists them (one line per model).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ModelMatrices:
    """Φ (n,n), G (n,p), Q (p,p), H (m,n), R (m,m) and B (n,c) or None, for one Δt.

    ``matrices_many`` gives the same with a leading axis of U values of Δt.
    """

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


@dataclass(frozen=True)
class ModelKind:
    """One model's registry entry.

    Attributes:
        name: the ``--model`` name.
        summary: one line for ``--help`` and the README.
        per_axis: True when each axis gets its own filter instance.
        min_axes: fewest filtered axes the model takes.
        state_dim: n of one instance, from the number of filtered axes.
        meas_dim: m of one instance, from the number of filtered axes.
        matrices: ``(spec, dt, axis) -> ModelMatrices`` of one instance (``axis``:
            the instance's axis for a per-axis model, else 0); dt already checked.
        matrices_many: optional vectorised ``(spec, dt (U,), axis)`` form (same
            numbers); without it ``matrices`` is called per value.
        per_axis_values: which of ``q``, ``r``, ``p0`` may be given one per axis.
        initial_covariance: optional ``(spec, axis) -> P0 (n, n)``; without it
            P0 = p0 I (p0 of the instance's axis, or diag of every axis's p0 for a
            model of all axes).
    """

    name: str
    summary: str
    per_axis: bool
    min_axes: int
    state_dim: Callable[[int], int]
    meas_dim: Callable[[int], int]
    matrices: Callable[[Any, float, int], ModelMatrices]
    matrices_many: Callable[[Any, np.ndarray, int], ModelMatrices] | None = None
    per_axis_values: tuple[str, ...] = ()
    initial_covariance: Callable[[Any, int], np.ndarray] | None = None
