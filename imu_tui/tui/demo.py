"""The demo board: the project's emulator served on a local TCP port, in process.

``--demo`` and the tests run :class:`imu_tui.io.emulator.Emulator` (the
simulator's stream printed as a Pololu sketch prints it) behind a listening
socket on 127.0.0.1, and the TUI reads it through ``SerialSource`` on
``socket://127.0.0.1:PORT`` -- the same path as a board on a serial port.
:meth:`EmulatorServer.stop` is an unplug (listener and client closed);
:meth:`EmulatorServer.start` again on the same port is a re-plug; the stream
continues where it left off.
"""

from __future__ import annotations

import select
import socket
import threading
from typing import Any

from imu_tui.io import emulator as _emu


class EmulatorServer:
    """An Emulator behind a TCP listener in a thread (one client at a time).

    Args:
        scenario: simulator scenario (``bench``, ``six-position``, ...).
        rate_hz: line rate, Hz (<= 1666).
        seed: simulator seed.
        fmt: line format (``lsm6``, ``lsm303``, ``ahrs``, ``csv``, ...).
        garbage: fraction of lines replaced by garbage (1.0 looks like a wrong baud rate).
        simulator: a Simulator to use instead of the default one (e.g. faster motion).
        port: TCP port (0: a free one, chosen at the first start).
    """

    def __init__(
        self,
        scenario: str = "bench",
        rate_hz: float = 100.0,
        seed: int = 0,
        fmt: str = "lsm6",
        garbage: float = 0.0,
        simulator: Any = None,
        port: int = 0,
    ):
        self.emulator = _emu.Emulator(fmt, rate_hz, scenario, seed, garbage=garbage)
        if simulator is not None:
            self.emulator.sim = simulator
        self.port = port
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._client: socket.socket | None = None

    @property
    def sim(self) -> Any:
        """The Simulator behind the lines (its sensor model is the truth)."""
        return self.emulator.sim

    @property
    def url(self) -> str:
        return f"socket://127.0.0.1:{self.port}"

    @property
    def sent(self) -> int:
        """Lines handed completely to clients so far."""
        return self.emulator.stats.sent

    def start(self) -> EmulatorServer:
        """Listen (OSError if the port is taken) and serve in a thread."""
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", self.port))
        srv.listen(1)
        self.port = srv.getsockname()[1]
        self._listener = srv
        self.emulator.stopping = False
        self._thread = threading.Thread(target=self._serve, name="imu-tui-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Unplug: stop serving, close the client and the listener."""
        self.emulator.stopping = True
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    def _serve(self) -> None:
        srv = self._listener
        assert srv is not None
        while not self.emulator.stopping:
            ready, _, _ = select.select([srv], [], [], 0.05)
            if not ready:
                continue
            try:
                client, _ = srv.accept()
            except OSError:
                return
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = client
            try:
                link = _emu._Link(client.fileno(), client)
                self.emulator.serve(link, None, boot_s=_emu.BOOT_S)
            except OSError:
                pass
            finally:
                client.close()
                self._client = None


def start_emulator(
    scenario: str = "bench", rate_hz: float = 100.0, seed: int = 0
) -> tuple[EmulatorServer, str]:
    """Start a demo board; returns (server, ``socket://`` URL to connect to)."""
    server = EmulatorServer(scenario=scenario, rate_hz=rate_hz, seed=seed).start()
    return server, server.url
