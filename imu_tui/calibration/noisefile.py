"""Filter noise settings read from an Allan summary (``imu-tui --allan FILE --json``).

Reads the JSON file only (through ``imu_tui.jsonfile``: bounded, no numpy): the
white-noise density N and the rate random walk K of each axis, as the zupt model's
qa = N² and qb = K².
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


def noise_from_allan(
    path: str | Path, axes: tuple[str, ...], key: str = "axes"
) -> tuple[float, float, list[str]]:
    """(qa, qb, notes) from an ``imu-tui --allan FILE --json`` summary.

    ``key``: ``"axes"`` (the accelerometer, the default) or ``"gyro_axes"`` (the gyro:
    N in rad/s/√Hz, K in rad/s²/√Hz); the gyro block is optional, so a summary
    without it raises ``LookupError``.

    qa = N² (N: white-noise density, m/s²/√Hz), qb = K² (K: rate random walk,
    m/s³/√Hz), each the largest over ``axes`` (one filter setting for all axes;
    per quantity, so N and K may come from different axes). When K was not
    identified (no +½ slope in the capture), K is the summary's
    ``random_walk_bound`` (the fit's upper bound, the ``K <`` of ``--allan``'s
    text); a summary without it gives qb = 3 B²/τ_B: a rate random walk K gives
    σ(τ) = K √(τ/3), and the curve still at B at τ_B bounds it, K √(τ_B/3) ≤ B. A
    note says so. Raises
    ``ValueError`` naming what is missing, and ``DataError`` naming the file when it
    is not a JSON file ``imu_tui.jsonfile.read_json`` accepts (too large, too deep,
    not a regular file).
    """
    from imu_tui.jsonfile import read_json

    path = Path(path)
    doc: Any = read_json(path, "Allan summary")
    return noise_from_doc(doc, axes, key, path.name)


def noise_from_doc(
    doc: Any, axes: tuple[str, ...], key: str = "axes", name: str = "Allan summary"
) -> tuple[float, float, list[str]]:
    """(N², K², notes) of an Allan summary already read (see :func:`noise_from_allan`;
    ``name`` is the file's name in the notes). Also what ``--allan --kalibr`` writes."""
    if not isinstance(doc, dict) or not isinstance(doc.get("axes"), dict):
        raise ValueError('not an Allan summary: no "axes" object')
    if key != "axes" and not isinstance(doc.get(key), dict):
        raise LookupError(f'no "{key}" in the Allan summary')
    if key == "axes" and not doc["axes"] and doc.get("accelerometer"):
        raise ValueError(f"no accelerometer axes: {doc['accelerometer']}")
    qa_all: list[float] = []
    qb_all: list[float] = []
    notes: list[str] = []
    for a in axes:
        ax = doc[key].get(a)
        if not isinstance(ax, dict):
            raise ValueError(f'no axis "{a}" in the Allan summary\'s "{key}"')
        n = _number(ax, "white_noise_density", a)
        if n is None:
            raise ValueError(f'axis "{a}": white_noise_density is missing')
        qa_all.append(n * n)
        k = _number(ax, "random_walk", a)
        if k is not None:
            qb_all.append(k * k)
            continue
        bound = _number(ax, "random_walk_bound", a)
        if bound is not None:  # the summary's own bound (its text prints K < bound)
            qb_all.append(bound * bound)
            notes.append(
                f"{name}: {'gyro ' if key != 'axes' else ''}axis {a} has no rate random walk; "
                f"K from the summary's random_walk_bound {bound:.3g} (an upper bound)"
            )
            continue
        b = _number(ax, "bias_instability", a)
        tau = _number(ax, "tau_bias_instability_s", a)
        if b is None or tau is None or tau <= 0:
            raise ValueError(f'axis "{a}": neither random_walk nor bias_instability is usable')
        qb_all.append(3.0 * b * b / tau)  # K² ≤ 3 B²/τ_B (σ_K(τ) = K √(τ/3))
        notes.append(
            f"{name}: {'gyro ' if key != 'axes' else ''}axis {a} has no rate random walk; "
            "K² from the bias instability "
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
