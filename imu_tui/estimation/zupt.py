"""The ``zupt`` model: velocity and accelerometer bias per axis, zero-velocity updates.

Per axis, state x = [v, b] (m/s, m/s²), the measured acceleration u (m/s², the
calibrated acceleration with gravity removed on the vertical axis: the same input
the ``velocity`` model integrates) as control input, the bias as a random walk
(algorithms.md section 3)::

    v̇ = u − b + w_a,   ḃ = w_b,    w_a ~ qa (white, (m/s²)²/Hz), w_b ~ qb ((m/s³)²/Hz)

discretised over one sample interval Δt (s)::

    x[k] = Φ x[k−1] + B u[k] + w,   Φ = [[1, −Δt], [0, 1]],   B = [Δt, 0]ᵀ,   G = I
    Q = [[qa Δt + qb Δt³/3, −qb Δt²/2],
         [−qb Δt²/2,         qb Δt   ]]
    y = 0 = H x + v,   H = [1, 0],   R = r      (only while the board is still)

The zero-velocity pseudo-measurement is applied only on the samples a stillness
detector marks still (``has_meas``); elsewhere the filter predicts only, so a
fading policy's λ adapts only on the still samples. While still, ``v`` is pulled
to zero and the drift of the integrated acceleration shows up as the bias ``b``.

The model works in the sensor frame: it holds while the board translates without
turning (a turn moves gravity between axes, which this model does not track).

Deliberate mis-specification (``ModelError``): Φ[0, 0] × phi, Q × q, R × r.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from imu_tui.units import STANDARD_GRAVITY

from .modelbase import ModelKind, ModelMatrices

if TYPE_CHECKING:
    from .models import ModelSpec

#: default accelerometer white-noise density², (m/s²)²/Hz: (100 µg/√Hz)², a MinIMU-9 class part
DEFAULT_QA = (100e-6 * STANDARD_GRAVITY) ** 2
#: default bias random-walk density², (m/s³)²/Hz: (1e-4 m/s²/√s)²
DEFAULT_QB = 1e-4**2


def noise_densities(spec: ModelSpec) -> tuple[float, float]:
    """(qa, qb) of a zupt spec: the spec's values, or the defaults where unset."""
    qa = DEFAULT_QA if spec.qa is None else float(spec.qa)
    qb = DEFAULT_QB if spec.qb is None else float(spec.qb)
    return qa, qb


def zupt_matrices(spec: ModelSpec, dt: float, axis: int = 0) -> ModelMatrices:
    """Φ (2,2), G = I (2,2), Q (2,2), H (1,2), R (1,1), B (2,1) of one axis for Δt (s).

    ``dt`` must already be checked (finite, > 0). Every axis has the same matrices.
    """
    qa, qb = noise_densities(spec)
    e = spec.error
    Phi = np.array([[e.phi, -dt], [0.0, 1.0]])  # Φ = [[1, −Δt], [0, 1]] (× phi on v)
    B = np.array([[dt], [0.0]])  # B = [Δt, 0]ᵀ
    Q = e.q * np.array(
        [
            [qa * dt + qb * dt**3 / 3.0, -qb * dt**2 / 2.0],  # Q₁₁ = qa Δt + qb Δt³/3
            [-qb * dt**2 / 2.0, qb * dt],  # Q₁₂ = −qb Δt²/2, Q₂₂ = qb Δt
        ]
    )
    H = np.array([[1.0, 0.0]])  # y = 0 = v + noise
    R = np.array([[spec.r * e.r]])  # R = r (small: the board is really still)
    return ModelMatrices(Phi=Phi, G=np.eye(2), Q=Q, H=H, R=R, B=B)


def zupt_matrices_many(spec: ModelSpec, dt: np.ndarray, axis: int = 0) -> ModelMatrices:
    """``zupt_matrices`` for U values of Δt at once (vectorised; same numbers).

    Φ (U,2,2), G (U,2,2), Q (U,2,2), H (U,1,2), R (U,1,1), B (U,2,1); ``dt`` (U,)
    must already be checked (finite, > 0).
    """
    e = spec.error
    d = np.asarray(dt, dtype=float).reshape(-1)
    U = d.shape[0]
    Phi = np.zeros((U, 2, 2))
    Phi[:, 0, 0] = e.phi
    Phi[:, 0, 1] = -d  # Φ = [[1, −Δt], [0, 1]]
    Phi[:, 1, 1] = 1.0
    B = np.zeros((U, 2, 1))
    B[:, 0, 0] = d  # B = [Δt, 0]ᵀ
    Q = np.empty((U, 2, 2))
    Q[:, 0, 0], Q[:, 0, 1], Q[:, 1, 1] = zupt_q_many(spec, d)
    Q[:, 1, 0] = Q[:, 0, 1]
    H = np.zeros((U, 1, 2))
    H[:, 0, 0] = 1.0
    R = np.full((U, 1, 1), spec.r * e.r)
    G = np.broadcast_to(np.eye(2), (U, 2, 2)).copy()
    return ModelMatrices(Phi=Phi, G=G, Q=Q, H=H, R=R, B=B)


def zupt_q_many(spec: ModelSpec, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q₁₁, Q₁₂, Q₂₂) (each (U,)) of Q for the Δt values d (U,) s, vectorised; the
    one place these entries are computed for many Δt (``zupt_matrices_many``, and the
    bank's per-sample coefficients of ``kernels.model_loop``)."""
    qa, qb = noise_densities(spec)
    e = spec.error
    return (
        e.q * (qa * d + qb * d**3 / 3.0),  # Q₁₁ = qa Δt + qb Δt³/3
        e.q * (-qb * d**2 / 2.0),  # Q₁₂ = −qb Δt²/2
        e.q * (qb * d),  # Q₂₂ = qb Δt
    )


def zupt_initial_covariance(spec: ModelSpec, axis: int = 0) -> np.ndarray:
    """P0 = diag(p0, p0_bias) (2, 2): (m/s)² on v, (m/s²)² on b (p0_bias None: p0)."""
    p0 = spec.axis_value("p0", axis)
    return np.diag([p0, p0 if spec.p0_bias is None else spec.p0_bias])


ZUPT = ModelKind(
    name="zupt",
    summary="x = [v, b] per axis, acceleration as input, zero-velocity updates while still",
    per_axis=True,
    min_axes=1,
    state_dim=lambda n_axes: 2,
    meas_dim=lambda n_axes: 1,
    matrices=zupt_matrices,
    matrices_many=zupt_matrices_many,
    initial_covariance=zupt_initial_covariance,
)
