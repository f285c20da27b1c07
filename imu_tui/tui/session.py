"""The reader thread: source -> pipeline -> recording -> one message per batch.

:class:`Feeder` runs in a plain thread. It reads the source continuously and,
every ``period_s`` (100 ms), joins what arrived into one batch (rows in
order), runs it through the :class:`Engine`, appends it to the open recording
(if any), and posts one ``DataBatch`` to the app: about ten messages a second
at any sample rate, never one per sample, and no sample is ever dropped.
Status (counters, device messages, raw lines) is display-only and posted at
most every ``status_period_s`` (it coalesces). A source error becomes a
``SourceProblem`` line for the status area and the thread ends cleanly.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from imu_tui.errors import DataError
from imu_tui.tui.engine import Engine
from imu_tui.tui.messages import DataBatch, Seeked, SourceProblem, SourceStatus
from imu_tui.tui.recorder import Recorder

RAW_KEPT = 16  # raw lines kept for the status (received and sent)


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
        period_s: float = 0.1,
        status_period_s: float = 0.5,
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
        self._raw: deque[str] = deque(maxlen=RAW_KEPT)
        self._raw_lock = threading.Lock()  # the UI thread adds the lines it sends
        self._thread = threading.Thread(target=self._run, name="imu-tui-reader", daemon=True)
        self._seeks: deque[float] = deque()  # replay seeks back, for the reader thread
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

    def send(self, data: bytes, shown: str) -> int:
        """Write ``data`` to the source (the UI thread; OSError if it takes no input
        or is not connected) and show ``→ shown`` among the raw lines."""
        write = getattr(self.source, "write", None)
        if write is None:
            raise OSError("this source takes no input (a replay)")
        n = int(write(data) or 0)
        with self._raw_lock:
            self._raw.append(f"→ {shown}")
        return n

    def seek_back(self, seconds: float) -> None:
        """Move a replay back ``seconds`` (> 0): the reader thread drops what it holds,
        restarts the filters and posts ``Seeked`` before the rows from there."""
        self._seeks.append(float(seconds))

    def _do_seeks(self) -> bool:
        """The seeks asked for since the last read; True if the filters restarted."""
        restarted = False
        while self._seeks:
            if self.source.seek(-self._seeks.popleft()):
                restarted = True
        if restarted:
            self.engine.configure(self.engine.settings)  # state from zero, at the new row
            self.post(Seeked(float(getattr(self.source, "position_s", 0.0))))
        return restarted

    def _run(self) -> None:
        try:
            self.source.start()
        except (OSError, DataError, ValueError, ImportError) as exc:
            self.post(SourceProblem(_one_line(exc), fatal=True))
            self._post_status(force=True)
            return
        last_status = 0.0
        pending: list[Any] = []
        last_post = time.monotonic()
        try:
            while not self._stop.is_set():
                if self._seeks and self._do_seeks():
                    pending = []  # rows of before the seek: the new filters must not see them
                wait = max(0.005, self.period_s - (time.monotonic() - last_post))
                try:
                    batch = self.source.read_batch(timeout=wait)
                except (OSError, DataError) as exc:  # a source that gives up
                    self.post(SourceProblem(_one_line(exc), fatal=True))
                    break
                self._messages.extend(getattr(batch, "messages", []) or [])
                with self._raw_lock:
                    self._raw.extend(getattr(batch, "raw_lines", []) or [])
                if int(batch.t_s.shape[0]):
                    pending.append(batch)
                now = time.monotonic()
                state = getattr(self.source.stats, "state", "")
                ending = state in ("finished", "error", "closed")
                # one message per period (~100 ms) however the source delivers
                if pending and (now - last_post >= self.period_s or ending):
                    self._handle(merge_batches(pending))
                    pending = []
                    last_post = now
                if state == "finished" and hasattr(self.source, "seek"):
                    ending = False  # a replay at its end can still be sought back
                if now - last_status >= self.status_period_s:
                    last_status = now
                    self._post_status()
                if ending:
                    break
            if pending:
                self._handle(merge_batches(pending))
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
            self.post(SourceProblem(f"pipeline: {_one_line(exc)}", cause="pipeline"))
            est, gen = None, self.engine.generation
        except Exception as exc:  # a bug below must not stop the data (recording, counts)
            msg = f"pipeline failed: {type(exc).__name__}: {_one_line(exc)}"
            self.post(SourceProblem(msg, cause="pipeline"))
            est, gen = None, self.engine.generation
        if self.recorder is not None:
            err = self.recorder.write(batch)
            if err:
                self.post(SourceProblem(err, cause="record"))
        self.samples_posted += int(batch.t_s.shape[0])
        self.batches_posted += 1
        self.post(DataBatch(batch, est, gen))

    def _post_status(self, force: bool = False) -> None:
        stats = self.source.stats
        err = getattr(stats, "last_error", None)
        if err and err != self._last_error:
            self._last_error = err
            state = getattr(stats, "state", "")
            fatal = state == "error"
            # a parse error while streaming, an open error or a loss otherwise
            cause = "source" if fatal else "parse" if state == "streaming" else "link"
            self.post(SourceProblem(_one_line(err), fatal=fatal, cause=cause))
        rec = self.recorder.status() if self.recorder is not None else None
        with self._raw_lock:
            raw = list(self._raw)
        self.post(SourceStatus(stats, self._messages, raw, rec))
        self._messages = []


def merge_batches(batches: list[Any]) -> Any:
    """One batch of several (rows in order); a single batch comes back as is."""
    if len(batches) == 1:
        return batches[0]
    from imu_tui.tui.sources import _ARRAY_FIELDS, Batch

    cols = {f: np.concatenate([np.asarray(getattr(b, f)) for b in batches]) for f in _ARRAY_FIELDS}
    return Batch(**cols)


def _one_line(exc: object) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]
