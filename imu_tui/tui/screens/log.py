"""Log screen: every problem and note of this session, full text, oldest first."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static


class LogScreen(ModalScreen[None]):
    """A modal page of the message history; escape, q or l closes it.

    Args:
        lines: the history (``Problems.lines()``), oldest first.
        current: the current problems, most important first (shown on top).
    """

    AUTO_FOCUS = "#log-box"  # the arrow and page keys scroll it
    BINDINGS = [Binding("escape,q,l", "dismiss", "close", show=True)]

    def __init__(self, lines: list[str], current: list[str]):
        super().__init__()
        self._lines, self._current = lines, current

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="log-box"):
            now = "\n".join(f"⚠ {c}" for c in self._current) or "no current problem"
            yield Static(Text("now:\n" + now), id="log-current")
            yield Static(Text("\n".join(self._lines) or "(nothing logged yet)"), id="log-lines")

    def on_mount(self) -> None:
        self.query_one("#log-box", VerticalScroll).scroll_end(animate=False)
