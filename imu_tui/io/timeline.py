"""The time rules every reader applies to its stamps, chunk by chunk.

A reader hands :class:`TimeRules` its chunks with non-decreasing times (s);
:meth:`TimeRules.run` yields the same rows with times the filters can use
(every Δt > 0) and counts what it changed in ``stats`` and ``warnings``:

- **repeated stamps** (a quantised clock, e.g. 2.5 ms ticks at 204.8 Hz): a run
  of k equal stamps t followed by the next distinct stamp t' is spread evenly,
  t + j (t' − t) / k for j = 0..k−1; a run at the very end of the file is placed
  one median Δt apart (when no two stamps differ at all, "time does not advance"
  is an error). The rows of a run at the end of a chunk wait for the next chunk
  (so chunks may shift by a few rows).
- **bursty stamps** (a host stamping lines as they arrive in bursts): over the
  first ``WINDOW_ROWS`` rows (at least 200), median Δt below half of
  duration / (N − 1), and the Δt above twice that mean (the host's reads) are
  more than 5 % of all and at least 20, and regular (median absolute deviation at
  most a quarter of their median; a few reconnect gaps are not). Then the times are
  t0 + k · duration / (N − 1) (the honest mean rate of those rows) with a
  warning; ``--rate`` sets it.
- **gaps** (lost lines, reconnects): Δt above ``GAP_FACTOR`` × the median
  positive Δt of the first ``WINDOW_ROWS`` rows and at least ``GAP_MIN_S`` (a
  host's scheduling hiccup of a few ms in host-clock stamps is no gap);
  counted, the longest named by its file line. The times are kept, so the
  filters predict across a gap (one step over the whole Δt).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import fields

import numpy as np

from imu_tui.errors import DataError
from imu_tui.io.chunk import TableChunk, concat_chunks

GAP_FACTOR = 5.0  # Δt above this many median Δt is a gap ...
GAP_MIN_S = 0.05  # ... when it is also at least this long, s (recordings mark the same)
#: sample rates an IMU recording plausibly has, Hz: outside, the time unit is likely wrong
PLAUSIBLE_RATE_HZ = (0.01, 1e5)
BURST_MEDIAN = 0.5  # bursty: median Δt below this fraction of the mean Δt ...
BURST_LONG = 0.05  # ... and more than this fraction of Δt above twice the mean
BURST_MIN_ROWS = 200  # fewer rows than this in the window: no burst test
BURST_MIN_LONG = 20  # ... at least this many long Δt (the host's reads) ...
BURST_REGULAR = 0.25  # ... whose median deviation is at most this fraction of their median
WINDOW_ROWS = 4096  # the first rows, where the burst test and the median Δt are taken


def slice_chunk(c: TableChunk, start: int, stop: int) -> TableChunk:
    """Rows ``start:stop`` of a chunk (array fields sliced, optional ones kept None)."""
    out = {}
    for f in fields(c):
        v = getattr(c, f.name)
        out[f.name] = v[start:stop] if isinstance(v, np.ndarray) else v
    out["first_line"] = int(c.lines[start]) if stop > start else c.first_line
    return TableChunk(**out)


def spread_repeats(t: np.ndarray, end_dt: float | None) -> tuple[np.ndarray, int, int]:
    """(times with repeats spread, rows moved, rows settled) for non-decreasing ``t`` (s).

    A last run of equal stamps (two or more) is settled only with ``end_dt`` (the
    Δt to place them apart, at the end of the file); else its rows are left out
    of the settled count (the caller holds them for the next chunk)."""
    n = t.shape[0]
    if n == 0:
        return t, 0, 0
    rises = np.diff(t) > 0
    if rises.all():  # no repeat (host-clock stamps): every run is one row
        return t, 0, n
    new = np.flatnonzero(rises) + 1  # first row of each run after the first
    starts = np.concatenate([[0], new])
    lengths = np.diff(np.concatenate([starts, [n]]))
    settled = n if end_dt is not None or lengths[-1] == 1 else int(starts[-1])
    if np.all(lengths == 1):
        return t, 0, settled
    out = t.copy()
    nxt = np.concatenate([t[starts[1:]], [np.nan]])
    moved = 0
    for s, k, t_next in zip(starts, lengths, nxt, strict=True):
        if k == 1:
            continue
        if np.isnan(t_next):
            if end_dt is None:
                break
            step = end_dt
        else:
            step = (t_next - t[s]) / k
        out[s : s + k] = t[s] + step * np.arange(k)
        moved += int(k) - 1
    return out, moved, settled


class TimeRules:
    """The rules of the module docstring over one pass of a reader's chunks.

    Attributes:
        stats: ``repeats`` (rows moved), ``gaps``, ``longest_gap_s``,
            ``longest_gap_line``, ``gaps_s`` (their Δt summed), ``span_s`` (last −
            first time), ``rate_hz`` (``rate_without_gaps``, None without gaps),
            ``median_dt_s``, ``bursty_rate_hz`` (None unless bursty) after the pass.
    """

    def __init__(self, where: str, warnings: list[str]):
        self.where = where
        self.warnings = warnings
        self.stats: dict[str, float | int | None] = {}

    def run(self, chunks: Iterator[TableChunk]) -> Iterator[TableChunk]:
        """The chunks with repeats spread, bursts re-timed and gaps counted."""
        st: dict[str, float | int | None] = {
            "repeats": 0,
            "gaps": 0,
            "longest_gap_s": 0.0,
            "longest_gap_line": None,
            "gaps_s": 0.0,
            "span_s": 0.0,
            "rate_hz": None,
            "median_dt_s": None,
            "bursty_rate_hz": None,
        }
        self.stats = st
        held: TableChunk | None = None
        rows = 0  # rows yielded so far
        t_first = 0.0
        t_last: float | None = None
        burst: tuple[float, float] | None = None  # (t0, dt) once bursty
        window, error = self._window(chunks)
        if window:
            t_window = np.concatenate([c.t_s for c in window])
            burst = self._burst_test(t_window)
            d = np.diff(t_window)
            st["median_dt_s"] = float(np.median(d[d > 0])) if np.any(d > 0) else None
        source = iter(window) if error is not None else itertools.chain(window, chunks)
        while True:
            try:
                chunk = next(source)
            except StopIteration:
                break
            except DataError as exc:  # the rows before a bad line still come first
                error = exc
                break
            c = chunk if held is None else concat_chunks([held, chunk])
            held = None
            if burst is not None:
                c.t_s = burst[0] + burst[1] * np.arange(rows, rows + len(c))
                settled = len(c)
            else:
                # the last yielded stamp leads, so a run across chunks spreads from it
                lead = np.empty(0) if t_last is None else np.array([t_last])
                t, moved, settled = spread_repeats(np.concatenate([lead, c.t_s]), None)
                settled = max(settled - lead.size, 0)
                st["repeats"] += moved  # type: ignore[operator]
                c.t_s = t[lead.size :]
                if settled < len(c):
                    held = slice_chunk(c, settled, len(c))
                    c = slice_chunk(c, 0, settled)
            if len(c):
                t_first = float(c.t_s[0]) if t_last is None else t_first
                t_last = self._gaps(c, t_last)
                rows += len(c)
                yield c
        if held is not None and not st["median_dt_s"]:
            # a last run of equal stamps and no step anywhere to spread it by (an
            # error the reader raised, if any, is the one reported)
            error = error or DataError.at(
                self.where,
                held.first_line,
                f"time does not advance: {len(held)} rows from here all have "
                f"t = {float(held.t_s[0]):.6g} s; give --rate HZ",
            )
            held = None
        if held is not None:
            dt = float(st["median_dt_s"] or 0.0)
            lead = np.empty(0) if t_last is None else np.array([t_last])
            t, moved, _ = spread_repeats(np.concatenate([lead, held.t_s]), dt)
            st["repeats"] += moved  # type: ignore[operator]
            held.t_s = t[lead.size :]
            t_first = float(held.t_s[0]) if t_last is None else t_first
            t_last = self._gaps(held, t_last)
            rows += len(held)
            yield held
        if error is not None:
            raise error
        if t_last is not None:
            st["span_s"] = t_last - t_first
        self._report(rows)

    @staticmethod
    def _window(chunks: Iterator[TableChunk]) -> tuple[list[TableChunk], DataError | None]:
        """The first chunks, up to ``WINDOW_ROWS`` rows (or all), and the DataError
        that ended them early, if any: the tests on them do not depend on the chunk size."""
        window: list[TableChunk] = []
        rows = 0
        try:
            while rows < WINDOW_ROWS:
                c = next(chunks, None)
                if c is None:
                    break
                window.append(c)
                rows += len(c)
        except DataError as exc:
            return window, exc
        return window, None

    def _burst_test(self, t: np.ndarray) -> tuple[float, float] | None:
        """(t0, mean Δt) when the window's stamps come in bursts, else None."""
        n = t.shape[0]
        if n < BURST_MIN_ROWS:
            return None
        d = np.diff(t)
        mean = float(t[-1] - t[0]) / (n - 1)
        if not mean > 0:
            return None
        long = d[d > 2 * mean]
        frequent = long.size >= max(BURST_MIN_LONG, BURST_LONG * d.size)
        spread = np.median(np.abs(long - np.median(long))) if long.size else np.inf
        regular = spread <= BURST_REGULAR * np.median(long) if long.size else False
        if np.median(d) < BURST_MEDIAN * mean and frequent and regular:
            self.stats["bursty_rate_hz"] = 1.0 / mean
            self.warnings.append(
                f"{self.where}: time stamps come in bursts (median Δt {np.median(d) * 1e3:.3g} ms "
                f"but duration / samples {mean * 1e3:.3g} ms: stamped by the host as lines "
                f"arrived?); read at the mean rate {1.0 / mean:.6g} Hz, t = t0 + k / rate "
                "(--rate HZ sets it)"
            )
            return float(t[0]), mean
        return None

    def _gaps(self, c: TableChunk, t_last: float | None) -> float:
        """Count the gaps of a settled chunk (after ``t_last``); its last time."""
        t = c.t_s
        d = np.diff(t) if t_last is None else np.diff(t, prepend=t_last)
        lines = c.lines[1:] if t_last is None else c.lines
        st = self.stats
        med = st["median_dt_s"]
        if med is not None and med > 0 and d.size:
            big = np.flatnonzero(d > max(GAP_FACTOR * med, GAP_MIN_S))
            if big.size:
                st["gaps"] += int(big.size)  # type: ignore[operator]
                st["gaps_s"] += float(d[big].sum())  # type: ignore[operator]
                j = int(big[np.argmax(d[big])])
                if d[j] > st["longest_gap_s"]:  # type: ignore[operator]
                    st["longest_gap_s"] = float(d[j])
                    st["longest_gap_line"] = int(lines[j])
        return float(t[-1])

    def _report(self, rows: int) -> None:
        st = self.stats
        med_dt = st["median_dt_s"]
        if med_dt and not PLAUSIBLE_RATE_HZ[0] <= 1.0 / float(med_dt) <= PLAUSIBLE_RATE_HZ[1]:
            self.warnings.append(
                f"{self.where}: the time column gives {1.0 / float(med_dt):.3g} Hz, outside "
                f"{PLAUSIBLE_RATE_HZ[0]:g}-{PLAUSIBLE_RATE_HZ[1]:g} Hz: a wrong time unit? "
                "(--units time=s|ms|us|ns, or --rate HZ)"
            )
        if st["repeats"]:
            share = 100.0 * st["repeats"] / max(rows, 1)  # type: ignore[operator]
            self.warnings.append(
                f"{self.where}: {st['repeats']} repeated time stamp(s) ({share:.2g} % of rows; "
                "a quantised clock?) spread evenly between their neighbouring distinct stamps"
            )
        if st["gaps"]:
            med = float(st["median_dt_s"] or 0.0)
            self.warnings.append(
                f"{self.where}:{st['longest_gap_line']}: {st['gaps']} gap(s) in time "
                f"(Δt > {GAP_FACTOR:g} × the median {med * 1e3:.3g} ms: lost lines or "
                f"reconnects), longest {float(st['longest_gap_s']):.6g} s ending here; "  # type: ignore[arg-type]
                "the filters predict across each in one step (--model ins: bridged as one interval)"
            )
            honest = rate_without_gaps(rows, st)
            span = float(st["span_s"])  # type: ignore[arg-type]
            if honest is not None and span > 0:
                st["rate_hz"] = honest
                self.warnings.append(
                    f"{self.where}: rate {honest:.6g} Hz without the gaps' "
                    f"{float(st['gaps_s']):.6g} s ({(rows - 1) / span:.4g} Hz over the whole "  # type: ignore[arg-type]
                    "span, gaps included)"
                )


