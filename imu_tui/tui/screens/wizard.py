"""Six-position calibration wizard (modal): asks for each face up in turn,
waits until the board is still, captures, shows live |a|, and ends with the
fitted calibration and the residual of each pose."""

from __future__ import annotations

from typing import Any

import numpy as np
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Footer, ProgressBar, Static

from imu_tui.errors import DataError
from imu_tui.tui.calfit import fit_six, pose_residuals
from imu_tui.tui.capture import POSES, SixPositionCapture


class WizardScreen(ModalScreen[Any]):
    """Dismisses with the fitted Calibration (enter) or None (escape)."""

    BINDINGS = [
        Binding("escape", "cancel", "cancel"),
        Binding("enter", "accept", "use result"),
    ]

    def __init__(self, gravity: float, capture_s: float = 2.0):
        super().__init__()
        self.capture = SixPositionCapture(gravity=gravity, capture_s=capture_s)
        self.gravity = gravity
        self.result: Any = None
        self.error: str | None = None

    def compose(self) -> ComposeResult:
        with Vertical(id="wizard-box"):
            yield Static("Six-position calibration", id="wiz-title")
            yield Static("", id="wiz-instruction")
            yield Static("", id="wiz-live")
            yield ProgressBar(total=1.0, show_eta=False, id="wiz-progress")
            yield Static("", id="wiz-poses")
            yield Static("", id="wiz-result")
        yield Footer()

    def on_mount(self) -> None:
        self._show()

    def feed(self, t_s: np.ndarray, accel_mps2: np.ndarray) -> None:
        """Live samples (n,) s and (n, 3) m/s^2 before calibration."""
        if self.capture.state == "done":
            return
        self.capture.feed(t_s, accel_mps2)
        if self.capture.state == "done":
            self._fit()
        self._show()

    def _fit(self) -> None:
        try:
            self.result = fit_six(self.capture, self.gravity)
        except (ValueError, DataError) as exc:
            self.error = str(exc)

    def _show(self) -> None:
        c = self.capture
        nxt = c.next_pose
        done = len(c.captured)
        if c.state == "done":
            text = "All six poses captured." + (
                "  enter: use it · escape: discard" if self.result is not None else ""
            )
        elif c.state == "capturing":
            text = f"Capturing {c._capturing} up — keep still ({done}/6 done)"
        elif c.state == "settling":
            text = f"{c.current} up and still — starting capture ({done}/6 done)"
        else:
            text = f"Put face {nxt} up and hold still ({done}/6 done; any missing face is taken)"
        self.query_one("#wiz-instruction", Static).update(Text(text))
        face = c.current or "?"
        still = "still" if c.still else "moving"
        self.query_one("#wiz-live", Static).update(
            Text(f"|a| = {c.magnitude:6.3f} m/s²   {still}   face up: {face}")
        )
        self.query_one("#wiz-progress", ProgressBar).update(progress=c.progress)
        marks = "  ".join(f"{p} {'✓' if p in c.captured else '·'}" for p in POSES)
        self.query_one("#wiz-poses", Static).update(Text(marks))
        if self.error:
            self.query_one("#wiz-result", Static).update(Text(f"fit failed: {self.error}"))
        elif self.result is not None:
            self.query_one("#wiz-result", Static).update(Text(self.result_text()))

    def result_text(self) -> str:
        """The fitted bias and scale and each pose's residual ||a_cal| − g|, m/s^2."""
        d = self.result.to_dict()
        bias = " ".join(f"{b:+.4f}" for b in d["bias"])
        scale = " ".join(f"{s:.4f}" for s in np.diag(np.asarray(d["matrix"])))
        res = pose_residuals(self.result, self.capture, self.gravity)
        per_pose = "  ".join(f"{p} {r:.4f}" for p, r in res.items())
        return f"bias {bias} m/s²\nscale {scale}\nresidual per pose (m/s²): {per_pose}"

    def action_cancel(self) -> None:
        self.dismiss(None)

    def action_accept(self) -> None:
        if self.result is not None:
            self.dismiss(self.result)
