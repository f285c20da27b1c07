"""What the message row shows: the most important current problem, by cause.

Every problem has a *cause* (who may clear it) and a *level*; the row shows the
highest level, the newest of that level, and a problem goes away when its cause
clears (the link streams again, the next capture starts, a connect succeeds),
never because a newer note was printed. Notes (``note``) are not problems: they
show only while no problem is current, and the newest replaces the last. Every
problem and note, with its wall-clock time, goes to a bounded history (the log
screen, ``l``). Plain Python; no textual here.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

#: levels, most important first
ERROR, WARNING, HINT = 3, 2, 1
LEVEL_NAMES = {ERROR: "error", WARNING: "warning", HINT: "hint", 0: "note"}
HISTORY = 500  # entries kept in the log


@dataclass(frozen=True)
class Entry:
    """One line of the log: ``when`` wall-clock seconds (time.time()), level, cause, text."""

    when: float
    level: int
    cause: str
    text: str


class Problems:
    """Current problems by cause, the current note, and the history.

    Args:
        clock: wall clock, s (``time.time``; tests pass a fixed one).
    """

    def __init__(self, clock: Callable[[], float] = time.time):
        self._clock = clock
        self._current: dict[str, Entry] = {}
        self._note: Entry | None = None
        self.history: deque[Entry] = deque(maxlen=HISTORY)

    def set(self, cause: str, text: str, level: int = ERROR) -> None:
        """Make ``text`` the current problem of ``cause`` ("" clears it); logged
        once per new text."""
        if not text:
            self.clear(cause)
            return
        old = self._current.get(cause)
        if old is not None and old.text == text and old.level == level:
            return
        entry = Entry(self._clock(), level, cause, text)
        self._current[cause] = entry
        if self._note is not None and self._note.cause == cause:  # superseded
            self._note = None
        self.history.append(entry)

    def clear(self, *causes: str) -> None:
        """Forget the problems of these causes (their cause went away)."""
        for cause in causes:
            self._current.pop(cause, None)
            if self._note is not None and self._note.cause == cause:
                self._note = None

    def note(self, text: str, cause: str = "note") -> None:
        """A passing note (shown while no problem is current; "" clears the note
        if it is this cause's)."""
        if not text:
            if self._note is not None and self._note.cause == cause:
                self._note = None
            return
        if self._note is not None and self._note.text == text:
            return
        self._note = Entry(self._clock(), 0, cause, text)
        self.history.append(self._note)

    def has(self, cause: str) -> bool:
        return cause in self._current

    @property
    def top(self) -> Entry | None:
        """The most important current problem (highest level, then newest), or None."""
        if not self._current:
            return None
        return max(self._current.values(), key=lambda e: (e.level, e.when))

    @property
    def count(self) -> int:
        """How many problems are current."""
        return len(self._current)

    def row(self) -> tuple[str, int]:
        """(text, level) for the message row: the top problem (``⚠``; ``+N`` more
        current), else the note, else ""; level 0 for a note."""
        top = self.top
        if top is None:
            return (self._note.text, 0) if self._note is not None else ("", 0)
        more = f" (+{self.count - 1}, l: log)" if self.count > 1 else ""
        mark = "⚠ " if top.level >= WARNING else "» "
        return mark + top.text + more, top.level

    def current(self) -> list[str]:
        """The current problems' texts, most important first."""
        order = sorted(self._current.values(), key=lambda e: (e.level, e.when), reverse=True)
        return [e.text for e in order]

    def lines(self) -> list[str]:
        """The history, oldest first: ``HH:MM:SS level  text``."""
        out = []
        for e in self.history:
            stamp = time.strftime("%H:%M:%S", time.localtime(e.when))
            out.append(f"{stamp} {LEVEL_NAMES.get(e.level, '?'):7} {e.text}")
        return out
