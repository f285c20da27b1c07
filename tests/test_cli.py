"""The command line contract: --version, --help, usage errors (exit 2)."""

import subprocess
import sys

import pytest

from imu_tui import __version__
from imu_tui.cli import build_parser, main


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *args], capture_output=True, text=True, timeout=60
    )


def test_version_via_python_m():
    proc = run("--version")
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"imu-tui {__version__}"


def test_help_lists_every_mode_and_units():
    text = build_parser().format_help()
    for flag in (
        "--demo",
        "--replay",
        "--batch",
        "--record",
        "--calibrate",
        "--allan",
        "--emulate",
        "--simulate",
        "--list-ports",
        "--model-error",
        "--c0",
    ):
        assert flag in text
    assert "m/s^2" in text


def test_two_modes_is_a_usage_error():
    proc = run("--batch", "a.csv", "--allan", "b.csv")
    assert proc.returncode == 2
    assert "not allowed with" in proc.stderr


def test_record_without_port_is_a_usage_error(capsys):
    assert main(["--record", "out.csv"]) == 2
    err = capsys.readouterr().err
    assert "--record needs --port" in err


def test_emulate_needs_one_transport(capsys):
    assert main(["--emulate"]) == 2
    assert "--listen" in capsys.readouterr().err


def test_bad_rate_is_a_usage_error(capsys):
    assert main(["--simulate", "bench", "--out", "x.csv", "--rate", "-5"]) == 2
    assert "--rate must be a finite number in [0.001, 1e+06] Hz, got -5" in capsys.readouterr().err


def test_closed_pipe_is_not_an_error(tmp_path):
    """A stdout reader that has already gone (`imu-tui --batch f.csv | true`; the batch
    run starts long after `true` exits): no traceback, no "Broken pipe" message, exit 0."""
    rec = tmp_path / "r.csv"
    assert run("--simulate", "static", "--out", str(rec), "--duration", "20", "-q").returncode == 0
    proc = subprocess.run(
        ["bash", "-c", f"set -o pipefail; {sys.executable} -m imu_tui --batch {rec} -q | true"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Broken pipe" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 0


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["--batch", "f.csv", "--duration", "5"], "--duration does not apply to --batch"),
        (["--record", "o.csv", "--port", "loop://", "--calibration", "c.json"], "--calibration"),
        (["--allan", "f.csv", "--fit", "full"], "--fit does not apply to --allan"),
        (["--simulate", "bench", "--out", "o.csv", "--json"], "--json does not apply"),
        (["--list-ports", "--baud", "9600"], "--baud does not apply to --list-ports"),
        (["--demo", "--speed", "2"], "--speed applies to --replay only"),
    ],
)
def test_an_option_a_mode_does_not_read_is_refused(capsys, argv, flag):
    assert main(argv) == 2
    assert flag in capsys.readouterr().err


def test_mode_option_table_names_real_options_and_covers_every_option():
    from imu_tui.cli import _ALWAYS, _MODE_DESTS, MODE_OPTIONS

    dests = {a.dest for a in build_parser()._actions if a.option_strings} - {"help", "version"}
    used = set().union(*MODE_OPTIONS.values())
    assert used <= dests, used - dests  # no typo in the table
    assert dests - used - _ALWAYS - _MODE_DESTS == set()  # every option serves some mode
