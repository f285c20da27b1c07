"""Raw tab: a line to send to the board (miniterm-like) with its line ending, and
the last lines received, the sent ones among them (``→ text``)."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import Input, Label, Select, Static

#: line endings of the send line -> the bytes appended
LINE_ENDINGS = {"LF": b"\n", "CRLF": b"\r\n", "CR": b"\r", "none": b""}
RAW_SHOWN = 6  # raw lines shown in the tab
DIALOG_SHOWN = 6  # sent lines and board messages shown in the tab


def encode_line(text: str, ending: str) -> bytes:
    """The bytes sent for one line: UTF-8 ``text`` then the ending (``LINE_ENDINGS``)."""
    return text.encode("utf-8") + LINE_ENDINGS[ending]


class RawPanel(VerticalScroll):
    """Send line, line-ending choice, raw lines."""

    def compose(self) -> ComposeResult:
        with Horizontal(classes="row"):
            yield Label("send", classes="key")
            yield Input(placeholder="text, enter sends", id="send-line", compact=True)
        with Horizontal(classes="row"):
            yield Label("end", classes="key")
            yield Select(
                [(k, k) for k in LINE_ENDINGS],
                value="LF",
                id="line-ending",
                compact=True,
                allow_blank=False,
            )
        yield Static("", id="dialog")
        yield Static("(no lines yet)", id="raw-tab-lines")

    @property
    def ending(self) -> str:
        return str(self.query_one("#line-ending", Select).value)

    def show_dialog(self, lines: list[str], width: int = 60) -> None:
        """What was sent (``→``) and the board's text lines (``←``: banners,
        answers; the data lines go by too fast to read one), newest at the bottom."""
        text = "\n".join(line[:width] for line in lines[-DIALOG_SHOWN:])
        self.query_one("#dialog", Static).update(Text(text, no_wrap=True), layout=False)

    def show_raw(self, lines: list[str], width: int = 60) -> None:
        """The last lines, newest at the bottom, each cut at ``width`` characters."""
        text = "\n".join(line[:width] for line in lines[-RAW_SHOWN:]) or "(no lines yet)"
        self.query_one("#raw-tab-lines", Static).update(Text(text, no_wrap=True), layout=False)
