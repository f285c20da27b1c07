"""Messages from the reader thread to the UI.

The reader thread posts one :class:`DataBatch` per batch read from the source
(about every 100 ms, however many samples it holds), never one per sample; data
messages are never dropped or merged. :class:`SourceStatus` is display-only and
is posted at most a few times a second (it may coalesce). :class:`SourceProblem`
carries a user-facing one-line error (a port that cannot be opened, a bad
replay file) to the status area.
"""

from __future__ import annotations

from typing import Any

from textual.message import Message

from imu_tui.tui.engine import Estimates


class DataBatch(Message):
    """One batch of samples and the pipeline's estimates for it.

    Attributes:
        batch: the source's batch (SampleBatch-like: ``t_s`` (n,), ``accel_mps2``
            (n, 3) before calibration, ``accel_raw`` (n, 3), ...).
        estimates: the pipeline output for these n samples.
        generation: the engine configuration these estimates belong to (the UI
            ignores estimates of an older configuration after a filter change).
    """

    def __init__(self, batch: Any, estimates: Estimates | None, generation: int) -> None:
        super().__init__()
        self.batch = batch
        self.estimates = estimates
        self.generation = generation


class SourceStatus(Message):
    """Display-only status of the source (coalesces; a few per second).

    Attributes:
        stats: SourceStats-like (state, retry_in_s, lines, samples, parse_errors,
            device_messages, bytes, line_rate_hz, last_error).
        messages: device messages (banners, "Failed to ...") since the last status.
        raw_lines: the last few raw lines as received.
        recording: (path, rows) of the open recording, or None.
    """

    def __init__(
        self,
        stats: Any,
        messages: list[str],
        raw_lines: list[str],
        recording: tuple[str, int] | None,
    ) -> None:
        super().__init__()
        self.stats = stats
        self.messages = messages
        self.raw_lines = raw_lines
        self.recording = recording


class SourceProblem(Message):
    """A one-line error for the message row; ``fatal`` means the source stopped.

    ``cause`` says what clears it (``imu_tui.tui.problems``): ``"link"`` (an open
    error or a loss: the link streaming again), ``"source"`` (the source stopped:
    the next connect), ``"parse"`` (unreadable lines: none for a while),
    ``"pipeline"`` (the next good batch or settings change),
    ``"record"`` (the next recording).
    """

    def __init__(self, text: str, fatal: bool = False, cause: str = "source") -> None:
        super().__init__()
        self.text = text
        self.fatal = fatal
        self.cause = cause


class Seeked(Message):
    """A replay moved back (the reader thread restarted the filters there; the
    batches after this message are of the new position)."""

    def __init__(self, position_s: float) -> None:
        super().__init__()
        self.position_s = position_s
