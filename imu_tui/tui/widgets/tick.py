"""A checkbox whose state shows by symbol (``X`` ticked, blank not), not by colour only."""

from __future__ import annotations

from textual.widgets import Checkbox


class Tick(Checkbox):
    """Checkbox showing ``▐X▌`` when ticked and ``▐ ▌`` when not (readable on a
    monochrome terminal or to a colour-blind eye)."""

    @property
    def BUTTON_INNER(self) -> str:  # type: ignore[override]  # noqa: N802 (Textual's name)
        return "X" if self.value else " "
