"""``imu-tui --record FILE --port URL [--baud N] [--sensor P] [--duration S]``.

Headless capture for bench work over SSH: a ``SerialSource`` feeds a
``RecordingWriter`` (the recording CSV of interfaces.md plus FILE.meta.json).

- Live one-line status on stderr (unless ``-q``): samples, seconds, line rate,
  errors, link state, and advice when the device is silent. On a terminal it
  rewrites one line; otherwise it prints a line every 5 s.
- Stops cleanly at ``--duration``, on Ctrl-C (SIGINT), SIGTERM or SIGHUP (SSH gone):
  what was received is written, the file closed, the sidecar completed.
- Crash-safe: rows reach the writer every 50 ms and are flushed and fsynced
  within 0.4 s more, so a row is on disk at most 0.45 s after it arrived:
  ``kill -9`` loses at most the last half second and leaves a file the
  table reader accepts (a cut last line is dropped with a warning).
- A lost link is not the end: the source reconnects; ``seq`` keeps counting.
- Never overwrites by accident: an existing FILE or FILE.meta.json is refused
  unless ``--force``; the file is opened only at the first data line (the sensor
  profile then known), so a start that fails (port missing, device silent) leaves
  an existing file untouched; while recording it is held under an exclusive
  ``flock``, so a second ``--record`` of it fails at once ("in use").
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.serial_source import SampleBatch, SerialSource, SourceStats

BATCH_S = 0.05  # rows are handed to the writer every 50 ms ...
FLUSH_S = 0.4  # ... which flushes + fsyncs them within 0.4 s: on disk <= 0.45 s after arrival
STATUS_TTY_S = 0.25  # status refresh on a terminal, s
STATUS_LOG_S = 5.0  # status line period when stderr is not a terminal, s


def _status(path: Path, stats: SourceStats, samples: int, elapsed: float) -> str:
    parts = [
        f"recording {path}: {samples} samples",
        f"{elapsed:.1f} s",
        f"{stats.line_rate_hz:.0f} lines/s",
        f"{stats.parse_errors} bad lines",
        stats.state,
    ]
    if stats.dropped:
        parts.append(f"{stats.dropped} dropped")
    if stats.state == "lost":
        parts.append(f"retry in {stats.retry_in_s or 0:.1f} s: {stats.last_error}")
    elif stats.warning:
        parts.append(stats.warning)
    return ", ".join(parts)


def check_recording_target(path: Path, force: bool) -> None:
    """Refuse, before the port opens: a target ``outfile.check_target`` refuses (no
    folder, a directory, a device, a FIFO), one another recording holds, and without
    ``force`` an existing recording or sidecar."""
    from imu_tui.io import outfile
    from imu_tui.io.recording import IN_USE, in_use, sidecar_path

    for p in (path, sidecar_path(path)):
        outfile.check_target(p, force=True)  # (an existing one: refused below, after in_use)
    if in_use(path):
        raise DataError.at(str(path), None, IN_USE)
    if not force:
        for p in (path, sidecar_path(path)):
            if os.path.lexists(p):
                raise DataError.at(str(p), None, "exists; --force overwrites it")


class Recorder:
    """Source -> writer loop of ``--record`` (usable without the command line).

    Args:
        path: recording CSV to write. src: an unstarted SerialSource.
        duration_s: stop after this long (s since the port opened), None: until stopped.
        quiet: no status on stderr.
        force: overwrite an existing file; else one that appeared since the start
            (created by another process) is refused with a DataError.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        src: SerialSource,
        duration_s: float | None = None,
        quiet: bool = False,
        force: bool = False,
    ) -> None:
        from imu_tui.io.recording import RecordingWriter

        self._writer_cls = RecordingWriter
        self.path = Path(path)
        self.src = src
        self.duration_s = duration_s
        self.quiet = quiet
        self.force = force
        self.writer = None
        self.samples = 0
        self.stopping = False
        self._tty = sys.stderr.isatty()
        self._status_len = 0

    def _ensure_writer(self, sensor: str | None) -> None:
        if self.writer is None:
            meta = {
                "sensor": sensor,
                "port": self.src.url,
                "baud": self.src.baud,
                "line_format": self.src.stats.fmt,
                "calibration": None,
                "recorded_by": "imu-tui --record",
            }
            try:
                self.writer = self._writer_cls(
                    self.path, meta, flush_interval_s=FLUSH_S, exclusive=not self.force
                )
            except FileExistsError:  # created by another process since the start
                from imu_tui.io.recording import IN_USE, in_use

                what = (
                    IN_USE
                    if in_use(self.path)
                    else "exists (created since the start); --force overwrites it"
                )
                raise DataError.at(str(self.path), None, what) from None

    def _write(self, batch: SampleBatch) -> None:
        for m in batch.messages:
            self._print(f"device: {m}")
        if not len(batch):
            return
        if self.writer is None and bool(np.all(np.isnan(batch.accel_raw))):
            self._print(
                f"note: the {self.src.stats.fmt} lines carry no accelerometer values: "
                "the acceleration columns are nan (gyro only)"
            )
        self._ensure_writer(batch.sensor)
        self.writer.write(
            batch.t_s,
            batch.seq,
            batch.accel_raw,
            batch.gyro_raw,
            batch.accel_mps2,
            batch.gyro_radps,
            breaks=batch.breaks,  # rows after a reconnect: the sidecar marks the gap
        )
        self.samples += len(batch)

    def _print(self, text: str, status: bool = False) -> None:
        if self.quiet:
            return
        if self._tty:
            pad = max(0, self._status_len - len(text))
            end = "" if status else "\n"
            sys.stderr.write("\r" + text + " " * pad + end)
            self._status_len = len(text) if status else 0
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def run(self) -> int:
        """Record until the duration or a stop; returns the number of samples written."""
        self.src.start()  # DataError with advice when the port will not open
        t0 = self.src.t0
        next_status = time.monotonic() + (STATUS_TTY_S if self._tty else STATUS_LOG_S)
        failed = True
        try:
            while not self.stopping:
                now = time.monotonic()
                if self.duration_s is not None and now - t0 >= self.duration_s:
                    break
                wait = BATCH_S
                if self.duration_s is not None:
                    wait = max(0.0, min(wait, t0 + self.duration_s - now))
                time.sleep(wait)  # collect a batch: fewer, larger writes
                self._write(self.src.read_batch(0.0))
                if now >= next_status:
                    line = _status(self.path, self.src.stats, self.samples, now - t0)
                    self._print(line, status=True)
                    next_status = now + (STATUS_TTY_S if self._tty else STATUS_LOG_S)
            failed = False
        except KeyboardInterrupt:
            failed = False
        finally:
            elapsed = time.monotonic() - t0
            self.src.stop()
            try:
                if not failed:  # (after a refused file, nothing more to write)
                    self._write(self.src.read_batch(0.0))  # what arrived before the stop
            finally:
                if self.writer is not None:
                    self.writer.close()
        st = self.src.stats
        if self.samples == 0:
            advice = st.warning or st.last_error or "no lines at all"
            raise DataError(
                f"{self.src.url}: no data lines in {elapsed:.1f} s ({st.lines} lines, "
                f"{st.parse_errors} unreadable, {st.device_messages} device messages): {advice}"
            )
        self._print(
            f"recorded {self.samples} samples in {elapsed:.1f} s to {self.path} "
            f"(+ .meta.json); sensor {self.writer.meta.get('sensor')}; {st.parse_errors} bad "
            f"lines, {st.dropped} dropped, {st.reconnects} reconnects"
        )
        return self.samples


def run(args: argparse.Namespace) -> int:
    """The ``--record`` mode: returns 0, or raises DataError (exit 1)."""
    path = Path(args.record)
    check_recording_target(path, args.force)
    try:
        src = SerialSource(args.port, baud=args.baud, sensor=args.sensor)
    except ValueError as exc:
        raise UsageError(f"--sensor/--baud: {exc}") from None
    rec = Recorder(path, src, duration_s=args.duration, quiet=args.quiet, force=args.force)

    def _stop(signum, frame):  # noqa: ARG001
        rec.stopping = True

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop)
    rec.run()
    return 0
