"""What a CSV header means: which column is time, acceleration, gyro, truth.

``map_columns(header)`` turns the header's names (as written, e.g.
``["t_s", "ax_mps2", "AY_MPS2", "notes"]``) into a :class:`ColumnMap`: the used
columns with their index in a row, the field and axis they fill and the scale
to SI units. Names are case-insensitive; the first of a repeated name counts;
unknown names are ignored. Recognised (interfaces.md "Recordings"):

- time: the first of ``TIME_COLUMNS`` present (``t_s``, ``time``, ``t``,
  ``time_s`` in s; ``t_ms``, ``time_ms`` in ms);
- acceleration: the first unit of ``ACCEL_UNITS`` with any axis present:
  ``a?_mps2`` (m/s^2), ``a?_g`` (× 9.80665), ``a?_raw`` (counts: a sensor
  profile converts them);
- gyro: likewise ``g?_radps``, ``g?_dps`` (× π/180), ``g?_raw``; NaN allowed;
- with ``extras``: ``seq`` and the ``a?_raw``/``g?_raw`` counts beside SI
  columns (returned, not converted);
- truth: ``v?_true_mps`` (m/s), ``a?_true_mps2`` (m/s^2).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

from imu_tui.io.profiles import STANDARD_GRAVITY

TIME_COLUMNS: tuple[tuple[str, float], ...] = (
    ("t_s", 1.0),
    ("time", 1.0),
    ("t", 1.0),
    ("time_s", 1.0),
    ("t_ms", 1e-3),
    ("time_ms", 1e-3),
)
ACCEL_UNITS: tuple[tuple[str, float | None], ...] = (
    ("mps2", 1.0),
    ("g", STANDARD_GRAVITY),
    ("raw", None),  # needs a sensor profile
)
GYRO_UNITS: tuple[tuple[str, float | None], ...] = (
    ("radps", 1.0),
    ("dps", math.pi / 180.0),
    ("raw", None),
)
AXES = ("x", "y", "z")
# a lower-case name of a recording's column: its presence makes a first line a header
_KNOWN_COLUMN = re.compile(
    r"^(t_s|time|t|time_s|t_ms|time_ms|seq|[ag][xyz]_(mps2|g|raw|radps|dps)|"
    r"[av][xyz]_true_mps2?)$"
)


def is_known_column(name: str) -> bool:
    """``name`` (lower case, stripped) is a column of a recording, e.g. ``ax_mps2``."""
    return _KNOWN_COLUMN.match(name) is not None


@dataclass
class Column:
    """One used column.

    Attributes:
        index: its position in a row (0-based).
        name: its name as written (``seq`` and the unit names: lower case).
        kind: the field it fills: ``"time"``, ``"seq"``, ``"accel"``, ``"gyro"``,
            ``"accel_raw"``, ``"gyro_raw"`` (counts to convert),
            ``"accel_raw_extra"``, ``"gyro_raw_extra"`` (counts beside SI
            columns), ``"vtrue"``, ``"atrue"``.
        axis: 0, 1, 2 for x, y, z (0 for time and seq).
        scale: value × scale is SI (s, m/s^2, rad/s); 1.0 for counts.
        allow_nan: NaN cells are accepted (gyro columns).
    """

    index: int
    name: str
    kind: str
    axis: int = 0
    scale: float = 1.0
    allow_nan: bool = False


@dataclass
class ColumnMap:
    """What a header means (see the module docstring).

    Attributes:
        cols: the used columns in the order they are parsed: time, seq,
            acceleration, gyro, raw extras, truth.
        time: the time column's name as written, or None.
        accel: the acceleration unit (``"mps2"``, ``"g"``, ``"raw"``), or None.
        gyro: the gyro unit (``"radps"``, ``"dps"``, ``"raw"``), or None.
        raw: raw-count extras were found (only with ``extras``).
        truth: any truth column was found.
        need_profile: acceleration or gyro is in counts: a sensor profile is needed.
    """

    cols: list[Column] = field(default_factory=list)
    time: str | None = None
    accel: str | None = None
    gyro: str | None = None
    raw: bool = False
    truth: bool = False
    need_profile: bool = False

    def summary(self) -> dict[str, Any]:
        """``{"time": "t_s", "accel": "mps2", "gyro": "radps", "truth": True}``
        (and ``"raw": True`` before ``"truth"`` when raw extras were found)."""
        out: dict[str, Any] = {"time": self.time, "accel": self.accel, "gyro": self.gyro}
        if self.raw:
            out["raw"] = True
        out["truth"] = self.truth
        return out


def _units(
    m: ColumnMap,
    names: dict[str, int],
    prefix: str,
    units: tuple[tuple[str, float | None], ...],
    kind: str,
    allow_nan: bool,
) -> str | None:
    """Add the axes of the first unit present (``{prefix}{axis}_{unit}``); its unit or None."""
    for unit, scale in units:
        present = [(a, f"{prefix}{a}_{unit}") for a in AXES if f"{prefix}{a}_{unit}" in names]
        if present:
            m.need_profile |= scale is None
            k = kind if scale is not None else f"{kind}_raw"
            for a, n in present:
                m.cols.append(Column(names[n], n, k, AXES.index(a), scale or 1.0, allow_nan))
            return unit
    return None


def map_columns(header: list[str], extras: bool = False) -> ColumnMap:
    """The :class:`ColumnMap` of a header row (names as written, in row order).

    Args:
        header: the header's cells, e.g. ``["t_s", "ax_mps2", "ay_mps2", "az_mps2"]``.
        extras: also use ``seq`` and raw counts beside SI columns.

    A header without time or acceleration maps too (``time``/``accel`` None):
    whether that is an error is the reader's call.
    """
    names = {n.lower(): i for i, n in reversed(list(enumerate(header))) if n}
    m = ColumnMap()
    for name, scale in TIME_COLUMNS:
        if name in names:
            m.cols.append(Column(names[name], header[names[name]], "time", scale=scale))
            m.time = header[names[name]]
            break
    if "seq" in names and extras:
        m.cols.append(Column(names["seq"], "seq", "seq"))
    m.accel = _units(m, names, "a", ACCEL_UNITS, "accel", False)
    m.gyro = _units(m, names, "g", GYRO_UNITS, "gyro", True)
    # raw counts alongside SI columns are returned too (not converted)
    for p, kind, unit in (("a", "accel", m.accel), ("g", "gyro", m.gyro)):
        if unit != "raw" and extras:
            for a in AXES:
                n = f"{p}{a}_raw"
                if n in names:
                    m.cols.append(Column(names[n], n, f"{kind}_raw_extra", AXES.index(a)))
                    m.raw = True
    for prefix, unit, kind in (("v", "true_mps", "vtrue"), ("a", "true_mps2", "atrue")):
        for a in AXES:
            n = f"{prefix}{a}_{unit}"
            if n in names:
                m.cols.append(Column(names[n], n, kind, AXES.index(a)))
                m.truth = True
    return m
