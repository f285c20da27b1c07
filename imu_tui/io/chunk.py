"""The block of rows every reader yields (:class:`TableChunk`), joining blocks,
and what the readers share (:class:`ChunkReader`)."""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from imu_tui.io.profiles import STANDARD_GRAVITY, SensorProfile
from imu_tui.io.sidecar import gap_note, load_sidecar

PLAUSIBLE_G = (0.5, 2.0)  # median |a| of the first rows outside this (g): warn of the profile


@dataclass
class TableChunk:
    """About ``chunk_rows`` consecutive rows of a table, in SI units.

    Attributes:
        t_s: (n,) time, s.
        accel_mps2: (n, 3) specific force, m/s^2 (NaN for an axis the file lacks).
        gyro_radps: (n, 3) angular rate, rad/s (all NaN without gyro columns).
        accel_raw: (n, 3) raw counts as float when the acceleration is read from
            ``a?_raw`` columns (or with ``extras=True``), else None.
        gyro_raw: (n, 3) raw gyro counts likewise, or None.
        seq: (n,) the ``seq`` column with ``extras=True``, else None.
        vel_true_mps: (n, 3) true velocity, m/s, or None without truth columns.
        accel_true_mps2: (n, 3) true specific force, m/s^2, or None.
        first_line: 1-based file line of row 0 (the header is line 1).
        lines: (n,) 1-based file line of every row.
        temp: (n,) the temperature column as written (NaN where empty), only when
            the reader was asked for it (``temperature=True``) and the file has one;
            else None.
    """

    t_s: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    accel_raw: np.ndarray | None
    gyro_raw: np.ndarray | None
    seq: np.ndarray | None
    vel_true_mps: np.ndarray | None
    accel_true_mps2: np.ndarray | None
    first_line: int
    lines: np.ndarray = field(repr=False)
    temp: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def concat_chunks(chunks: list[TableChunk]) -> TableChunk:
    """Consecutive chunks (at least one) as one; an optional field is None when
    the first chunk's is."""
    names = ("t_s", "accel_mps2", "gyro_radps", "lines")
    out = {k: np.concatenate([getattr(c, k) for c in chunks]) for k in names}
    for k in ("accel_raw", "gyro_raw", "seq", "vel_true_mps", "accel_true_mps2", "temp"):
        parts = [getattr(c, k) for c in chunks]
        out[k] = None if parts[0] is None else np.concatenate(parts)
    return TableChunk(first_line=chunks[0].first_line, **out)


def check_reader_args(rate_hz: float | None, chunk_rows: int) -> None:
    """ValueError unless ``rate_hz`` (Hz) is None or finite > 0 and ``chunk_rows`` >= 1."""
    if rate_hz is not None and not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")


class ChunkReader:
    """A file read in chunks: the state both readers share (subclasses iterate).

    Attributes:
        path: the file read (for a pipe, its spool: ``imu_tui.io.spool``); messages
            name ``name`` when given, else ``path``.
        meta: the sidecar dict (``FILE.meta.json``), or {}.
        rate_hz: the given rate, Hz (used only without a time column).
        chunk_rows: about this many rows per chunk.
        warnings: messages about the file.
        rows: data rows read so far (after a full iteration: all).
        bytes_total: size of the file on disk; ``bytes_read``: position in it.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        rate_hz: float | None,
        chunk_rows: int,
        name: str | None = None,
    ):
        self.path = Path(path)
        self._where = name or str(path)  # messages name this (a pipe's spool: "<stdin>")
        check_reader_args(rate_hz, chunk_rows)
        self.rate_hz = rate_hz
        self.chunk_rows = int(chunk_rows)
        self.warnings: list[str] = []
        self.rows = 0
        self.meta: dict[str, Any] = load_sidecar(self.path, self.warnings)
        note = gap_note(self.meta, self._where)  # gaps the recorder marked (reconnects)
        if note:
            self.warnings.append(note)
        self.bytes_total = self.path.stat().st_size if self.path.is_file() else 0
        self.bytes_read = 0
        self.sensor: SensorProfile | None = None
        self.time_rules: Any = None  # the reader's imu_tui.io.timeline.TimeRules

    @property
    def time_stats(self) -> dict[str, Any]:
        """What the time rules did in the last pass (``imu_tui.io.timeline``):
        ``repeats``, ``gaps``, ``longest_gap_s``, ``median_dt_s``, ``bursty_rate_hz``."""
        return dict(self.time_rules.stats)

    def _check_si(self, a: np.ndarray, line_no: int) -> None:
        """Warn when plain numbers (n, 3) read as m/s^2 are not about 1 g: values in
        g, or columns in another order (t, gyro, acc) than the layout assumed."""
        a = a[np.isfinite(a).all(axis=1)]
        if not a.size:
            return
        with np.errstate(over="ignore"):  # |a| of 1e200 cells: inf, no warning
            med = float(np.median(np.linalg.norm(a, axis=1))) / STANDARD_GRAVITY
        if not PLAUSIBLE_G[0] <= med <= PLAUSIBLE_G[1]:
            self.warnings.append(
                f"{self._where}:{line_no}: median |a| = {med * STANDARD_GRAVITY:.3g} m/s^2 "
                f"({med:.3g} g), not about 1 g: --units accel=g if the values are in g; "
                "--columns t=..,ax=..,... if the columns are in another order (a , ; or tab "
                "separated file); --sensor PROFILE if they are counts"
            )

    def _check_range(self, accel_raw: np.ndarray, gyro_raw: np.ndarray, line_no: int) -> None:
        """Warn when the first chunk's counts (n, 3) do not fit the sensor profile:
        beyond its registers, or a median |a| far from 1 g (a wrong range or shift)."""
        prof = self.sensor
        if prof is None:
            return
        if prof.raw_is_float:
            self._check_si(prof.accel_to_si(accel_raw), line_no)
            return
        note = prof.out_of_range(accel_raw, gyro_raw)
        if note:
            self.warnings.append(
                f"{self._where}:{line_no}: {note} of profile {prof.name}: wrong --sensor or range?"
            )
        a = prof.accel_to_si(accel_raw)
        a = a[np.isfinite(a).all(axis=1)]
        if a.size:
            with np.errstate(over="ignore"):  # |a| of 1e200 cells: inf, no warning
                med = float(np.median(np.linalg.norm(a, axis=1))) / STANDARD_GRAVITY
            if not PLAUSIBLE_G[0] <= med <= PLAUSIBLE_G[1]:
                shift = (
                    " (lsm303 reads counts already shifted to 12 bits)"
                    if prof.name.startswith("lsm303")
                    else ""
                )
                self.warnings.append(
                    f"{self._where}:{line_no}: median |a| = {med:.3g} g with profile {prof.name} "
                    f"(about 1 g expected): wrong --sensor, range or shift?{shift}"
                )

    def __iter__(self) -> Iterator[TableChunk]:
        raise NotImplementedError

    def read_all(self) -> TableChunk:
        """Every row as one chunk (for small files and tests)."""
        return concat_chunks(list(self))

    def _rate_times(self, n: int) -> np.ndarray:
        """(n,) times, s, of the next ``n`` rows from the rate: t_k = k / rate_hz."""
        assert self.rate_hz is not None
        return np.arange(self.rows, self.rows + n) / self.rate_hz
