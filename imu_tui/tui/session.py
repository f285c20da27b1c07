"""The reader thread: source -> pipeline -> recording -> one message per batch.

:class:`Feeder` runs in a plain thread. Each loop it asks the source for the
samples of the last ~50 ms, runs them through the :class:`Engine`, appends them
to the open recording (if any), and posts one ``DataBatch`` to the app. Status
(counters, device messages, raw lines) is display-only and posted at most every
``status_period_s``. Data is never dropped or merged; a source error becomes a
``SourceProblem`` line for the status area and the thread ends cleanly.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from imu_tui.errors import DataError
from imu_tui.tui.engine import Engine
from imu_tui.tui.messages import DataBatch, SourceProblem, SourceStatus
from imu_tui.tui.recorder import Recorder


class Feeder:
    """Reads one source in a thread and posts its batches.

    Args:
        source: the Source (``imu_tui.tui.sources``).
        engine: the pipeline adapter.
        post: thread-safe ``post_message`` of the app.
        recorder: where recordings go (shared with the UI).
        period_s: how long each read waits for samples, s.
        status_period_s: minimum interval between status messages, s.
    """

    def __init__(
        self,
        source: Any,
        engine: Engine,
        post: Callable[[Any], Any],
        recorder: Recorder | None = None,
        period_s: float = 0.05,
        status_period_s: float = 0.25,
    ):
        self.source = source
        self.engine = engine
        self.post = post
        self.recorder = recorder
        self.period_s = period_s
        self.status_period_s = status_period_s
        self.samples_posted = 0
        self.batches_posted = 0
        self._stop = threading.Event()
        self._messages: list[str] = []
        self._raw: deque[str] = deque(maxlen=8)
        self._thread = threading.Thread(target=self._run, name="imu-tui-reader", daemon=True)
        self._last_error: str | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Ask the thread to end and wait for it (it stops the source)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        try:
            self.source.start()
        except (OSError, DataError, ValueError, ImportError) as exc:
            self.post(SourceProblem(_one_line(exc), fatal=True))
            self._post_status(force=True)
            return
        last_status = 0.0
        try:
            while not self._stop.is_set():
                try:
                    batch = self.source.read_batch(timeout=self.period_s)
                except (OSError, DataError) as exc:  # a source that gives up
                    self.post(SourceProblem(_one_line(exc), fatal=True))
                    break
                self._messages.extend(getattr(batch, "messages", []) or [])
                self._raw.extend(getattr(batch, "raw_lines", []) or [])
                n = int(batch.t_s.shape[0])
                if n:
                    self._handle(batch)
                now = time.monotonic()
                if now - last_status >= self.status_period_s:
                    last_status = now
                    self._post_status()
                state = getattr(self.source.stats, "state", "")
                if state in ("finished", "error", "closed"):
                    break
        finally:
            try:
                self.source.stop()
            except OSError:
                pass
            self._post_status(force=True)

    def _handle(self, batch: Any) -> None:
        try:
            est, gen = self.engine.process(batch)
        except (ValueError, FloatingPointError, DataError) as exc:
            self.post(SourceProblem(f"pipeline: {_one_line(exc)}"))
            est, gen = None, self.engine.generation
        except Exception as exc:  # a bug below must not stop the data (recording, counts)
            self.post(SourceProblem(f"pipeline failed: {type(exc).__name__}: {_one_line(exc)}"))
            est, gen = None, self.engine.generation
        if self.recorder is not None:
            err = self.recorder.write(batch)
            if err:
                self.post(SourceProblem(err))
        self.samples_posted += int(batch.t_s.shape[0])
        self.batches_posted += 1
        self.post(DataBatch(batch, est, gen))

    def _post_status(self, force: bool = False) -> None:
        stats = self.source.stats
        err = getattr(stats, "last_error", None)
        if err and err != self._last_error:
            self._last_error = err
            self.post(SourceProblem(_one_line(err), fatal=getattr(stats, "state", "") == "error"))
        rec = self.recorder.status() if self.recorder is not None else None
        self.post(SourceStatus(stats, self._messages, list(self._raw), rec))
        self._messages = []


def _one_line(exc: object) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]
