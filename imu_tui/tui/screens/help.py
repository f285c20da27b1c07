"""Help screen: what the keys do and how to get around without a mouse."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Markdown

HELP = """\
# imu-tui keys

| key | what it does |
| --- | --- |
| `c` | connect / disconnect (Link tab); a refused or missing port is retried, `c` cancels |
| `r` | start / stop a recording (CSV + .meta.json in `recordings/`, or `--out DIR`) |
| `t` | tare: board still, a 2 s bias capture, then the velocities from zero |
| `b` | capture the bias with the board still (seconds in the Calib tab) |
| `g` | capture the gyro bias alone, board still (keeps the rest of the calibration) |
| `w` | six-position calibration wizard |
| `f` | go to the filter panel |
| `e` | model error: none → wrong Φ = 0.9 → Q ×1e-4 (re-runs the buffered data) |
| `a` | axis shown |
| `x` | plot window: 10 / 30 / 120 s |
| `v` | plots: the estimates ↔ the raw samples (accel, norm m/s², gyro rad/s) |
| `s` | send a line to the board (Raw tab, ending LF / CRLF / CR / none) |
| `l` | message log: every problem and note with its time, full text |
| `n` | bottom plot: (ins) x-y track → log10 λ (adaptive filters) → log10 NIS → (zupt, ins) bias |
| `z` | reset: zero the velocities |
| `p` | pause / resume (replay: the clock; live: the plots — data keeps flowing) |
| `→` `←` | replay: seek 10 s forward / back (back: the filters restart there) |
| `.` | replay: step 0.1 s (paused) |
| `[` `]` | replay: speed ÷2 / ×2, live |
| `?` `F1` | this help |
| `ctrl+p` | command palette (every action by name) |
| `q` `ctrl+c` | quit (an open recording is closed first, and kept) |

`tab` / `shift+tab` move between fields, `space` ticks a box, `enter` opens a
list or applies a number (q, r, c, λ cap), `escape` leaves a field so the keys
above work again, `1` `2` `3` `4` switch the Link / Calib / Filter / Raw tabs;
`enter` in the URL field connects there. The Raw tab shows the lines sent (`→`)
and the board's text lines (`←`); the demo tares itself on its first rest.

The row under the status is the message row: the most important current
problem (`⚠`), else the latest note; it clears when its cause does (the link
streams again, a capture succeeds, a field holds a valid value). `l` shows them all.

The plots show the measured velocity (integrated acceleration) and each
running filter for the selected axis, and below it log10 λ of the adaptive
filters (λ = 1 is the plain Kalman filter). Pick the wrong model (`e`) to see
the KF depart from the measurement while the adaptive filter holds.

With the `zupt` model (Filter tab), the filter panel and the status bar show
`● still` / `○ moving` from the stillness detector, the still fraction of the
plotted window and each filter's bias estimate for the shown axis (m/s²); a
`▁` band under the velocity plot marks the still periods.

With the `ins` model (strapdown: the gyro turns the board into a level nav
frame, z up, x the board's initial heading), the velocity plot shows the
nav-frame velocity of the axis (`a`: x, y or z), measured being the unaided
strapdown integration; the bottom plot shows each filter's x-y track in metres
(equal scale, `●` the newest position), and the status bar the first running
filter's roll, pitch and yaw in degrees; the filter panel adds each filter's
attitude, the position and the path length, and `● stance` / `○ moving` of the
stance detector (`▁` band under the velocity plot). Keep the board still for
a moment first: the filters align on the first rest.
"""


class HelpScreen(ModalScreen[None]):
    """A modal page of keys; any of escape, q, ? or F1 closes it."""

    AUTO_FOCUS = "#help-box"  # so the arrow and page keys scroll it
    BINDINGS = [
        Binding("escape,q,question_mark,f1", "dismiss", "close", show=True),
    ]

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help-box"):
            yield Markdown(HELP)
