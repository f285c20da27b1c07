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
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Static
from textual_plotext import PlotextPlot

from imu_tui.tui.buffers import RingTable, decimate, decimate_path
from imu_tui.tui.engine import ADAPTIVE
from imu_tui.tui.insview import equal_limits, nice_ticks, positions

COLORS = {"meas": "white", "kf": "red", "ffkf": "magenta", "afkf1": "green", "afkf2": "cyan"}
#: the same colours for the legend rows (rich names; plotext's "white" is the default fg)
RICH_COLORS = {
    "meas": "default",
    "kf": "red",
    "ffkf": "magenta",
    "afkf1": "green",
    "afkf2": "cyan",
    "still": "grey50",
}
Y_LABEL_WIDTH = 6  # characters of every y tick label (so the time axes line up)


class CountingPlot(PlotextPlot):
    """A PlotextPlot that counts how often it is rendered."""

    frames = 0

    def render(self) -> Any:
        type(self).frames += 1
        self.rendered = getattr(self, "rendered", 0) + 1
        return super().render()


class PlotPair(Vertical):
    """Two plots on one time axis, each under its legend row; ``PLOTS`` names them
    (``legend-<name>``, ``plot-<name>``)."""

    PLOTS: tuple[str, str] = ("upper", "lower")

    def compose(self) -> ComposeResult:
        for name in self.PLOTS:
            yield Static("", id=f"legend-{name}", classes="legend")
            yield CountingPlot(id=f"plot-{name}")

    def on_mount(self) -> None:
        for plot in self.query(CountingPlot):
            plot.theme = "clear"


class LivePlots(PlotPair):
    """Velocity plot above; λ (or NIS, bias, the ins trajectory) plot below."""

    PLOTS = ("velocity", "lambda")

    @staticmethod
    def _shade_still(p: Any, t: np.ndarray, still: np.ndarray, y: float, n_bins: int) -> bool:
        """zupt: a band of ``▁`` at height ``y`` (m/s) under the samples marked still,
        one mark per time bin (``n_bins`` over the window) that holds a still sample;
        False when none is still (no band)."""
        ok = np.isfinite(still) & (still >= 0.5)
        if not ok.any():
            return False
        edges = np.linspace(t[0], t[-1], n_bins + 1)
        hit = np.unique(np.clip(np.searchsorted(edges, t[ok], side="right") - 1, 0, n_bins - 1))
        centres = 0.5 * (edges[hit] + edges[hit + 1])
        p.scatter(centres.tolist(), [y] * hit.shape[0], color="gray", marker="▁")
        return True

    @staticmethod
    def _draw_track(plot: Any, table: RingTable, filters: tuple[str, ...]) -> None:
        """ins: each filter's x–y path over the buffer (about two points per column),
        equal metres per braille dot on both axes, its newest position marked ``●``."""
        q = plot.plt
        # the canvas: the widget less the y tick labels and the frame and the x axis
        # (the labels' width is known once the limits are: two passes)
        width, rows = plot.size.width, max(2, plot.size.height - 3)
        cols = max(4, width - 6)
        paths = [(f, decimate_path(positions(table, f), 2 * cols)) for f in filters]
        paths = [(f, xy) for f, xy in paths if xy.shape[0]]
        if not paths:
            q.xlim(-1, 1)
            q.ylim(-1, 1)
            return
        for f, xy in paths:  # (the names are in the legend row above)
            color = COLORS.get(f, "yellow")
            q.plot(xy[:, 0].tolist(), xy[:, 1].tolist(), color=color, marker="braille")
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
        series = [("meas", f"v_meas_{axis}_mps")] + [(f, f"v_{f}_{axis}_mps") for f in filters]
        lows: list[float] = []  # each series' minimum (the still band goes under them)
        highs: list[float] = []
        for name, col in series:
            if col in table.columns and t.shape[0]:
                tx, y = decimate(t, table.column(col)[sl], width)
                if y.shape[0]:
                    lows.append(float(y.min()))
                    highs.append(float(y.max()))
                    p.plot(
                        tx.tolist(), y.tolist(), color=COLORS.get(name, "yellow"), marker="braille"
                    )
        names = [name for name, _ in series]
        if lows and "still" in table.columns and t.shape[0]:
            if self._shade_still(p, t, table.column("still")[sl], min(lows), 2 * width):
                names.append("still")
        self._legend("#legend-velocity", f"{frame}velocity {axis} [m/s]", names, note)
        time_axes(vel, x_lo, x_hi, lows, highs)
        vel.refresh()
        if not draw_lower:
            return

        q = lam.plt
        q.clear_data()
        if lower == "track":
            self._legend("#legend-lambda", "track x-y [m], nav frame", list(filters))
            self._draw_track(lam, table, filters)
            lam.refresh()
            return
        log = lower != "bias"
        if lower == "nis":  # innovation consistency of every filter (≈ 1 when consistent)
            title = f"log10 NIS {axis}"
            cols = [(f, f"nis_{f}_{axis}") for f in filters]
        elif lower == "bias":  # zupt, ins: the estimated accelerometer bias
            title = f"bias {axis} [m/s²]"
            cols = [(f, f"bias_{f}_{axis}_mps2") for f in filters]
        else:
            title = f"log10 λ {axis}"
            cols = [(f, f"lambda_{f}_{axis}") for f in filters if f in ADAPTIVE]
        lows, highs = [], []
        for f, col in cols:
            if col in table.columns and t.shape[0]:
                tx, y = decimate(t, table.column(col)[sl], width)
                if log:
                    y = np.log10(np.maximum(y, 1e-12))
                if y.shape[0]:
                    lows.append(float(y.min()))
                    highs.append(float(y.max()))
                    q.plot(tx.tolist(), y.tolist(), color=COLORS.get(f, "yellow"), marker="braille")
        self._legend("#legend-lambda", title, [f for f, _ in cols])
        time_axes(lam, x_lo, x_hi, lows, highs)
        lam.refresh()

    def _legend(self, selector: str, title: str, names: list[str], note: str = "") -> None:
        box = self.query_one(selector, Static)
        box.update(legend_text(title, names, note), layout=False)


