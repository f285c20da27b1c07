"""The headless core never imports the TUI stack (textual, textual_plotext, plotext
is allowed only lazily for --plot)."""

import subprocess
import sys
import textwrap

import pytest

HEADLESS = [
    "imu_tui.estimation",
    "imu_tui.calibration",
    "imu_tui.io",
    "imu_tui.commands",
    "imu_tui.cli",
]
OPTIONAL_MODULES = ["imu_tui.pipeline", "imu_tui.batch", "imu_tui.simulation"]


def test_headless_core_does_not_load_textual():
    code = textwrap.dedent(
        f"""
        import importlib, importlib.util, pkgutil, sys
        names = []
        for pkg_name in {HEADLESS!r}:
            pkg = importlib.import_module(pkg_name)
            names.append(pkg_name)
            for info in pkgutil.walk_packages(getattr(pkg, "__path__", []), pkg_name + "."):
                importlib.import_module(info.name)
                names.append(info.name)
        for name in {OPTIONAL_MODULES!r}:
            if importlib.util.find_spec(name) is not None:
                importlib.import_module(name)
                names.append(name)
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("textual", "textual_plotext"))
        print(len(names))
        assert not loaded, loaded
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 5


LIBRARIES = ["imu_tui.estimation", "imu_tui.calibration", "imu_tui.io"]
ABOVE = (
    "imu_tui.cli", "imu_tui.commands", "imu_tui.batch", "imu_tui.multibatch",
    "imu_tui.pipeline", "imu_tui.navigation", "imu_tui.report", "imu_tui.termplot",
    "imu_tui.simulation", "imu_tui.tui",
)  # fmt: skip


@pytest.mark.parametrize(
    "packages, above",
    [
        # the filters are the bottom layer: not even I/O or calibration
        (["imu_tui.estimation"], (*ABOVE, "imu_tui.io", "imu_tui.calibration", "imu_tui.errors")),
        (LIBRARIES, ABOVE),
    ],
    ids=["estimation", "libraries"],
)
def test_library_packages_import_nothing_above_them(packages, above):
    """The library packages load no CLI, mode face, pipeline, report, plotting,
    simulator or TUI module (nor textual/plotext): the arrows point down only."""
    code = textwrap.dedent(
        f"""
        import importlib, pkgutil, sys
        names = []
        for pkg_name in {packages!r}:
            pkg = importlib.import_module(pkg_name)
            names.append(pkg_name)
            for info in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
                importlib.import_module(info.name)
                names.append(info.name)
        above = {above!r}
        loaded = sorted(m for m in sys.modules
                        if m.startswith(above) or m.split(".")[0] in ("textual", "plotext",
                                                                       "textual_plotext"))
        print(len(names))
        assert not loaded, loaded
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 8 * len(packages)
