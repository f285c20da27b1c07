"""The record key: the contract's recording CSV + sidecar, written through
:class:`imu_tui.io.recording.RecordingWriter`.

Thread-safe: the reader thread calls :meth:`Recorder.write` with every batch,
the UI starts and stops. A write error (disk full, folder removed) closes the
file (what was written stays on disk) and comes back as a one-line message.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np


class Recorder:
    """Owns at most one open recording.

    ``t_s`` in the file counts from its first row (0 s); ``seq`` is the source's
    line counter as received (gaps show lines that were not samples).

    Args:
        folder: where new recordings go (created when needed), default ``recordings``.
    """

    def __init__(self, folder: str | Path = "recordings"):
        self.folder = Path(folder)
        self._lock = threading.Lock()
        self._writer: Any = None
        self.path: Path | None = None
        self.rows = 0
        # applied to accel_mps2 (and, its gyro block, to gyro_radps) before writing, when set
        self.calibration: Any = None

    @property
    def active(self) -> bool:
        return self._writer is not None

    def start(self, meta: dict, name: str | None = None) -> Path:
        """Open ``folder/imu-YYYYmmdd-HHMMSS.csv`` (+ ``.meta.json``); OSError if it cannot.

        Never over an existing recording or sidecar: the file is created exclusively,
        and a taken name gets ``-1``, ``-2``... instead.
        """
        from imu_tui.io.recording import RecordingWriter, sidecar_path

        with self._lock:
            if self._writer is not None:
                return self.path  # type: ignore[return-value]
            self.folder.mkdir(parents=True, exist_ok=True)
            stem = name or time.strftime("imu-%Y%m%d-%H%M%S", time.gmtime())
            meta = dict(meta)
            if self.calibration is not None:
                meta["calibration"] = self.calibration.to_dict()
            for k in itertools.count():
                path = self.folder / (f"{stem}.csv" if k == 0 else f"{stem}-{k}.csv")
                if os.path.lexists(sidecar_path(path)):
                    continue
                try:
                    self._writer = RecordingWriter(path, meta, exclusive=True)
                except FileExistsError:
                    continue
                break
            self.path, self.rows = path, 0
            self._t0: float | None = None
            return path

    def write(self, batch: Any) -> str | None:
        """Append a batch; returns an error line if the file had to be closed."""
        with self._lock:
            if self._writer is None:
                return None
            accel = np.asarray(batch.accel_mps2)
            t = np.asarray(batch.t_s, dtype=np.float64)
            if t.shape[0] == 0:
                return None
            if self._t0 is None:  # t_s: seconds since the start of this recording
                self._t0 = float(t[0])
            gyro = batch.gyro_radps
            if self.calibration is not None:
                accel = self.calibration.apply(accel)
                gyro = self.calibration.apply_gyro(gyro)  # unchanged without a gyro block
            try:
                breaks = list(getattr(batch, "breaks", None) or [])  # rows after a reconnect
                self._writer.write(t - self._t0, batch.seq, batch.accel_raw, batch.gyro_raw,
                                   accel, gyro, breaks=breaks)  # fmt: skip
            except (OSError, ValueError) as exc:
                self._close_locked()
                return f"recording stopped: {exc} ({self.rows} rows kept in {self.path})"
            self.rows += int(np.asarray(batch.t_s).shape[0])
            return None

    def stop(self) -> tuple[Path | None, int]:
        """Close the file; returns (path, rows)."""
        with self._lock:
            self._close_locked()
            return self.path, self.rows

    def _close_locked(self) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
            except OSError:
                pass
            self._writer = None

    def status(self) -> tuple[str, int] | None:
        """(path, rows) while recording, else None."""
        with self._lock:
            return (str(self.path), self.rows) if self._writer is not None else None
