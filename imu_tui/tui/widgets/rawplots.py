"""Raw view: the samples as they arrive, before any filter -- accelerometer ax, ay,
az and |a| (m/s²) above, gyro gx, gy, gz (rad/s) below -- over the plot window,
decimated to two points per column like the estimate plots (so any rate up to
1666 Hz costs the same per redraw). The points are drawn as points, not joined:
each column shows its minimum and maximum (the signal's envelope). Raw samples
are noisy, and lines between a column's extremes filled the plot with vertical
strokes that cost plotext about as much again as everything else the view does
(40 % of a core against 21 % at 1666 Hz over 120 s)."""

from __future__ import annotations

from typing import Any

import numpy as np
from textual.widgets import Static

from imu_tui.tui.buffers import RingTable, decimate
from imu_tui.tui.widgets.plots import CountingPlot, PlotPair, legend_text, time_axes

#: the raw view's buffer columns (SI, as the sensor profile converts the counts)
RAW_COLUMNS = ("ax", "ay", "az", "a_norm", "gx", "gy", "gz")
RAW_COLORS = {
    "ax": "red",
    "ay": "green",
    "az": "cyan",
    "|a|": "white",
    "gx": "red",
    "gy": "green",
    "gz": "cyan",
}


def raw_series(batch: Any) -> dict[str, np.ndarray]:
    """The raw view's columns of a batch: ``accel_mps2`` (n, 3), its norm
    |a| = sqrt(ax² + ay² + az²), and ``gyro_radps`` (n, 3)."""
    a = np.asarray(batch.accel_mps2, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(batch.gyro_radps, dtype=np.float64).reshape(-1, 3)
    out = {name: a[:, j] for j, name in enumerate(("ax", "ay", "az"))}
    out["a_norm"] = np.sqrt(np.einsum("ij,ij->i", a, a))
    out.update({name: g[:, j] for j, name in enumerate(("gx", "gy", "gz"))})
    return out


class RawPlots(PlotPair):
    """Accelerometer plot above, gyro plot below (one shared time axis)."""

    PLOTS = ("accel", "gyro")

    def redraw(
        self,
        table: RingTable,
        window_s: float,
        note: str = "",
        draw_upper: bool = True,
        draw_lower: bool = True,
    ) -> None:
        """Rebuild the figures from the last ``window_s`` seconds of ``table``
        (columns ``RAW_COLUMNS``): the accel plot if ``draw_upper``, the gyro plot if
        ``draw_lower`` (the other is left as it is)."""
        sl = table.window(window_s)
        t = table.t[sl]
        t_end = float(t[-1]) if t.shape[0] else 0.0
        x_lo, x_hi = max(0.0, t_end - window_s), max(window_s, t_end)
        for plot_id, legend_id, title, cols in (
            ("#plot-accel", "#legend-accel", "accel [m/s²]", ("ax", "ay", "az", "a_norm")),
            ("#plot-gyro", "#legend-gyro", "gyro [rad/s]", ("gx", "gy", "gz")),
        ):
            if not (draw_upper if plot_id == "#plot-accel" else draw_lower):
                continue
            plot = self.query_one(plot_id, CountingPlot)
            width = max(5, (plot.size.width - 10) // 2)
            q = plot.plt
            q.clear_data()
            lows: list[float] = []
            highs: list[float] = []
            names = []
            for col in cols:
                name = "|a|" if col == "a_norm" else col
                names.append(name)
                if not t.shape[0]:
                    continue
                tx, y = decimate(t, table.column(col)[sl], width)
                if y.shape[0]:
                    lows.append(float(y.min()))
                    highs.append(float(y.max()))
                    color = RAW_COLORS[name]
                    q.scatter(tx.tolist(), y.tolist(), color=color, marker="braille")
            legend = legend_text(title, names, note if plot_id == "#plot-accel" else "", RAW_COLORS)
            self.query_one(legend_id, Static).update(legend, layout=False)
            time_axes(plot, x_lo, x_hi, lows, highs)
            plot.refresh()
