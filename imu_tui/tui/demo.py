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

from typing import Any

from imu_tui.commands.emulate import simulated_emulator
from imu_tui.io.emulator import BackgroundEmulator


class EmulatorServer:
    """An Emulator behind a TCP listener in a thread (one client at a time), served
    by the emulator's public :class:`~imu_tui.io.emulator.BackgroundEmulator`.

    Args:
        scenario: simulator scenario (``bench``, ``six-position``, ...).
        rate_hz: line rate, Hz (<= 1666).
        seed: simulator seed.
        fmt: line format (``lsm6``, ``lsm303``, ``ahrs``, ``csv``, ...).
        garbage: fraction of lines replaced by garbage (1.0 looks like a wrong baud rate).
        simulator: a Simulator to use instead of the default one (e.g. faster motion).
        port: TCP port (0: a free one, kept for every later start).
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
        self.emulator = simulated_emulator(fmt, rate_hz, scenario, seed, garbage=garbage)
        if simulator is not None:
            self.emulator.sim = simulator
        self._bg = BackgroundEmulator(self.emulator, "127.0.0.1", port)

    @property
    def sim(self) -> Any:
        """The Simulator behind the lines (its sensor model is the truth)."""
        return self.emulator.sim

    @property
    def port(self) -> int:
        return self._bg.port

    @property
    def url(self) -> str:
        return self._bg.url

    @property
    def sent(self) -> int:
        """Lines handed completely to clients so far."""
        return self.emulator.stats.sent

    def start(self) -> EmulatorServer:
        """Listen (OSError if the port is taken) and serve in a thread."""
        self._bg.start()
        return self

    def stop(self) -> None:
        """Unplug: stop serving, close the client and the listener."""
        self._bg.stop()


def start_emulator(
    scenario: str = "bench", rate_hz: float = 100.0, seed: int = 0
) -> tuple[EmulatorServer, str]:
    """Start a demo board; returns (server, ``socket://`` URL to connect to)."""
    server = EmulatorServer(scenario=scenario, rate_hz=rate_hz, seed=seed).start()
    return server, server.url
