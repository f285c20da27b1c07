"""The thesis's models: ``velocity`` (one filter per axis) and ``joint`` (one λ).

``velocity``, per axis: x = [v] (m/s), Φ = 1, G = Δt (s), Q = q (white
acceleration, (m/s²)² per step), H = 1, R = r ((m/s)², noise of the measured
velocity), y = the measured velocity (the running integral of the calibrated
acceleration, gravity removed on the vertical axis).

``joint``: the same for 2 or 3 axes in one filter (x = [vx, vy(, vz)], one λ):
Φ = I, G = Δt I, Q = diag(q), H = I, R = diag(r). With the same q and r on every
axis the model is isotropic and Xia's algorithms 1 and 2 give the same λ; with
per-axis values (``--r 1e-4,1e-2,1e-3``) they differ.

A deliberately wrong model (``ModelError``) scales Φ, Q and R.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .modelbase import ModelKind, ModelMatrices

if TYPE_CHECKING:
    from .models import ModelSpec


def velocity_matrices(spec: ModelSpec, dt: float, axis: int = 0) -> ModelMatrices:
    """Φ, G, Q, H, R (1, 1) of the filter of ``axis`` for Δt (s)."""
    e = spec.error
    return ModelMatrices(
        Phi=np.array([[e.phi]]),  # Φ = 1 (× phi error)
        G=np.array([[dt]]),  # G = Δt
        Q=np.array([[spec.axis_value("q", axis) * e.q]]),  # Q = σa² (× q error)
        H=np.array([[1.0]]),  # H = 1
        R=np.array([[spec.axis_value("r", axis) * e.r]]),  # R = σv² (× r error)
    )


def joint_matrices(spec: ModelSpec, dt: float, axis: int = 0) -> ModelMatrices:
    """Φ = φ I, G = Δt I, Q = diag(q), H = I, R = diag(r), all (A, A), for Δt (s)."""
    e = spec.error
    eye = np.eye(spec.n_axes)
    q = np.array([spec.axis_value("q", a) for a in range(spec.n_axes)])
    r = np.array([spec.axis_value("r", a) for a in range(spec.n_axes)])
    return ModelMatrices(
        Phi=e.phi * eye,  # Φ = I (× phi error)
        G=dt * eye,  # G = Δt I
        Q=np.diag(q * e.q),  # Q = diag(σa²) (× q error)
        H=eye.copy(),  # H = I
        R=np.diag(r * e.r),  # R = diag(σv²) (× r error)
    )


VELOCITY = ModelKind(
    name="velocity",
    summary="the thesis's model: x = [v] per axis, measured velocity as y",
    per_axis=True,
    min_axes=1,
    state_dim=lambda n_axes: 1,
    meas_dim=lambda n_axes: 1,
    matrices=velocity_matrices,
    per_axis_values=("q", "r", "p0"),
)

JOINT = ModelKind(
    name="joint",
    summary="the velocity model for 2 or 3 axes in one filter (one λ)",
    per_axis=False,
    min_axes=2,
    state_dim=lambda n_axes: n_axes,
    meas_dim=lambda n_axes: n_axes,
    matrices=joint_matrices,
    per_axis_values=("q", "r", "p0"),
)
