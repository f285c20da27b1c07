"""Six-position calibration wizard (modal): asks for each face up in turn,
waits until the board is still, captures, shows live |a|, and ends with the
fitted calibration (with the gyro's bias from the six still poses when the link
has a gyro) and each pose's held-out residual."""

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
from imu_tui.tui.calfit import fit_six, norm_spread, pose_residuals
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

    def feed(
        self, t_s: np.ndarray, accel_mps2: np.ndarray, gyro_radps: np.ndarray | None = None
    ) -> None:
        """Live samples (n,) s, (n, 3) m/s^2 and (n, 3) rad/s (or None) before calibration."""
        if self.capture.state == "done":
            return
        self.capture.feed(t_s, accel_mps2, gyro_radps)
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
        """The fitted bias and scale, each pose's held-out residual ||a| − g| and the
        spread of |a| over its samples (mg), and the gyro bias (°/s) when there is one."""
        d = self.result.to_dict()
        bias = " ".join(f"{b:+.4f}" for b in d["bias"])
        scale = " ".join(f"{s:.4f}" for s in np.diag(np.asarray(d["matrix"])))
        mg = 1e3 / self.gravity
        try:
            res = pose_residuals(self.result, self.capture, self.gravity)
            per_pose = "  ".join(f"{p} {r * mg:.2f}" for p, r in res.items())
        except DataError as exc:
            per_pose = f"- ({exc})"
        spread = norm_spread(self.result, self.capture)
        text = (
            f"bias {bias} m/s²\nscale {scale}\n"
            f"held-out residual per pose (mg): {per_pose}\n"
            "spread of |a| (mg): " + "  ".join(f"{p} {r * mg:.2f}" for p, r in spread.items())
        )
        if self.result.gyro is not None:
            gb = " ".join(f"{v:+.3f}" for v in np.degrees(self.result.gyro.bias_array))
            text += f"\ngyro bias {gb} °/s (the six still poses)"
        return text

    def action_cancel(self) -> None:
        self.dismiss(None)

    def action_accept(self) -> None:
        """Use the fit; before there is one, say why Enter does nothing yet."""
        if self.result is not None:
            self.dismiss(self.result)
            return
        self.query_one("#wiz-result", Static).update(Text(self.not_yet()))

    def not_yet(self) -> str:
        """Why there is no result to use yet (the text Enter shows before 6/6)."""
        if self.error:
            return f"nothing to use: the fit failed ({self.error}); escape, then start again"
        missing = [p for p in POSES if p not in self.capture.captured]
        return (
            f"enter uses the fit once all six poses are in: {6 - len(missing)}/6 so far, "
            f"still to capture: {' '.join(missing)}"
        )