def legend_text(
    title: str, names: list[str], note: str = "", colors: dict[str, str] | None = None
) -> Text:
    """The row above a plot: its title, ``note`` (cut last), then each series' name
    after a mark in its colour (a legend inside the canvas would hide the data)."""
    colors = RICH_COLORS if colors is None else colors
    text = Text(title, no_wrap=True, overflow="ellipsis")
    if note:
        text.append(f" {note}", style="bold")
    for name in names:
        mark = " ▁" if name == "still" else " ━"
        color = colors.get(name, "yellow")
        text.append(mark, style="default" if color == "white" else color)
        text.append(name)
    return text


def time_axes(plot: Any, x_lo: float, x_hi: float, lows: list[float], highs: list[float]) -> None:
    """Round ticks on both axes; the y labels are ``Y_LABEL_WIDTH`` wide on every
    plot, so the plots sharing the time axis line up column for column."""
    q = plot.plt
    rows = max(2, plot.size.height - 3)  # the frame and the x labels take 3 rows
    cols = max(4, plot.size.width - Y_LABEL_WIDTH - 2)
    lo, hi = y_limits(lows, highs)
    yticks = nice_ticks(lo, hi, max(2, (rows + 1) // 2))
    q.ylim(lo, hi)
    q.yticks(yticks, [tick_label(v).rjust(Y_LABEL_WIDTH) for v in yticks])
    q.xlim(x_lo, x_hi)
    xticks = nice_ticks(x_lo, x_hi, max(2, cols // 8))
    labels = [tick_label(v) for v in xticks]
    if labels:
        labels[-1] += " s"
    q.xticks(xticks, labels)


def y_limits(lows: list[float], highs: list[float]) -> tuple[float, float]:
    """The y range of the data, widened 5 % each way (a flat line: ±1 around it,
    or ±10 % of its size; no data: 0 to 1)."""
    if not lows:
        return 0.0, 1.0
    lo, hi = min(lows), max(highs)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return 0.0, 1.0
    span = hi - lo
    if span <= 1e-12 * max(1.0, abs(hi)):
        pad = 0.1 * abs(hi) if abs(hi) > 1e-9 else 1.0
        return lo - pad, hi + pad
    return lo - 0.05 * span, hi + 0.05 * span


def tick_label(v: float) -> str:
    """A round tick value in at most ``Y_LABEL_WIDTH`` characters (``0.25``, ``-12``, ``1e+06``)."""
    text = f"{v:g}"
    return text if len(text) <= Y_LABEL_WIDTH else f"{v:.2g}"
