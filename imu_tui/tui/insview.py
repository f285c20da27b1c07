"""What the live view says about the strapdown model ``ins``: attitude, position, path.

Read from the plot buffer (:class:`imu_tui.tui.buffers.RingTable`), so the
readout shows exactly the numbers the plots show: each running filter's newest
roll, pitch and yaw (degrees), the shown filter's newest nav-frame position and
the length of its path over the buffer, and the stance detector's newest flag
and the stance fraction of the plotted window. Also the limits that give the
top-down trajectory plot equal metres per dot on both axes. Plain numpy; no
textual here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from imu_tui.tui.buffers import RingTable
from imu_tui.tui.engine import ANGLES
from imu_tui.tui.zuptview import still_state

STANCE_MARK = "● stance"
MOVING_MARK = "○ moving"
#: a terminal cell is about twice as tall as it is wide
CELL_ASPECT = 2.0


@dataclass(frozen=True)
class InsView:
    """The ins readout's content.

    Attributes:
        shown: the filter the status line speaks for (the first running one).
        rpy_deg: filter label -> newest finite (roll, pitch, yaw), degrees (yaw in
            (-180, 180]); only filters aligned so far.
        position_m: the shown filter's newest finite nav-frame (x, y, z), m, or None.
        path_m: length of the shown filter's x–y path over the buffer, m.
        still: the stance detector's newest flag (None: no sample yet).
        fraction: stance fraction of the window's samples (NaN: no sample yet).
        window_s: the window the fraction covers, s.
    """

    shown: str
    rpy_deg: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    position_m: tuple[float, float, float] | None = None
    path_m: float = 0.0
    still: bool | None = None
    fraction: float = float("nan")
    window_s: float = 10.0

    @property
    def aligned(self) -> bool:
        return self.shown in self.rpy_deg

    def line(self) -> str:
        """One short line for the status bar, e.g. ``kf r +1.2° p -0.4° y +87.0°``."""
        if self.still is None:
            return "ins: no data yet"
        if not self.aligned:
            return "ins: aligning (hold the board still)"
        r, p, y = (_deg(v) for v in self.rpy_deg[self.shown])
        return f"{self.shown} r {r}° p {p}° y {y}°"

    def lines(self) -> str:
        """A few short lines for the filter panel (one attitude per filter)."""
        if self.still is None:
            return "ins: no data yet"
        mark = STANCE_MARK if self.still else MOVING_MARK
        out = [f"{mark}  {self.fraction:.0%} (last {self.window_s:g} s)"]
        if not self.aligned:
            return "\n".join([*out, "aligning: hold still"])
        out.append("      roll  pitch   yaw °")
        for f, (r, p, y) in self.rpy_deg.items():
            out.append(f"{f:<6}{_deg(r):>5} {_deg(p):>6} {_deg(y):>6}")
        if self.position_m is not None:
            x, y_, _ = self.position_m
            out.append(f"at {x:+.1f} {y_:+.1f} m · path {self.path_m:.1f} m")
        return "\n".join(out)


def _deg(v: float) -> str:
    """Degrees to one decimal with a sign, never ``-0.0``."""
    return f"{round(v, 1) + 0.0:+.1f}"


def _last_finite_row(m: np.ndarray) -> np.ndarray | None:
    ok = np.flatnonzero(np.isfinite(m).all(axis=1))
    return m[ok[-1]] if ok.shape[0] else None


def positions(table: RingTable, f: str) -> np.ndarray:
    """(n, 2) x–y nav-frame positions of filter ``f`` over the buffer, m (NaN before
    the alignment; empty without the columns)."""
    cols = (f"p_{f}_x_m", f"p_{f}_y_m")
    if not all(c in table.columns for c in cols):
        return np.empty((0, 2))
    return np.column_stack([table.column(c) for c in cols]).astype(np.float64)


def path_length(xy: np.ndarray) -> float:
    """Length of a polyline (n, 2), m, over its finite rows."""
    xy = xy[np.isfinite(xy).all(axis=1)]
    if xy.shape[0] < 2:
        return 0.0
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def ins_view(table: RingTable, filters: tuple[str, ...], window_s: float) -> InsView:
    """The readout from ``table`` (attitude and position: the newest rows; the stance
    fraction: the last ``window_s`` seconds; the path: the whole buffer).

    Args:
        table: the plot buffer with the ``still``, ``p_<f>_<a>_m`` and
            ``<angle>_<f>_rad`` columns.
        filters: running filters' labels, in display order (the first is shown).
        window_s: plot window, s (> 0).
    """
    shown = filters[0] if filters else ""
    still, fraction = still_state(table, window_s)
    if still is None:
        return InsView(shown, window_s=window_s)
    rpy: dict[str, tuple[float, float, float]] = {}
    for f in filters:
        cols = [f"{angle}_{f}_rad" for angle in ANGLES]
        if all(c in table.columns for c in cols):
            row = _last_finite_row(np.column_stack([table.column(c) for c in cols]))
            if row is not None:
                r, p, y = np.degrees(row.astype(np.float64))
                rpy[f] = (float(r), float(p), float(y))
    position = None
    pcols = [f"p_{shown}_{a}_m" for a in "xyz"]
    if all(c in table.columns for c in pcols):
        row = _last_finite_row(np.column_stack([table.column(c) for c in pcols]))
        if row is not None:
            position = (float(row[0]), float(row[1]), float(row[2]))
    return InsView(
        shown,
        rpy,
        position,
        path_length(positions(table, shown)),
        still,
        fraction,
        window_s,
    )


def equal_limits(
    x: tuple[float, float],
    y: tuple[float, float],
    columns: int,
    rows: int,
    cell_aspect: float = CELL_ASPECT,
    margin: float = 0.05,
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits around the data ranges ``x`` and ``y`` (m) that give equal metres
    per unit length on a canvas of ``columns`` × ``rows`` cells (a cell
    ``cell_aspect`` times as tall as wide): the tighter axis is widened about its
    centre. A range of zero width becomes 1 m.

    Returns:
        ((x_lo, x_hi), (y_lo, y_hi)).
    """
    columns, rows = max(1, int(columns)), max(1, int(rows))
    cx, cy = 0.5 * (x[0] + x[1]), 0.5 * (y[0] + y[1])
    wx = max(x[1] - x[0], 0.0) * (1 + 2 * margin)
    wy = max(y[1] - y[0], 0.0) * (1 + 2 * margin)
    if not (math.isfinite(wx) and math.isfinite(wy)):
        return (x, y)
    if wx == 0 and wy == 0:
        wx = wy = 1.0
    # metres per column must equal metres per row / cell_aspect
    per_col = max(wx / columns, wy / (rows * cell_aspect))
    wx, wy = per_col * columns, per_col * rows * cell_aspect
    return (cx - wx / 2, cx + wx / 2), (cy - wy / 2, cy + wy / 2)


def nice_ticks(lo: float, hi: float, most: int) -> list[float]:
    """At most ``most`` (>= 2) round tick values (1, 2 or 5 × 10^k apart) in [lo, hi],
    the finest such step that gives two or more (else the one tick there is)."""
    most = max(2, int(most))
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        return [lo]
    fallback = None
    for k in range(math.floor(math.log10(span / most)), math.ceil(math.log10(span)) + 1):
        for m in (1.0, 2.0, 5.0):
            step = m * 10.0**k
            first, last = math.ceil(lo / step), math.floor(hi / step)
            ticks = [round(i * step, 10) for i in range(first, last + 1)]
            if len(ticks) <= most:
                if len(ticks) >= 2:
                    return ticks
                fallback = fallback or ticks  # one tick only: a coarser step gives no more
    return fallback or [lo, hi]
