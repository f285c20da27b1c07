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

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .models import ModelMatrices, ModelSpec

#: default accelerometer white-noise density², (m/s²)²/Hz: (100 µg/√Hz)², a MinIMU-9 class part
DEFAULT_QA = (100e-6 * 9.80665) ** 2
#: default bias random-walk density², (m/s³)²/Hz: (1e-4 m/s²/√s)²
DEFAULT_QB = 1e-4**2


def noise_densities(spec: ModelSpec) -> tuple[float, float]:
    """(qa, qb) of a zupt spec: the spec's values, or the defaults where unset."""
    qa = DEFAULT_QA if spec.qa is None else float(spec.qa)
    qb = DEFAULT_QB if spec.qb is None else float(spec.qb)
    return qa, qb


def zupt_matrices(spec: ModelSpec, dt: float) -> ModelMatrices:
    """Φ (2,2), G = I (2,2), Q (2,2), H (1,2), R (1,1), B (2,1) of one axis for Δt (s).

    ``dt`` must already be checked (finite, > 0).
    """
    from .models import ModelMatrices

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


def zupt_matrices_many(spec: ModelSpec, dt: np.ndarray) -> ModelMatrices:
    """``zupt_matrices`` for U values of Δt at once (vectorised; same numbers).

    Φ (U,2,2), G (U,2,2), Q (U,2,2), H (U,1,2), R (U,1,1), B (U,2,1); ``dt`` (U,)
    must already be checked (finite, > 0).
    """
    from .models import ModelMatrices

    qa, qb = noise_densities(spec)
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
    Q[:, 0, 0] = e.q * (qa * d + qb * d**3 / 3.0)
    Q[:, 0, 1] = Q[:, 1, 0] = e.q * (-qb * d**2 / 2.0)
    Q[:, 1, 1] = e.q * (qb * d)
    H = np.zeros((U, 1, 2))
    H[:, 0, 0] = 1.0
    R = np.full((U, 1, 1), spec.r * e.r)
    G = np.broadcast_to(np.eye(2), (U, 2, 2)).copy()
    return ModelMatrices(Phi=Phi, G=G, Q=Q, H=H, R=R, B=B)


def noise_from_allan(path: str | Path, axes: tuple[str, ...]) -> tuple[float, float, list[str]]:
    """(qa, qb, notes) from an ``imu-tui --allan FILE --json`` summary.

    qa = N² (N: white-noise density, m/s²/√Hz), qb = K² (K: rate random walk,
    m/s³/√Hz), each the largest over ``axes`` (one filter setting for all axes,
    so the noisiest axis sets it). When K was not identified (no +½ slope in the
    capture), qb = 3 B²/τ_B: a rate random walk K gives σ(τ) = K √(τ/3), and the
    curve still at B at τ_B bounds it, K √(τ_B/3) ≤ B; a note says so. Raises
    ``ValueError`` naming what is missing.
    """
    path = Path(path)
    try:
        doc: Any = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError("file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not an Allan summary (JSON): {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("axes"), dict):
        raise ValueError('not an Allan summary: no "axes" object')
    qa_all: list[float] = []
    qb_all: list[float] = []
    notes: list[str] = []
    for a in axes:
        ax = doc["axes"].get(a)
        if not isinstance(ax, dict):
            raise ValueError(f'no axis "{a}" in the Allan summary')
        n = _number(ax, "white_noise_density", a)
        if n is None:
            raise ValueError(f'axis "{a}": white_noise_density is missing')
        qa_all.append(n * n)
        k = _number(ax, "random_walk", a)
        if k is not None:
            qb_all.append(k * k)
            continue
        b = _number(ax, "bias_instability", a)
        tau = _number(ax, "tau_bias_instability_s", a)
        if b is None or tau is None or tau <= 0:
            raise ValueError(f'axis "{a}": neither random_walk nor bias_instability is usable')
        qb_all.append(3.0 * b * b / tau)  # K² ≤ 3 B²/τ_B (σ_K(τ) = K √(τ/3))
        notes.append(
            f"{path.name}: axis {a} has no rate random walk; qb from bias instability "
            f"3 B²/τ = 3·{b:.3g}²/{tau:.3g} s (an upper bound)"
        )
    return max(qa_all), max(qb_all), notes


def _number(ax: dict, key: str, axis: str) -> float | None:
    value = ax.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f'axis "{axis}": {key} must be a finite number, got {value!r}')
    if value < 0:
        raise ValueError(f'axis "{axis}": {key} must be >= 0, got {value}')
    return float(value)


def zupt_options(
    args: Any, axes: tuple[str, ...], gravity_mps2: float
) -> tuple[float | None, float | None, Any, tuple[str, ...]]:
    """(qa, qb, StillnessConfig, notes) from the command line (``--model zupt``).

    ``--noise-from ALLAN.json`` gives qa, qb (``noise_from_allan``); ``--qa`` /
    ``--qb`` given directly win over it; unset ones stay None (the defaults). A
    bad option raises ``UsageError`` naming it; an unusable Allan file a
    ``DataError`` naming the file.
    """
    from imu_tui.errors import DataError, UsageError

    from .stillness import StillnessConfig

    qa = qb = None
    notes: list[str] = []
    source = getattr(args, "noise_from", None)
    if source:
        try:
            qa, qb, extra = noise_from_allan(source, axes)
        except ValueError as exc:
            raise DataError.at(source, None, str(exc)) from None
        notes += extra
    for key in ("qa", "qb"):
        value = getattr(args, key, None)
        if value is None:
            continue
        if not (math.isfinite(value) and value >= 0):
            raise UsageError(f"--{key} must be a finite number >= 0, got {value}")
        if key == "qa":
            qa = float(value)
        else:
            qb = float(value)
    qa_used = DEFAULT_QA if qa is None else qa
    qb_used = DEFAULT_QB if qb is None else qb
    origin = f"from {Path(source).name}" if source else "given"
    if qa is None and qb is None:
        origin = "defaults"
    notes.append(
        f"zupt noise ({origin}): qa = {qa_used:.3g} (m/s^2)^2/Hz, qb = {qb_used:.3g} (m/s^3)^2/Hz"
    )
    options = {
        "window_s": ("--zupt-window", "zupt_window"),
        "accel_std_mps2": ("--zupt-std", "zupt_std"),
        "gravity_tol_mps2": ("--zupt-gtol", "zupt_gtol"),
        "accel_tol_mps2": ("--zupt-atol", "zupt_atol"),
        "gyro_radps": ("--zupt-gyro", "zupt_gyro"),
        "hold_s": ("--zupt-hold", "zupt_hold"),
    }
    values: dict[str, float] = {"gravity_mps2": gravity_mps2}
    for field, (flag, attr) in options.items():
        value = getattr(args, attr, None)
        if value is None:
            continue
        try:
            StillnessConfig(**{field: value})
        except ValueError:
            rule = ">= 0" if field == "hold_s" else "> 0"
            raise UsageError(f"{flag} must be a finite number {rule}, got {value}") from None
        values[field] = float(value)
    return qa, qb, StillnessConfig(**values), tuple(notes)
