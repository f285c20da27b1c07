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
    """total += column sums of values (n, k), count += non-NaN rows per column.

    Each column is summed along contiguous memory (numpy's pairwise summation:
    error O(log n · ε), the same on every machine and thread count), not with
    BLAS (``ones @ values`` woke OpenBLAS worker threads that spun on the other
    core, and its blocking depends on the CPU)."""
    nan = np.isnan(values)
    if nan.any():
        count += values.shape[0] - nan.sum(axis=0)
        values = np.where(nan, 0.0, values)
    else:
        count += values.shape[0]
    total += np.add.reduce(np.ascontiguousarray(values.T), axis=1)


def _column_max(values: np.ndarray) -> np.ndarray:
    """NaN-ignoring max of each column of values (n, k); -inf for an all-NaN column."""
    return np.array([np.nanmax(c) if not np.isnan(c).all() else -np.inf for c in values.T])


class _NavSums:
    """Running figures of one strapdown filter: start and end position, path length,
    and, against truth, the speed (|v| horizontal) and vertical-velocity errors."""

    def __init__(self) -> None:
        self.start: np.ndarray | None = None
        self.last: np.ndarray | None = None
        self.path = 0.0
        self.sse_speed = self.sse_vz = 0.0
        self.n_true = 0

    def update(self, p: np.ndarray, v: np.ndarray, v_true: np.ndarray | None) -> None:
        ok = np.isfinite(p).all(axis=1)
        if not ok.any():
            return
        pk = p[ok]
        if self.start is None:
            self.start = pk[0].copy()
        prev = pk[0] if self.last is None else self.last
        steps = np.diff(np.vstack([prev[None], pk]), axis=0)
        self.path += float(np.sum(np.sqrt(np.sum(steps * steps, axis=1))))  # Σ |Δp|
        self.last = pk[-1].copy()
        if v_true is not None:
            vt, vk = v_true[ok], v[ok]
            good = np.isfinite(vt).all(axis=1)
            speed = np.hypot(vk[good, 0], vk[good, 1]) - np.hypot(vt[good, 0], vt[good, 1])
            self.sse_speed += float(np.sum(speed * speed))
            self.sse_vz += float(np.sum((vk[good, 2] - vt[good, 2]) ** 2))
            self.n_true += int(np.count_nonzero(good))

    def result(self) -> dict[str, Any]:
        if self.start is None or self.last is None:
            return {"end_position_m": None, "path_length_m": None, "loop_closure_m": None}
        out: dict[str, Any] = {
            "end_position_m": [float(v) for v in self.last - self.start],
            "path_length_m": self.path,
            "loop_closure_m": float(np.linalg.norm(self.last - self.start)),
        }
        if self.n_true:
            out["speed_rmse_true"] = math.sqrt(self.sse_speed / self.n_true)
            out["vz_rmse_true"] = math.sqrt(self.sse_vz / self.n_true)
        return out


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
        self._nav: dict[str, _NavSums] = {}  # the strapdown model's per-filter figures
        self.diverged: dict[str, float] = {}  # filter -> first time its x was ±inf or NaN, s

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
            if f not in self.diverged:
                bad = ~np.isfinite(x).all(axis=1) & np.isfinite(est.v_meas).all(axis=1)
                if bad.any():  # (rows with no estimate at all, e.g. before alignment, skipped)
                    self.diverged[f] = float(est.t_s[int(np.argmax(bad))])
            _add(s.sse_meas, s.n_meas, (x - est.v_meas) ** 2)
            if est.v_true is not None:
                _add(s.sse_true, s.n_true, (x - est.v_true) ** 2)
            _add(s.nis, s.n_nis, np.asarray(out.nis, dtype=float))
            lam = np.asarray(out.lam, dtype=float)
            _add(s.lam, s.n_lam, lam)
            s.lam_max = np.fmax(s.lam_max, _column_max(lam))
            if hasattr(out, "p"):  # strapdown: position, path, heading-free errors
                self._nav.setdefault(f, _NavSums()).update(out.p, x, est.v_true)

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

    def nav_results(self) -> dict[str, dict[str, Any]]:
        """Strapdown model: ``{filter: {end_position_m: [x, y, z] (from the start),
        path_length_m, loop_closure_m (|end − start|), speed_rmse_true, vz_rmse_true}}``
        (the last two with truth columns only)."""
        return {f: self._nav[f].result() for f in self.labels if f in self._nav}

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

    ``stillness`` (zupt and ins: the stop or stance detector) adds, inside
    ``"model"`` only, ``still_fraction`` (fraction of the samples marked still,
    0..1) and ``still_periods`` (count); ins adds ``model.ins.<filter>``
    (``Metrics.nav_results``); the contract's keys stay as they are.
    """
    model_out = model_summary(model)
    if stillness is not None and model.name in ("zupt", "ins"):
        model_out["still_fraction"] = float(stillness.fraction)
        model_out["still_periods"] = int(stillness.periods)
    if model.name == "ins":
        model_out["ins"] = metrics.nav_results()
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
        + ("" if m["name"] in ("zupt", "ins") else f"  q={_per_axis(m['q'])} (m/s^2)^2")
        + f"  r={_per_axis(m['r'])} (m/s)^2  model error: {err}",
    ]
    return lines + notes


def _nav_lines(summary: dict[str, Any]) -> list[str]:
    """Strapdown: end position, loop closure and path length per filter (and the
    heading-free errors against truth)."""
    lines = []
    for f, r in summary["model"].get("ins", {}).items():
        if r.get("path_length_m") is None:
            lines.append(f"{f}: no navigation (never aligned)")
            continue
        end = ", ".join(f"{v:.3f}" for v in r["end_position_m"])
        path = r["path_length_m"]
        share = f" ({100 * r['loop_closure_m'] / path:.2f} % of the path)" if path > 0 else ""
        line = (
            f"{f}: end ({end}) m from the start; loop closure {r['loop_closure_m']:.3f} m"
            f"{share}; path {path:.2f} m"
        )
        if "speed_rmse_true" in r:
            line += (
                f"; vs truth: speed rmse {r['speed_rmse_true']:.4g} m/s, "
                f"vz rmse {r['vz_rmse_true']:.4g} m/s"
            )
        lines.append(line)
    return lines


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
    lines += _nav_lines(summary)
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
    for line in _nav_lines(summary):
        console.print(line, highlight=False, markup=False)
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
