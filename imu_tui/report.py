"""Running metrics of a filtering run, and the summary as JSON, a table and plots.

Metrics are running sums, so a file of any length costs constant memory. Per
axis ``a`` and filter ``f`` (over the N samples, NaN estimates skipped):

    mse_meas    = (1/N) Σ (v_f[k] − v_meas[k])²     m²/s²  (the thesis's figure)
    rmse_true   = √((1/N) Σ (v_f[k] − v_true[k])²)  m/s    (truth columns only, else None)
    nis_mean    = (1/N) Σ NIS[k]                    (≈ 1 for a consistent scalar filter)
    lambda_mean = (1/N) Σ λ[k],  lambda_max = max λ[k]
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from typing import IO, Any

import numpy as np

from imu_tui.pipeline import EstimateChunk

_ANSI = re.compile(r"\x1b\[[0-9;]*m")  # colour codes plotext leaves even in its "clear" theme
METRIC_KEYS = ("mse_meas", "rmse_true", "nis_mean", "lambda_mean", "lambda_max")


class _Sums:
    """Running sums for one filter, all axes at once (arrays of shape (n_axes,))."""

    def __init__(self, n_axes: int) -> None:
        z = np.zeros(n_axes)
        self.sse_meas, self.n_meas = z.copy(), z.copy()
        self.sse_true, self.n_true = z.copy(), z.copy()
        self.nis, self.n_nis = z.copy(), z.copy()
        self.lam, self.n_lam = z.copy(), z.copy()
        self.lam_max = np.full(n_axes, -np.inf)


def _add(total: np.ndarray, count: np.ndarray, values: np.ndarray) -> None:
    """total += column sums of values (n, k), count += non-NaN rows per column."""
    if np.isnan(values).any():
        ok = ~np.isnan(values)
        values = np.where(ok, values, 0.0)
        count += ok.sum(axis=0)
    else:
        count += values.shape[0]
    total += np.ones(values.shape[0]) @ values  # BLAS: far faster than sum(axis=0)


def _column_max(values: np.ndarray) -> np.ndarray:
    """NaN-ignoring max of each column of values (n, k); -inf for an all-NaN column."""
    return np.array([np.nanmax(c) if not np.isnan(c).all() else -np.inf for c in values.T])


class Metrics:
    """Accumulates the summary metrics chunk by chunk (see the module doc)."""

    def __init__(self, axes: tuple[str, ...], labels: tuple[str, ...]) -> None:
        self.axes = axes
        self.labels = labels
        self.samples = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self._sums = {f: _Sums(len(axes)) for f in labels}
        self._has_truth = False

    def update(self, est: EstimateChunk) -> None:
        """Add one chunk of estimates."""
        n = len(est)
        if n == 0:
            return
        if self.t_first is None:
            self.t_first = float(est.t_s[0])
        self.t_last = float(est.t_s[-1])
        self.samples += n
        if est.v_true is not None:
            self._has_truth = True
        for f in self.labels:
            out, s = est.filters[f], self._sums[f]
            x = np.asarray(out.x, dtype=float)
            _add(s.sse_meas, s.n_meas, (x - est.v_meas) ** 2)
            if est.v_true is not None:
                _add(s.sse_true, s.n_true, (x - est.v_true) ** 2)
            _add(s.nis, s.n_nis, np.asarray(out.nis, dtype=float))
            lam = np.asarray(out.lam, dtype=float)
            _add(s.lam, s.n_lam, lam)
            s.lam_max = np.fmax(s.lam_max, _column_max(lam))

    @property
    def duration_s(self) -> float:
        """Span covered by the samples, s: N × the mean sample interval."""
        if self.samples < 2 or self.t_first is None or self.t_last is None:
            return 0.0
        return (self.t_last - self.t_first) * self.samples / (self.samples - 1)

    @property
    def rate_hz(self) -> float | None:
        """Mean sample rate, Hz (None with fewer than two samples)."""
        if self.samples < 2 or self.t_last == self.t_first:
            return None
        return (self.samples - 1) / (self.t_last - self.t_first)

    def results(self) -> dict[str, dict[str, dict[str, float | None]]]:
        """``{axis: {filter: {mse_meas, rmse_true, nis_mean, lambda_mean, lambda_max}}}``."""

        def ratio(total: np.ndarray, count: np.ndarray, i: int) -> float | None:
            return float(total[i] / count[i]) if count[i] > 0 else None

        out: dict[str, dict[str, dict[str, float | None]]] = {}
        for i, axis in enumerate(self.axes):
            out[axis] = {}
            for f in self.labels:
                s = self._sums[f]
                mse_true = ratio(s.sse_true, s.n_true, i) if self._has_truth else None
                out[axis][f] = {
                    "mse_meas": ratio(s.sse_meas, s.n_meas, i),
                    "rmse_true": None if mse_true is None else math.sqrt(mse_true),
                    "nis_mean": ratio(s.nis, s.n_nis, i),
                    "lambda_mean": ratio(s.lam, s.n_lam, i),
                    "lambda_max": float(s.lam_max[i]) if np.isfinite(s.lam_max[i]) else None,
                }
        return out


def model_summary(model: Any) -> dict[str, Any]:
    """``{"name", "q", "r", "model_error"}`` (zupt: also ``qa``, ``qb``); model_error lists
    only the fields that differ from the true model (e.g. ``{"phi": 0.9}``)."""
    error = model.error
    default = type(error)()
    changed = {
        f.name: getattr(error, f.name)
        for f in dataclasses.fields(error)
        if getattr(error, f.name) != getattr(default, f.name)
    }

    def plain(v: Any) -> Any:  # per-axis values as JSON lists
        return list(v) if isinstance(v, tuple) else v

    out = {"name": model.name, "q": plain(model.q), "r": plain(model.r), "model_error": changed}
    if model.name == "zupt":  # the noise densities the zupt filter used
        from imu_tui.estimation.zupt import noise_densities

        out["qa"], out["qb"] = noise_densities(model)
    return out


def build_summary(
    file: str,
    metrics: Metrics,
    model: Any,
    warnings: list[str],
    stillness: Any = None,
) -> dict[str, Any]:
    """The ``--json`` summary, with exactly the keys of the outside contract.

    ``stillness`` (zupt: the pipeline's ``StillnessDetector``) adds, inside
    ``"model"`` only, ``still_fraction`` (fraction of the samples marked still,
    0..1) and ``still_periods`` (count); the contract's keys stay as they are.
    """
    model_out = model_summary(model)
    if stillness is not None and model.name == "zupt":
        model_out["still_fraction"] = float(stillness.fraction)
        model_out["still_periods"] = int(stillness.periods)
    return {
        "file": file,
        "samples": metrics.samples,
        "duration_s": metrics.duration_s,
        "rate_hz": metrics.rate_hz,
        "model": model_out,
        "results": metrics.results(),
        "warnings": list(warnings),
    }


def _fmt(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}"


def _header_lines(summary: dict[str, Any], notes: list[str]) -> list[str]:
    m = summary["model"]
    err = ",".join(f"{k}={v:g}" for k, v in m["model_error"].items()) or "none"
    rate = summary["rate_hz"]
    lines = [
        f"file: {summary['file']}",
        f"samples: {summary['samples']}  duration: {summary['duration_s']:.3f} s  "
        f"rate: {_fmt(rate)} Hz",
        # zupt's process noise is qa, qb (its own note line), not the velocity model's q
        f"model: {m['name']}"
        + ("" if m["name"] == "zupt" else f"  q={_per_axis(m['q'])} (m/s^2)^2")
        + f"  r={_per_axis(m['r'])} (m/s)^2  model error: {err}",
    ]
    return lines + notes


def _per_axis(value: float | list[float]) -> str:
    """``1e-4``, or one value per axis ``1e-4,0.01,0.001``."""
    if isinstance(value, list | tuple):
        return ",".join(f"{v:g}" for v in value)
    return f"{value:g}"


def _rows(summary: dict[str, Any]) -> list[list[str]]:
    rows = []
    for axis, per_filter in summary["results"].items():
        for f, r in per_filter.items():
            rows.append([axis, f] + [_fmt(r[k]) for k in METRIC_KEYS])
    return rows


COLUMN_TITLES = ("axis", "filter", "mse_meas m²/s²", "rmse_true m/s", "nis_mean") + (
    "λ mean",
    "λ max",
)


def render_plain(summary: dict[str, Any], notes: list[str] | None = None) -> str:
    """The summary as plain aligned text (for pipes and files)."""
    rows = [list(COLUMN_TITLES)] + _rows(summary)
    widths = [max(len(r[i]) for r in rows) for i in range(len(COLUMN_TITLES))]
    lines = _header_lines(summary, notes or [])
    for j, r in enumerate(rows):
        cells = [
            c.ljust(w) if i < 2 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    for w in summary["warnings"]:
        lines.append(f"warning: {w}")
    return "\n".join(lines) + "\n"


def print_summary(
    summary: dict[str, Any], stream: IO[str] | None = None, notes: list[str] | None = None
) -> None:
    """Print the summary: a rich table on a terminal, plain text otherwise."""
    stream = stream or sys.stdout
    if not stream.isatty():
        stream.write(render_plain(summary, notes))
        stream.flush()
        return
    from rich.console import Console
    from rich.table import Table

    console = Console(file=stream)
    for line in _header_lines(summary, notes or []):
        console.print(line, highlight=False, markup=False)
    table = Table()
    for i, title in enumerate(COLUMN_TITLES):
        table.add_column(title, justify="left" if i < 2 else "right")
    for r in _rows(summary):
        table.add_row(*r)
    console.print(table)
    for w in summary["warnings"]:
        console.print(f"warning: {w}", style="yellow", highlight=False, markup=False)


class Decimator:
    """Keeps the rows of a stream whose index is a multiple of ``stride``, for plots.

    When more than ``2 × points`` rows are kept, the stride doubles (and the rows off
    the new grid are dropped), so memory is bounded whatever the stream length.
    """

    def __init__(self, points: int = 1000) -> None:
        self.points = points
        self.stride = 1
        self._seen = 0
        self._idx = np.empty(0, dtype=np.int64)
        self._rows: np.ndarray | None = None

    def add(self, values: np.ndarray) -> None:
        """values: (n, k) rows of the stream."""
        n = values.shape[0]
        index = np.arange(self._seen, self._seen + n)
        keep = index % self.stride == 0
        self._seen += n
        self._idx = np.concatenate([self._idx, index[keep]])
        rows = values[keep]
        self._rows = rows if self._rows is None else np.vstack([self._rows, rows])
        while self._idx.size > 2 * self.points:
            self.stride *= 2
            on_grid = self._idx % self.stride == 0
            self._idx, self._rows = self._idx[on_grid], self._rows[on_grid]

    def array(self) -> np.ndarray:
        """(m, k) the kept rows (m ≤ 2 × points)."""
        return self._rows if self._rows is not None else np.empty((0, 0))


class PlotData:
    """Decimated t, v_meas, each filter's v and λ per axis, for ``--plot``."""

    def __init__(self, axes: tuple[str, ...], labels: tuple[str, ...], points: int = 1000):
        self.axes, self.labels = axes, labels
        self._dec = Decimator(points)

    def update(self, est: EstimateChunk) -> None:
        if len(est) == 0:
            return
        cols = [est.t_s[:, None], est.v_meas]
        for f in self.labels:
            cols += [np.asarray(est.filters[f].x), np.asarray(est.filters[f].lam)]
        self._dec.add(np.hstack(cols))

    def render(self, width: int = 100, height: int = 18, color: bool = False) -> str:
        """Velocity (measured vs each filter) and λk (log scale) per axis, as text.

        ``color`` keeps plotext's ANSI colours (for a terminal); without it the
        plots are plain characters.
        """
        import plotext as plt  # lazily: only --plot pays for it

        data = self._dec.array()
        if data.size == 0:
            return "(nothing to plot)\n"
        k = len(self.axes)
        t = data[:, 0].tolist()
        parts = []

        def figure(title: str, ylabel: str, series: list[tuple[str, np.ndarray]], log: bool):
            plt.clear_figure()
            plt.plot_size(width, height)
            if not color:
                plt.theme("clear")
            plt.title(title)
            plt.xlabel("t (s)")
            plt.ylabel(ylabel)
            if log:
                plt.yscale("log")
            for label, y in series:
                plt.plot(t, y.tolist(), label=label)
            parts.append(plt.build())

        for i, axis in enumerate(self.axes):
            vel = [("measured", data[:, 1 + i])]
            lam = []
            for j, f in enumerate(self.labels):
                base = 1 + k + 2 * k * j
                vel.append((f, data[:, base + i]))
                lam.append((f, data[:, base + k + i]))
            figure(f"velocity {axis}", "m/s", vel, log=False)
            figure(f"fading factor λ {axis}", "λ (log)", lam, log=True)
        plt.clear_figure()
        text = "\n".join(parts) + "\n"
        return text if color else _ANSI.sub("", text)
