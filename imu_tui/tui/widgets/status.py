"""Status bar: link state, rates, recording (line 1) and the message row (line 2).

Line 2 is the one message area: the most important current problem
(:class:`imu_tui.tui.problems.Problems`), else the latest note. Neither line
wraps: each is cut with ``…`` at the terminal width, so the message row is always
on screen (the full text and the history are in the log screen, ``l``).
"""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static

from imu_tui.tui.problems import WARNING


def link_text(stats: Any, label: str = "") -> str:
    """One line of a SourceStats-like value."""
    if stats is None:
        return "disconnected"
    state = getattr(stats, "state", "?")
    retry = getattr(stats, "retry_in_s", None)
    if state == "lost":
        state = f"lost — retrying in {retry:.1f} s" if retry is not None else "lost"
    elif state == "connecting" and retry is not None:  # refused or missing at start
        state = f"connecting — retrying in {retry:.1f} s (c: cancel)"
    parts = [state]
    rate = getattr(stats, "line_rate_hz", 0.0) or 0.0
    parts.append(f"{rate:.0f} lines/s")
    parts.append(f"{getattr(stats, 'samples', 0)} samples")
    errs = getattr(stats, "parse_errors", 0)
    if errs:
        parts.append(f"{errs} parse errors")
    msgs = getattr(stats, "device_messages", 0)
    if msgs:
        parts.append(f"{msgs} device msgs")
    dropped = getattr(stats, "dropped", 0)
    if dropped:
        parts.append(f"{dropped} DROPPED")
    return " · ".join(parts)


class StatusBar(Static):
    """Two lines that never wrap: what is going on, and the message row."""

    def __init__(self, **kw: Any):
        super().__init__("", **kw)
        self.link = "disconnected"
        self.recording = ""
        self.zupt = ""  # the zupt model's stillness and bias (ZuptView.line)
        self.ins = ""  # the ins model's attitude (InsView.line): first, it is short
        self.replay = ""  # replay position / total, speed, the file's rate
        self.message = ""  # the message row (Problems.row)
        self.level = 0  # its level (0 a note)

    def set(self, **parts: Any) -> None:
        """Update some of: ins, link, zupt, replay, recording, message, level; redraws once."""
        changed = False
        for k, v in parts.items():
            if getattr(self, k) != v:
                setattr(self, k, v)
                changed = True
        if changed:
            parts1 = (self.ins, self.link, self.replay, self.zupt, self.recording)
            line1 = " │ ".join(p for p in parts1 if p)
            text = Text(no_wrap=True, overflow="ellipsis", end="")
            text.append(line1)
            text.append("\n")
            text.append(self.message, style="bold" if self.level >= WARNING else "")
            # fixed height (app.tcss): a repaint, no layout pass
            self.update(text, layout=False)
            self.set_class(self.level >= WARNING, "-problem")
            self.set_class(0 < self.level < WARNING, "-hint")