def rate_without_gaps(rows: int, stats: dict) -> float | None:
    """The sample rate, Hz, of rows whose span includes gaps: each gap is one Δt
    that is no sample interval, so rate = (N − 1 − gaps) / (span − Σ gap Δt);
    None when nothing is left to measure."""
    intervals = rows - 1 - int(stats.get("gaps") or 0)
    time_s = float(stats.get("span_s") or 0.0) - float(stats.get("gaps_s") or 0.0)
    if intervals < 1 or not time_s > 0:
        return None
    return intervals / time_s


JUMP_FACTOR = 100.0  # a device stamp this many typical Δt away from the last is held
JUMP_MIN_S = 1.0  # ... and at least this far (s)


class DeviceClock:
    """A raw log's per-line device stamps (s), one line at a time, with one line of
    look-ahead where a stamp jumps (``RawLogReader``'s time rules):

    - a stamp equal to the last is kept (``TimeRules`` spreads repeats); one a
      little below the last (less than a jump) is rejected;
    - a stamp far ahead of the last (more than ``JUMP_FACTOR`` typical Δt and
      ``JUMP_MIN_S``) waits for the next line: if that one continues from the
      last, the far stamp was a garbled value (rejected); else it was a gap (kept);
    - a stamp far below the last waits likewise: if the next continues from the
      last it was garbled (rejected); if the next continues from it, the clock
      wrapped (``millis()`` overflow, a 16-bit counter): later stamps are shifted
      so the wrapped line comes one typical Δt after the last (``wraps`` counts);
      anything else rejects it.

    Items are the reader's rows; ``feed`` and ``finish`` return (accepted
    ``(t, item)`` pairs, rejected ``(item, reason)`` pairs).
    """

    def __init__(self, typical_dt_s: float):
        self.typ = typical_dt_s if typical_dt_s > 0 else 0.01
        self.jump = max(JUMP_FACTOR * self.typ, JUMP_MIN_S)
        self.last: float | None = None
        self.offset = 0.0
        self.wraps = 0
        self.pending: tuple[str, float, object] | None = None  # ("ahead"|"below", t, item)

    def feed(self, t_raw: float, item: object) -> tuple[list, list]:
        """One data line's stamp (s, as written × unit) and row."""
        ok: list = []
        bad: list = []
        t = t_raw + self.offset
        if self.pending is not None:
            kind, tp, pitem = self.pending
            self.pending = None
            last = self.last
            assert last is not None
            if kind == "ahead":
                if t > tp:  # a real gap: the held line is kept
                    ok.append((tp, pitem))
                    self.last = tp
                else:
                    bad.append((pitem, f"time value out of line ({tp:.6g} s after {last:.6g} s)"))
            else:
                if last <= t:
                    bad.append((pitem, f"time value out of line ({tp:.6g} s after {last:.6g} s)"))
                elif t > tp:  # the clock wrapped at the held line
                    shift = last + self.typ - tp
                    self.offset += shift
                    self.wraps += 1
                    ok.append((tp + shift, pitem))
                    self.last = tp + shift
                    t += shift
                else:
                    bad.append((pitem, f"time does not increase ({tp:.6g} s after {last:.6g} s)"))
        if self.last is None:
            self.last = t
            ok.append((t, item))
        elif t - self.last > self.jump:
            self.pending = ("ahead", t, item)
        elif self.last - t > self.jump:
            self.pending = ("below", t, item)
        elif t < self.last:
            bad.append((item, f"time does not increase ({t:.6g} s after {self.last:.6g} s)"))
        else:
            self.last = t
            ok.append((t, item))
        return ok, bad

    def finish(self) -> tuple[list, list]:
        """At the end of the file: a held stamp far ahead is kept (a gap), one far below is not."""
        held, self.pending = self.pending, None
        if held is None:
            return [], []
        kind, tp, item = held
        if kind == "ahead":
            self.last = tp
            return [(tp, item)], []
        return [], [(item, f"time does not increase ({tp:.6g} s at the end)")]
