"""Calibration captures fed from the live stream (pure numpy; no textual).

:class:`StaticCapture` collects N seconds of accelerometer and gyro samples for
the bias-only fit (``kind="accel"``) or the gyro bias (``kind="gyro"``).
:class:`SixPositionCapture` drives the six-position wizard: it names the next
face to put up, waits until the board is still with one not-yet-captured face
up, captures ``capture_s`` seconds of it (with the gyro, for its bias), and
moves on until all six are in. Samples are m/s^2 and rad/s before any
calibration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imu_tui.io.profiles import STANDARD_GRAVITY

POSES = ("+z", "-z", "+x", "-x", "+y", "-y")  # face up, in the order the wizard asks
STEP_S = 0.05  # the wizard decides at most every 50 ms of data
# still: every axis's standard deviation below this, m/s^2 (sensor noise at 1.6 kHz
# on a MinIMU-9 class part is ~0.04 m/s^2; a hand on the board gives far more)
STILL_STD_MPS2 = 0.08


def _gyro_rows(gyro_radps: np.ndarray | None, n: int) -> np.ndarray:
    """The gyro rows (n, 3) rad/s, NaN when the batch has none."""
    if gyro_radps is None:
        return np.full((n, 3), np.nan)
    return np.asarray(gyro_radps, dtype=np.float64)


def _gyro_or_none(parts: list[np.ndarray]) -> np.ndarray | None:
    """Stacked gyro rows (n, 3), or None when no row has all three rates."""
    g = np.concatenate(parts) if parts else np.zeros((0, 3))
    ok = np.isfinite(g).all(axis=1)
    return g[ok] if ok.any() else None


class StaticCapture:
    """Collect ``duration_s`` seconds of samples (board at rest).

    Args:
        duration_s: capture length, s (> 0).
        kind: ``"accel"`` (the bias-only calibration, with the gyro's bias when there
            is a gyro) or ``"gyro"`` (the gyro bias alone, kept with the calibration
            in use).
    """

    def __init__(self, duration_s: float, kind: str = "accel"):
        if not duration_s > 0:
            raise ValueError(f"duration_s must be > 0 s, got {duration_s}")
        if kind not in ("accel", "gyro"):
            raise ValueError(f"kind must be 'accel' or 'gyro', got {kind!r}")
        self.duration_s = float(duration_s)
        self.kind = kind
        self._t0: float | None = None
        self._t_last = 0.0
        self._parts: list[np.ndarray] = []
        self._gyro: list[np.ndarray] = []

    def feed(
        self, t_s: np.ndarray, accel_mps2: np.ndarray, gyro_radps: np.ndarray | None = None
    ) -> None:
        """Add n samples: t_s (n,) s, accel_mps2 (n, 3) m/s^2, gyro_radps (n, 3) rad/s
        or None (rows past the end are dropped)."""
        t_s = np.asarray(t_s, dtype=np.float64)
        if t_s.shape[0] == 0 or self.done:
            return
        if self._t0 is None:
            self._t0 = float(t_s[0])
        keep = t_s - self._t0 < self.duration_s
        self._parts.append(np.asarray(accel_mps2, dtype=np.float64)[keep])
        self._gyro.append(_gyro_rows(gyro_radps, len(t_s))[keep])
        self._t_last = float(t_s[-1])

    @property
    def progress(self) -> float:
        """0..1 of the capture done."""
        if self._t0 is None:
            return 0.0
        return min(1.0, (self._t_last - self._t0) / self.duration_s)

    @property
    def done(self) -> bool:
        return self.progress >= 1.0

    @property
    def samples(self) -> np.ndarray:
        """(n, 3) captured samples, m/s^2."""
        return np.concatenate(self._parts) if self._parts else np.zeros((0, 3))

    @property
    def gyro_samples(self) -> np.ndarray | None:
        """(m, 3) captured gyro rows with all three rates, rad/s; None without a gyro."""
        return _gyro_or_none(self._gyro)


@dataclass
class PoseCapture:
    """One captured pose: the face up, its samples (n, 3) m/s^2 and gyro rows (n, 3)
    rad/s (NaN without a gyro)."""

    pose: str
    samples: np.ndarray
    gyro: np.ndarray | None = None

    @property
    def mean(self) -> np.ndarray:
        return self.samples.mean(axis=0)


@dataclass
class SixPositionCapture:
    """State machine of the six-position wizard.

    Stillness: over the last ``still_window_s`` every axis has a standard
    deviation below ``still_std_mps2`` (the vector, not only |a|). The face up
    is the axis whose mean has the largest magnitude, with its sign, accepted
    when that component exceeds ``0.8 g``.

    Attributes:
        gravity: m/s^2.
        still_window_s: window of the stillness test, s.
        still_std_mps2: per-axis standard-deviation threshold, m/s^2.
        settle_s: how long the board must be still before the capture starts, s.
        capture_s: capture length per pose, s.
    """

    gravity: float = STANDARD_GRAVITY
    still_window_s: float = 0.5
    still_std_mps2: float = STILL_STD_MPS2
    settle_s: float = 0.5
    capture_s: float = 2.0
    captured: dict[str, PoseCapture] = field(default_factory=dict)
    state: str = "waiting"  # waiting | settling | capturing | done
    current: str | None = None  # face up now (if still and recognised)
    magnitude: float = 0.0  # live |a|, m/s^2
    still: bool = False
    _t: list[np.ndarray] = field(default_factory=list)
    _a: list[np.ndarray] = field(default_factory=list)
    _still_since: float | None = None
    _capture: list[np.ndarray] = field(default_factory=list)
    _capture_gyro: list[np.ndarray] = field(default_factory=list)
    _capture_t0: float = 0.0
    _t_last: float = 0.0
    _capturing: str = ""

    @property
    def next_pose(self) -> str | None:
        """The face the wizard asks for next (None when all six are in)."""
        for p in POSES:
            if p not in self.captured:
                return p
        return None

    @property
    def progress(self) -> float:
        """0..1 of the current pose's capture."""
        if self.state != "capturing":
            return 1.0 if self.state == "done" else 0.0
        return min(1.0, (self._t_last - self._capture_t0) / self.capture_s)

    def feed(
        self, t_s: np.ndarray, accel_mps2: np.ndarray, gyro_radps: np.ndarray | None = None
    ) -> None:
        """Add n samples: t_s (n,) s, accel_mps2 (n, 3) m/s^2, gyro_radps (n, 3) rad/s or
        None (any batch size: long batches are taken in steps of ``STEP_S`` so the result
        does not depend on it)."""
        t_s = np.asarray(t_s, dtype=np.float64)
        a = np.asarray(accel_mps2, dtype=np.float64)
        if t_s.shape[0] == 0:
            return
        g = _gyro_rows(gyro_radps, len(t_s))
        cuts = np.flatnonzero(np.diff(np.floor((t_s - t_s[0]) / STEP_S))) + 1
        parts = zip(np.split(t_s, cuts), np.split(a, cuts), np.split(g, cuts), strict=True)
        for tp, ap, gp in parts:
            self._step(tp, ap, gp)

    def _step(self, t_s: np.ndarray, a: np.ndarray, g: np.ndarray) -> None:
        if self.state == "done":
            return
        self._t.append(t_s)
        self._a.append(a)
        t_all = np.concatenate(self._t)
        a_all = np.concatenate(self._a)
        keep = t_all >= t_all[-1] - self.still_window_s
        self._t, self._a = [t_all[keep]], [a_all[keep]]
        win = a_all[keep]
        self._t_last = float(t_s[-1])
        self.magnitude = float(np.linalg.norm(win[-1]))
        span = float(t_all[keep][-1] - t_all[keep][0])
        self.still = span >= 0.8 * self.still_window_s and bool(
            np.all(win.std(axis=0) < self.still_std_mps2)
        )
        mean = win.mean(axis=0)
        j = int(np.argmax(np.abs(mean)))
        face = ("+" if mean[j] > 0 else "-") + "xyz"[j]
        self.current = face if abs(mean[j]) > 0.8 * self.gravity else None

        if self.state == "capturing":
            if not self.still or self.current != self._capturing:
                self.state, self._capture = "waiting", []  # moved: start this pose again
                self._capture_gyro = []
            else:
                self._capture.append(a)
                self._capture_gyro.append(g)
                if self._t_last - self._capture_t0 >= self.capture_s:
                    self.captured[self._capturing] = PoseCapture(
                        self._capturing,
                        np.concatenate(self._capture),
                        np.concatenate(self._capture_gyro),
                    )
                    self.state = "done" if self.next_pose is None else "waiting"
                    self._still_since = None
            return
        if self.still and self.current is not None and self.current not in self.captured:
            if self._still_since is None:
                self._still_since = float(t_s[0])
                self.state = "settling"
            if self._t_last - self._still_since >= self.settle_s:
                self.state = "capturing"
                self._capturing = self.current
                self._capture_t0 = self._t_last
                self._capture = []
                self._capture_gyro = []
        else:
            self._still_since = None
            self.state = "waiting"

    def pose_samples(self) -> list[np.ndarray]:
        """The six captures in POSES order, each (n_i, 3) m/s^2."""
        return [self.captured[p].samples for p in POSES if p in self.captured]

    def gyro_samples(self) -> np.ndarray | None:
        """The gyro rows of every captured pose (m, 3) rad/s; None without a gyro."""
        return _gyro_or_none([c.gyro for c in self.captured.values() if c.gyro is not None])
