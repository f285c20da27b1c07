"""The faces of the headless modes: each module's ``run(args) -> int`` is one mode.

- ``record``: ``--record FILE --port URL`` (capture over SSH);
- ``calibration``: ``--calibrate`` and ``--allan`` (``run_calibrate``, ``run_allan``);
- ``simulate``: ``--simulate SCENARIO --out FILE``;
- ``emulate``: ``--emulate`` (the simulated board as a device);
- ``list_ports``: ``--list-ports``.

``--batch`` is ``imu_tui.batch`` (with ``imu_tui.multibatch`` for several files) and
the TUI ``imu_tui.tui.app``. The library packages (``estimation``, ``calibration``,
``io``) import nothing from here.
"""
