"""What the live view says about the ``zupt`` model: stillness and the bias estimate.

Read from the plot buffer (:class:`imu_tui.tui.buffers.RingTable`), so the
indicator shows exactly the numbers the plots show: the newest ``still`` flag
of the pipeline's stillness detector, the still fraction of the plotted window,
and each running filter's newest bias estimate of the shown axis. Plain numpy;
no textual here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imu_tui.tui.buffers import RingTable

STILL_MARK = "● still"
MOVING_MARK = "○ moving"


@dataclass(frozen=True)
class ZuptView:
    """The zupt indicator's content.

    Attributes:
        still: the newest stillness flag (None: no sample yet).
        fraction: fraction of the window's samples marked still, in [0, 1]
            (NaN: no sample yet).
        window_s: the window the fraction covers, s.
        axis: the shown axis.
        bias_mps2: filter label -> newest finite bias estimate of ``axis``, m/s^2
            (only filters that have one).
    """

    still: bool | None
    fraction: float
    window_s: float
    axis: str
    bias_mps2: dict[str, float] = field(default_factory=dict)

    def line(self) -> str:
        """One line for the status bar, e.g. ``● still 42% of 10 s · b_x kf +0.0501 m/s²``."""
        if self.still is None:
            return f"zupt: no data yet · {self.axis}"
        mark = STILL_MARK if self.still else MOVING_MARK
        parts = [f"{mark} {self.fraction:.0%} of {self.window_s:g} s"]
        if self.bias_mps2:
            biases = " ".join(f"{f} {b:+.4f}" for f, b in self.bias_mps2.items())
            parts.append(f"b_{self.axis} {biases} m/s²")
        return " · ".join(parts)

    def lines(self) -> str:
        """A few short lines for the filter panel (one bias per line)."""
        if self.still is None:
            return "zupt: no data yet"
        mark = STILL_MARK if self.still else MOVING_MARK
        out = [f"{mark}  {self.fraction:.0%} still", f"  (last {self.window_s:g} s)"]
        out.append(f"bias {self.axis} [m/s²]")
        for f, b in self.bias_mps2.items():
            out.append(f"  {f:<6}{b:+.4f}")
        return "\n".join(out)


def _last_finite(y: np.ndarray) -> float | None:
    ok = np.flatnonzero(np.isfinite(y))
    return float(y[ok[-1]]) if ok.shape[0] else None


def still_state(table: RingTable, window_s: float) -> tuple[bool | None, float]:
    """(newest flag, fraction of the last ``window_s`` seconds marked still) of the
    ``still`` column (1 still, 0 moving, NaN where the model has no detector);
    (None, NaN) without a known flag."""
    sl = table.window(window_s)
    still_col = table.column("still")[sl] if "still" in table.columns else np.empty(0)
    known = still_col[np.isfinite(still_col)]
    if known.shape[0] == 0:
        return None, float("nan")
    return bool(known[-1] >= 0.5), float(np.mean(known >= 0.5))


def zupt_view(table: RingTable, axis: str, filters: tuple[str, ...], window_s: float) -> ZuptView:
    """The indicator from the last ``window_s`` seconds of ``table``.

    Args:
        table: the plot buffer with the ``still`` column (1 still, 0 moving,
            NaN where the model is not zupt) and ``bias_<f>_<axis>_mps2`` columns.
        axis: shown axis (``x`` ...).
        filters: running filters' labels, in display order.
        window_s: plot window, s (> 0).
    """
    still, fraction = still_state(table, window_s)
    if still is None:
        return ZuptView(None, float("nan"), window_s, axis)
    sl = table.window(window_s)
    bias: dict[str, float] = {}
    for f in filters:
        col = f"bias_{f}_{axis}_mps2"
        if col in table.columns:
            b = _last_finite(table.column(col)[sl])
            if b is not None:
                bias[f] = b
    return ZuptView(still, fraction, window_s, axis, bias)
