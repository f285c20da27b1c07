"""Connection panel: port list, URL, baud, sensor, connect; link state and raw lines."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import Button, Checkbox, Input, Label, Select, Static

from imu_tui.tui.widgets.tick import Tick

BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
SENSORS = ("auto", "minimu9v2", "minimu9v5", "minimu9-ahrs", "analog", "si")


def port_options(ports: list[Any]) -> list[tuple[str, str]]:
    """Select options for list_ports() entries: (label, by-id path or device)."""
    options = []
    for p in ports:
        device = getattr(p, "device", str(p))
        desc = getattr(p, "description", "") or ""
        by_id = getattr(p, "by_id", None) or device
        ids = getattr(p, "vid_pid", None)
        label = " ".join(x for x in (device, desc, f"[{ids}]" if ids else "") if x)
        options.append((label, by_id))
    return options


class ConnectionPanel(VerticalScroll):
    """The link: where to connect and how it is going."""

    def __init__(self, url: str = "", baud: int = 115200, sensor: str | None = None, **kw: Any):
        super().__init__(**kw)
        self._url, self._baud, self._sensor = url, baud, sensor or "auto"
        self._state_text = ""

    def compose(self) -> ComposeResult:
        with Horizontal(classes="row"):
            yield Select([], prompt="ports…", id="ports", compact=True, allow_blank=True)
            yield Button("↻", id="refresh-ports", compact=True, tooltip="refresh the port list")
        with Horizontal(classes="row"):
            yield Label("URL ", classes="key")
            yield Input(
                self._url, placeholder="socket://host:port, /dev/ttyACM0", id="url", compact=True
            )
        with Horizontal(classes="row"):
            yield Label("baud", classes="key")
            baud = self._baud if self._baud in BAUDS else 115200
            yield Select(
                [(str(b), b) for b in BAUDS], value=baud, id="baud", compact=True, allow_blank=False
            )
        with Horizontal(classes="row"):
            yield Label("IMU ", classes="key")
            sensor = self._sensor if self._sensor in SENSORS else "auto"
            yield Select(
                [(s, s) for s in SENSORS],
                value=sensor,
                id="sensor",
                compact=True,
                allow_blank=False,
            )
        yield Button("Connect (c)", id="connect", compact=True, variant="primary")
        yield Static("disconnected", id="link-state")
        yield Tick("raw lines", id="show-raw", compact=True)
        yield Static("", id="raw-lines")

    def set_ports(self, ports: list[Any]) -> None:
        """Fill the port list from list_ports()."""
        self.query_one("#ports", Select).set_options(port_options(ports))

    def set_connected(self, connected: bool) -> None:
        self.query_one("#connect", Button).label = "Disconnect (c)" if connected else "Connect (c)"

    def show_state(self, text: str) -> None:
        if text != self._state_text:  # fixed height (app.tcss): a repaint, no layout pass
            self._state_text = text
            self.query_one("#link-state", Static).update(Text(text), layout=False)

    def show_raw(self, lines: list[str]) -> None:
        box = self.query_one("#raw-lines", Static)
        shown = self.query_one("#show-raw", Checkbox).value
        if box.display != shown:
            box.display = shown
        if shown:
            box.update(Text("\n".join(line[:60] for line in lines[-6:]) or "(no lines yet)"))

    @property
    def url(self) -> str:
        return self.query_one("#url", Input).value.strip()

    @property
    def baud(self) -> int:
        return int(self.query_one("#baud", Select).value)  # type: ignore[arg-type]

    @property
    def sensor(self) -> str | None:
        value = self.query_one("#sensor", Select).value
        return value if isinstance(value, str) and value != "auto" else None
