"""Live plots: velocity (measured vs each filter; zupt and ins: a band under the
still periods) and log10 λ of the adaptive filters (or NIS, or the zupt/ins bias,
or with ``ins`` the top-down x–y trajectory of each filter in the nav frame).

Plots never redraw per sample: the app appends batches to a bounded
:class:`RingTable` and calls :meth:`LivePlots.redraw` from a timer (≤ 10 Hz),
which decimates the visible window to about two points per column and asks
plotext to rebuild only then. ``frames`` counts the plot renders (for the
benchmark).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from textual.app import ComposeResult
from textual.containers import Vertical
from textual_plotext import PlotextPlot

from imu_tui.tui.buffers import RingTable, decimate, decimate_path
from imu_tui.tui.engine import ADAPTIVE
from imu_tui.tui.insview import equal_limits, nice_ticks, positions

#: the track plot names its series only from this many canvas rows (its legend
#: would hide the path on a small one)
TRACK_LEGEND_ROWS = 10
COLORS = {"meas": "white", "kf": "red", "ffkf": "magenta", "afkf1": "green", "afkf2": "cyan"}


class CountingPlot(PlotextPlot):
    """A PlotextPlot that counts how often it is rendered."""

    frames = 0

    def render(self) -> Any:
        type(self).frames += 1
        self.rendered = getattr(self, "rendered", 0) + 1
        return super().render()


class LivePlots(Vertical):
    """Velocity plot above; λ (or NIS, bias, the ins trajectory) plot below."""

    def compose(self) -> ComposeResult:
        yield CountingPlot(id="plot-velocity")
        yield CountingPlot(id="plot-lambda")

    def on_mount(self) -> None:
        for plot in self.query(CountingPlot):
            plot.theme = "clear"

    @staticmethod
    def _shade_still(p: Any, t: np.ndarray, still: np.ndarray, y: float, n_bins: int) -> None:
        """zupt: a band of ``▁`` at height ``y`` (m/s) under the samples marked still,
        one mark per time bin (``n_bins`` over the window) that holds a still sample."""
        ok = np.isfinite(still) & (still >= 0.5)
        if not ok.any():
            return
        edges = np.linspace(t[0], t[-1], n_bins + 1)
        hit = np.unique(np.clip(np.searchsorted(edges, t[ok], side="right") - 1, 0, n_bins - 1))
        centres = 0.5 * (edges[hit] + edges[hit + 1])
        p.scatter(centres.tolist(), [y] * hit.shape[0], label="still", color="gray", marker="▁")

    @staticmethod
    def _draw_track(plot: Any, table: RingTable, filters: tuple[str, ...]) -> None:
        """ins: each filter's x–y path over the buffer (about two points per column),
        equal metres per braille dot on both axes, its newest position marked ``●``."""
        q = plot.plt
        q.title("track x-y [m], nav frame")
        # the canvas: the widget less the y tick labels and the frame, the title and
        # the x axis (the labels' width is known once the limits are: two passes)
        width, rows = plot.size.width, max(2, plot.size.height - 4)
        cols = max(4, width - 6)
        paths = [(f, decimate_path(positions(table, f), 2 * cols)) for f in filters]
        paths = [(f, xy) for f, xy in paths if xy.shape[0]]
        if not paths:
            q.xlim(-1, 1)
            q.ylim(-1, 1)
            return
        legend = rows >= TRACK_LEGEND_ROWS  # else the colours are the velocity plot's
        for f, xy in paths:
            color = COLORS.get(f, "yellow")
            label = f if legend else None
            q.plot(xy[:, 0].tolist(), xy[:, 1].tolist(), label=label, color=color, marker="braille")
            q.scatter([float(xy[-1, 0])], [float(xy[-1, 1])], color=color, marker="●")
        every = np.concatenate([xy for _, xy in paths])
        lo, hi = every.min(axis=0), every.max(axis=0)
        for _ in range(2):
            xlim, ylim = equal_limits((lo[0], hi[0]), (lo[1], hi[1]), cols, rows)
            # round metres, evenly spaced (plotext's own ticks follow the rows, unevenly)
            yticks = nice_ticks(*ylim, max(2, (rows + 1) // 2))
            ylabels = [f"{v:g}" for v in yticks]
            cols = max(4, width - max(len(v) for v in ylabels) - 2)
        q.xlim(*xlim)
        q.ylim(*ylim)
        xticks = nice_ticks(*xlim, max(2, cols // 10))
        q.xticks(xticks, [f"{v:g}" for v in xticks])
        q.yticks(yticks, ylabels)

    def redraw(
        self,
        table: RingTable,
        axis: str,
        filters: tuple[str, ...],
        window_s: float,
        note: str = "",
        lower: str = "lambda",
        draw_lower: bool = True,
        nav: bool = False,
    ) -> None:
        """Rebuild both figures from the last ``window_s`` seconds of ``table``
        (``lower``: ``"lambda"``, ``"nis"``, ``"bias"`` (zupt, ins) or ``"track"`` (ins: the
        whole buffer) for the bottom plot; ``draw_lower`` False leaves the bottom plot
        as it is; ``nav``: the axes are the ins nav frame's)."""
        vel = self.query_one("#plot-velocity", CountingPlot)
        lam = self.query_one("#plot-lambda", CountingPlot)
        sl = table.window(window_s)
        t = table.t[sl]
        # ~one point per column: min and max of each 2-column bucket
        width = max(5, (vel.size.width - 10) // 2)
        t_end = float(t[-1]) if t.shape[0] else 0.0
        x_lo = max(0.0, t_end - window_s)
        x_hi = max(window_s, t_end)

        p = vel.plt
        p.clear_data()
        frame = "nav " if nav else ""
        p.title(f"{frame}velocity {axis} [m/s]  {note}".rstrip())
        series = [("meas", f"v_meas_{axis}_mps")] + [(f, f"v_{f}_{axis}_mps") for f in filters]
        lows: list[float] = []  # each series' minimum (the still band goes under them)
        for name, col in series:
            if col in table.columns and t.shape[0]:
                tx, y = decimate(t, table.column(col)[sl], width)
                if y.shape[0]:
                    lows.append(float(y.min()))
                    p.plot(
                        tx.tolist(),
                        y.tolist(),
                        label=name,
                        color=COLORS.get(name, "yellow"),
                        marker="braille",
                    )
        if lows and "still" in table.columns and t.shape[0]:
            self._shade_still(p, t, table.column("still")[sl], min(lows), 2 * width)
        p.xlim(x_lo, x_hi)
        p.xlabel("t [s]")
        vel.refresh()
        if not draw_lower:
            return

        q = lam.plt
        q.clear_data()
        if lower == "track":
            self._draw_track(lam, table, filters)
            lam.refresh()
            return
        drawn = False
        log = lower != "bias"
        if lower == "nis":  # innovation consistency of every filter (≈ 1 when consistent)
            q.title(f"log10 NIS {axis}")
            cols = [(f, f"nis_{f}_{axis}") for f in filters]
        elif lower == "bias":  # zupt, ins: the estimated accelerometer bias
            q.title(f"bias {axis} [m/s²]")
            cols = [(f, f"bias_{f}_{axis}_mps2") for f in filters]
        else:
            q.title(f"log10 λ {axis}")
            cols = [(f, f"lambda_{f}_{axis}") for f in filters if f in ADAPTIVE]
        for f, col in cols:
            if col in table.columns and t.shape[0]:
                tx, y = decimate(t, table.column(col)[sl], width)
                if log:
                    y = np.log10(np.maximum(y, 1e-12))
                if y.shape[0]:
                    q.plot(
                        tx.tolist(),
                        y.tolist(),
                        label=f,
                        color=COLORS.get(f, "yellow"),
                        marker="braille",
                    )
                    drawn = True
        if not drawn:
            q.ylim(0, 1)
        q.xlim(x_lo, x_hi)
        lam.refresh()
