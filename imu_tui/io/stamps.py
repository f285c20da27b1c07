"""Receive-time stamps for serial lines: strictly increasing, never ahead of the clock.

A read returns a burst of lines that arrived at some time up to the clock
reading ``now``. ``ReceiveClock.stamp(n, now)`` gives them stamps spread evenly
back from ``now`` (at most twice the recent line interval apart, so a burst
after a silence is not spread over the silence), each at least ``min_step``
after the one before and none later than ``now``. When the clock has not
advanced far enough for all ``n`` (a flood faster than ``min_step`` per line,
or a clock reading that went backwards), only as many as fit get a stamp; the
caller holds the rest until a later reading. So a pause of the reading process
(SIGSTOP) or a flood can compress stamps but never push them past the clock,
and the interval estimate stays within ``[min_step, MAX_INTERVAL_S]``.
"""

from __future__ import annotations

import math

import numpy as np

MIN_STEP_S = 1e-5  # smallest step between two stamps, s (distinct at the CSV's µs)
MAX_INTERVAL_S = 1.0  # the line-interval estimate never exceeds this, s
_SMOOTH = 0.1  # weight of a new interval in the running estimate


class ReceiveClock:
    """Stamps for lines received by a clock reading (s since the start).

    Attributes:
        last: the last stamp issued, s (0.0 before the first).
        interval: the recent interval between lines, s (None before the first
            burst), always in ``[min_step, MAX_INTERVAL_S]``.
        min_step: the smallest step between two stamps, s.
    """

    def __init__(self, min_step: float = MIN_STEP_S) -> None:
        if not (math.isfinite(min_step) and min_step > 0):
            raise ValueError(f"min_step must be a finite number > 0 s, got {min_step}")
        self.min_step = min_step
        self.last = 0.0
        self.interval: float | None = None

    def stamp(self, n: int, now: float) -> np.ndarray:
        """Stamps for up to ``n`` lines received by ``now`` (s since the start).

        Returns m ≤ n stamps, strictly increasing by at least ``min_step``, the
        first more than ``min_step`` after the previous call's last, the last
        equal to ``now`` (m > 0), none past ``now``. m < n when the clock has
        not advanced ``n · min_step`` since the last stamp: the other lines wait
        for a later reading.
        """
        room = now - self.last
        if n <= 0 or not room >= self.min_step:
            return np.zeros(0)
        fit = min(n, int(room / self.min_step))
        dt = room / fit  # the widest even spread back to the last stamp
        if self.interval is not None and fit > 1:
            dt = min(dt, 2.0 * self.interval)  # after a silence: not spread over the gap
        dt = max(dt, self.min_step)
        seen = min(max(room / n, self.min_step), MAX_INTERVAL_S)
        if self.interval is None:
            self.interval = seen
        else:
            seen = min(seen, 2.0 * self.interval) if n > 1 else seen
            self.interval = (1.0 - _SMOOTH) * self.interval + _SMOOTH * seen
        out = now - dt * np.arange(fit - 1, -1, -1, dtype=float)
        self.last = now
        return out
