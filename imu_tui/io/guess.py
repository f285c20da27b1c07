"""Units a header does not state, settled from the first rows' values.

Each function takes the values of the first rows (a few hundred) and returns the
canonical unit (``imu_tui.io.columns.UNIT_SCALES``) with a short reason for the
mapping note, or None when the values do not tell (the reader then refuses and
asks for ``--units``). The rules:

- acceleration: median |a| in 0.3..3 -> g; in 3..40 -> m/s^2; integers above
  40 -> counts (a sensor profile converts them); anything else: unknown;
- gyro: counts when the acceleration is; else deg/s, which is what loggers
  print mostly (the note says it was assumed unless |w| > 35, which is no rate
  in rad/s);
- time: integer stamps by their median step d: 0.5 <= d < 500 -> ms,
  500 <= d < 5e5 -> us, 5e5 <= d < 5e8 -> ns; else s.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

import numpy as np

EPOCH_S = 1e6  # time stamps above this (s) are epoch-like: taken relative to the first
_RE_CLOCK = re.compile(r"(\d{1,2}):(\d{2}):(\d{2}(?:\.\d*)?)")


def iso_seconds(text: str | bytes) -> float:
    """ISO 8601 date-time (``2024-05-01T12:00:00.125Z``, naive = UTC) as s since
    1970, or a clock time ``HH:MM:SS.fff`` as s since midnight; ValueError else."""
    s = (text.decode() if isinstance(text, bytes) else text).strip().strip('"')
    m = _RE_CLOCK.fullmatch(s)
    if m is not None:
        return int(m.group(1)) * 3600.0 + int(m.group(2)) * 60.0 + float(m.group(3))
    dt = datetime.fromisoformat(s.replace("Z", "+00:00"))
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return dt.timestamp()


def _is_int(v: np.ndarray) -> bool:
    return bool(v.size) and bool(np.all(v == np.round(v)))


def accel_unit(a: np.ndarray) -> tuple[str | None, str]:
    """(unit or None, reason) from (n, k) accelerometer values (NaN rows ignored)."""
    a = a[np.isfinite(a).all(axis=1)]
    if a.size == 0:
        return None, "no values"
    with np.errstate(over="ignore"):  # |a| of 1e200 cells: inf, no warning
        med = float(np.median(np.linalg.norm(a, axis=1)))
    why = f"median |a| = {med:.4g}"
    if 0.3 <= med <= 3.0:
        return "g", why
    if 3.0 < med <= 40.0:
        return "m/s^2", why
    if med > 40.0 and _is_int(a):
        return "counts", why
    return None, why


def gyro_unit(w: np.ndarray, accel: str | None) -> tuple[str, str]:
    """(unit, reason) from (n, k) gyro values, given the acceleration's unit."""
    if accel == "counts":
        return "counts", "as the acceleration"
    finite = w[np.isfinite(w)]
    if finite.size and float(np.max(np.abs(finite))) > 35.0:
        return "deg/s", "|w| > 35"
    return "deg/s", "assumed"


def time_unit(t: np.ndarray) -> tuple[str, str]:
    """(unit, reason) from the first time stamps (as written, before scaling)."""
    t = t[np.isfinite(t)]
    d = np.diff(t)
    d = d[d > 0]
    if not _is_int(t) or d.size == 0:
        return "s", "not integers" if d.size else "assumed"
    med = float(np.median(d))
    why = f"integer stamps, median step {med:.6g}"
    for unit, top in (("s", 0.5), ("ms", 500.0), ("us", 5e5), ("ns", 5e8)):
        if med < top:
            return unit, why
    return "s", why
