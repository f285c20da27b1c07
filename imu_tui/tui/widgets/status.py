"""Status bar: link state, rates, recording, and the last problem, in two lines."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static


def link_text(stats: Any, label: str = "") -> str:
    """One line of a SourceStats-like value."""
    if stats is None:
        return "disconnected"
    state = getattr(stats, "state", "?")
    if state == "lost":
        retry = getattr(stats, "retry_in_s", None)
        state = f"lost — retrying in {retry:.0f} s" if retry is not None else "lost"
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
    """Two lines: what is going on, and what went wrong (kept until replaced)."""

    def __init__(self, **kw: Any):
        super().__init__("", **kw)
        self.link = "disconnected"
        self.recording = ""
        self.zupt = ""  # the zupt model's stillness and bias (ZuptView.line)
        self.ins = ""  # the ins model's attitude (InsView.line): first, it is short
        self.problem = ""
        self.extra = ""

    def set(self, **parts: str) -> None:
        """Update some of: ins, link, zupt, recording, problem, extra; redraws once."""
        changed = False
        for k, v in parts.items():
            if getattr(self, k) != v:
                setattr(self, k, v)
                changed = True
        if changed:
            parts1 = (self.ins, self.link, self.zupt, self.recording, self.extra)
            line1 = " │ ".join(p for p in parts1 if p)
            line2 = f"⚠ {self.problem}" if self.problem else ""
            # fixed height (app.tcss): a repaint, no layout pass
            text = Text(line1 + ("\n" + line2 if line2 else ""), no_wrap=True, overflow="ellipsis")
            self.update(text, layout=False)
            self.set_class(bool(self.problem), "-problem")
