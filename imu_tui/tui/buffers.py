"""Bounded ring buffers for the live plots, and decimation to the plot width.

The TUI keeps the last ``capacity`` samples of every plotted series in a
:class:`RingTable` (fixed memory however long it runs) and, on each redraw,
reduces the visible window to about two points per terminal column with
:func:`decimate` (per-column min and max, so a spike of one sample still
shows). Plain numpy; no textual here.
"""

from __future__ import annotations

import numpy as np

DEFAULT_CAPACITY = 1 << 17  # rows; 131 s at 1000 Hz, enough for the 120 s window


class RingTable:
    """The last ``capacity`` rows of a time column and named float columns.

    Storage is a linear array of ``2 * capacity`` rows; when it fills, the
    newest ``capacity`` rows are copied to the front (amortised O(1) per row),
    so the visible rows are always one contiguous view, no copy on read.

    Args:
        columns: names of the value columns (e.g. ``"v_meas_x"``, ``"v_kf_x"``).
        capacity: rows kept (older rows are dropped).
    """

    def __init__(self, columns: list[str] | tuple[str, ...], capacity: int = DEFAULT_CAPACITY):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.columns: tuple[str, ...] = tuple(columns)
        self._index = {name: i for i, name in enumerate(self.columns)}
        self._t = np.empty(2 * self.capacity, dtype=np.float64)
        self._v = np.full((2 * self.capacity, len(self.columns)), np.nan, dtype=np.float32)
        self._end = 0  # rows used in the linear storage
        self._start = 0  # first visible row
        self.total = 0  # rows ever appended (for "samples shown")

    def __len__(self) -> int:
        return self._end - self._start

    def resize(self, capacity: int) -> None:
        """Keep up to ``capacity`` rows from now on (the newest rows stay)."""
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        keep = min(len(self), int(capacity))
        t, v = self._t[self._end - keep : self._end], self._v[self._end - keep : self._end]
        new_t = np.empty(2 * int(capacity), dtype=np.float64)
        new_v = np.full((2 * int(capacity), len(self.columns)), np.nan, dtype=np.float32)
        new_t[:keep], new_v[:keep] = t, v
        self._t, self._v, self.capacity = new_t, new_v, int(capacity)
        self._start, self._end = 0, keep

    @property
    def nbytes(self) -> int:
        """Memory held by the storage, bytes (2 × capacity rows)."""
        return int(self._t.nbytes + self._v.nbytes)

    def clear(self) -> None:
        """Forget every row (``total`` is kept)."""
        self._start = self._end = 0

    def append(self, t_s: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """Append n rows.

        Args:
            t_s: (n,) times, seconds, increasing.
            values: column name -> (n,) array; missing columns get NaN, unknown
                names are ignored.
        """
        t_s = np.asarray(t_s, dtype=np.float64).reshape(-1)
        n = t_s.shape[0]
        if n == 0:
            return
        self.total += n
        if n >= self.capacity:  # only the newest rows can fit
            cut = n - self.capacity
            t_s = t_s[cut:]
            values = {k: np.asarray(v)[cut:] for k, v in values.items()}
            n = self.capacity
            self._start = self._end = 0
        if self._end + n > 2 * self.capacity:
            lo = max(self._start, self._end - (self.capacity - n))
            keep = self._end - lo
            self._t[:keep] = self._t[lo : self._end]
            self._v[:keep] = self._v[lo : self._end]
            self._start, self._end = 0, keep
        a, b = self._end, self._end + n
        self._t[a:b] = t_s
        self._v[a:b] = np.nan
        for name, col in values.items():
            j = self._index.get(name)
            if j is not None:
                self._v[a:b, j] = np.asarray(col, dtype=np.float32).reshape(-1)
        self._end = b
        if self._end - self._start > self.capacity:
            self._start = self._end - self.capacity

    @property
    def t(self) -> np.ndarray:
        """(len,) times of the visible rows, seconds (a view)."""
        return self._t[self._start : self._end]

    def column(self, name: str) -> np.ndarray:
        """(len,) values of one column (a view); KeyError for an unknown name."""
        return self._v[self._start : self._end, self._index[name]]

    def window(self, seconds: float) -> slice:
        """Slice (into ``t`` / ``column``) of the rows in the last ``seconds``."""
        t = self.t
        if t.shape[0] == 0:
            return slice(0, 0)
        lo = int(np.searchsorted(t, t[-1] - seconds, side="left"))
        return slice(lo, t.shape[0])


def decimate(t: np.ndarray, y: np.ndarray, n_columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a series to at most ``2 * n_columns`` points: min and max per column.

    The rows are split into ``n_columns`` equal groups by index; each group
    gives its minimum and its maximum (in the order they occur), at the times
    where they occur. NaN rows are ignored (a group of only NaN gives nothing).
    Series no longer than ``2 * n_columns`` come back unchanged (minus NaN).

    Args:
        t: (n,) times, seconds.
        y: (n,) values.
        n_columns: plot width in terminal columns (>= 1).

    Returns:
        (t_out, y_out), each (m,) with m <= 2 * n_columns, float64.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y)  # float32 columns stay float32 until the points are picked
    if y.dtype.kind != "f":
        y = y.astype(np.float64)
    ok = np.isfinite(y)
    if not ok.all():
        t, y = t[ok], y[ok]
    n = t.shape[0]
    n_columns = max(1, int(n_columns))
    if n <= 2 * n_columns:
        return t, y.astype(np.float64)
    edges = np.linspace(0, n, n_columns + 1).astype(np.int64)
    starts = edges[:-1]
    lengths = np.diff(edges)
    keep = lengths > 0
    starts, lengths = starts[keep], lengths[keep]
    i_min, i_max = _first_arg_min_max(y, starts, lengths)
    idx = np.unique(np.concatenate([i_min, i_max]))  # sorted
    return t[idx], y[idx].astype(np.float64)


def _first_arg_min_max(
    y: np.ndarray, starts: np.ndarray, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first minimum and of the first maximum of each group of rows
    [starts[i], starts[i] + lengths[i]) (the groups are contiguous and differ in
    length by one at most): the groups as the rows of one (groups, longest) array,
    the short ones padded with +inf for the minimum and -inf for the maximum, so
    argmin / argmax along the rows (which return the first) are vectorised."""
    width = int(lengths.max())
    cols = np.arange(width)
    pos = starts[:, None] + cols[None, :]
    pad = cols[None, :] >= lengths[:, None]
    block = y[np.minimum(pos, y.shape[0] - 1)]
    lo = np.where(pad, np.inf, block).argmin(axis=1)
    hi = np.where(pad, -np.inf, block).argmax(axis=1)
    return starts + lo, starts + hi


def decimate_path(xy: np.ndarray, n_points: int) -> np.ndarray:
    """Reduce a path (n, 2) to at most ``n_points`` of its finite rows, evenly spaced
    by index, the first and the newest always kept (a path has no min and max per
    column: every point matters as much as its neighbours).

    Args:
        xy: (n, 2) points, e.g. x–y positions in metres; rows with a NaN are dropped.
        n_points: most points returned (>= 2).

    Returns:
        (m, 2) float64, m <= n_points, in the input's order.
    """
    xy = np.asarray(xy, dtype=np.float64)
    xy = xy[np.isfinite(xy).all(axis=1)]
    n_points = max(2, int(n_points))
    n = xy.shape[0]
    if n <= n_points:
        return xy
    idx = np.unique(np.linspace(0, n - 1, n_points).round().astype(np.int64))
    return xy[idx]
