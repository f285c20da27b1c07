"""`imu-tui --help` against the registries it describes, so the text cannot drift:
every scenario of ``imu_tui.simulation.SCENARIOS`` and every model the TUI offers, one
line each, and the facts the review found missing or wrong."""

import subprocess
import sys

import pytest

from imu_tui.cli import MODEL_HELP, build_parser
from imu_tui.simulation import SCENARIOS
from imu_tui.tui.engine import MODELS


@pytest.fixture(scope="module")
def helps() -> dict[str, str]:
    """Each option's help text as printed (registry texts filled in), by dest."""
    parser = build_parser()
    parser.format_help()
    return {a.dest: a.help or "" for a in parser._actions}


def test_help_prints_through_the_console_script():
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--help"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    lines = [line.strip() for line in proc.stdout.splitlines()]
    for name, what in SCENARIOS.items():  # one line each (wrapped: its first words)
        assert any(line.startswith(f"{name}: {what.split()[0]}") for line in lines), name
    for name in MODEL_HELP:
        assert any(line.startswith(f"{name}: ") for line in lines), name


@pytest.mark.parametrize("dest", ["simulate", "scenario"])
def test_every_scenario_is_listed(helps, dest):
    for name, what in SCENARIOS.items():
        assert f"{name}: {what}" in helps[dest]


def test_the_models_are_the_tui_models_and_the_choices():
    parser = build_parser()
    model = next(a for a in parser._actions if a.dest == "model")
    assert list(model.choices) == list(MODEL_HELP) == list(MODELS)
    for name, what in MODEL_HELP.items():
        assert f"{name}: {what}" in model.help


def test_noise_from_names_all_four_ins_keys(helps):
    text = helps["noise_from"]
    for key in ("na", "ka", "ng", "kg", "qa", "qb"):
        assert f"{key} " in text or f"{key}," in text, key
    assert "ng" in helps["ins_noise"].split("--noise-from")[1]


def test_columns_pipe_wait_and_kalibr_facts(helps):
    assert "GROUP/NAME" in helps["columns"]
    assert "ax=right_sensor/acc_x" in helps["columns"]
    assert "IMU_TUI_PIPE_WAIT_S" in helps["batch"]
    assert "<stdin>" in helps["batch"]
    assert "needs gyro columns" in helps["kalibr"]
