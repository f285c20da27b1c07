"""Calibration panel: bias-only capture with progress, gyro-bias capture, wizard,
save/load, apply."""

from __future__ import annotations

from typing import Any

import numpy as np
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import Button, Input, Label, ProgressBar, Static

from imu_tui.tui.widgets.tick import Tick


def describe(cal: Any) -> str:
    """One short text of a Calibration (kind, bias, scale diagonal, residual)."""
    if cal is None:
        return "none"
    d = cal.to_dict() if hasattr(cal, "to_dict") else dict(cal)
    bias = np.asarray(d.get("bias", [0, 0, 0]), dtype=float)
    matrix = np.asarray(d.get("matrix", np.eye(3)), dtype=float)
    res = d.get("residual_rms_mps2")
    lines = [
        f"{d.get('kind', '?')}",
        "bias " + " ".join(f"{b:+.3f}" for b in bias) + " m/s²",
        "scale " + " ".join(f"{s:.4f}" for s in np.diag(matrix)),
    ]
    if res is not None:
        lines.append(f"residual {float(res):.4f} m/s²")
    gyro = d.get("gyro")
    if gyro:
        gb = np.degrees(np.asarray(gyro.get("bias", [0, 0, 0]), dtype=float))
        lines.append(
            f"gyro {gyro.get('kind', '?')} bias " + " ".join(f"{b:+.3f}" for b in gb) + " °/s"
        )
    return "\n".join(lines)


class CalibrationPanel(VerticalScroll):
    """Capture, wizard, file and apply switch; shows the current calibration."""

    def __init__(self, cal_path: str = "CAL.json", **kw: Any):
        super().__init__(**kw)
        self._cal_path = cal_path

    def compose(self) -> ComposeResult:
        yield Static("calibration: none", id="cal-current")
        with Horizontal(classes="row"):
            yield Label("sec ", classes="key")
            yield Input("5", id="capture-seconds", compact=True, type="number")
        yield Button("Capture bias (b)", id="capture", compact=True)
        yield Button("Capture gyro bias (g)", id="capture-gyro", compact=True)
        yield ProgressBar(total=1.0, show_eta=False, id="capture-progress")
        yield Button("Six-position wizard (w)", id="wizard", compact=True)
        with Horizontal(classes="row"):
            yield Label("file", classes="key")
            yield Input(self._cal_path, id="cal-path", compact=True)
        with Horizontal(classes="row"):
            yield Button("Save", id="cal-save", compact=True)
            yield Button("Load", id="cal-load", compact=True)
        yield Tick("apply calibration", id="cal-apply", compact=True)

    def show(self, cal: Any) -> None:
        self.query_one("#cal-current", Static).update(Text("calibration: " + describe(cal)))

    def set_progress(self, fraction: float) -> None:
        self.query_one("#capture-progress", ProgressBar).update(progress=float(fraction))

    @property
    def seconds(self) -> float:
        try:
            return float(self.query_one("#capture-seconds", Input).value)
        except ValueError:
            return 0.0

    @property
    def path(self) -> str:
        return self.query_one("#cal-path", Input).value.strip()
