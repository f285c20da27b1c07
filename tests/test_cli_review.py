"""What a new user meets first: a bad option costs one stderr line (interfaces.md,
"Errors go to stderr as one line"), and an option the chosen run would not use is
refused instead of silently ignored."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from imu_tui.cli import main

BENCH = Path(__file__).resolve().parents[1] / "recordings" / "bench.csv"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize(
    "args, what",
    [
        (("--bogus",), "unrecognized arguments: --bogus"),
        (("--batch", "a.csv", "--allan", "b.csv"), "not allowed with"),
        (("--model", "nope"), "invalid choice"),
        (("--q", "abc"), "argument --q: expected a number or a comma list"),
    ],
)
def test_argparse_errors_are_one_line(args, what):
    proc = run(*args)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("imu-tui: error: ") and what in lines[0], lines[0]
    assert "--help" in lines[0]
    assert proc.stdout == ""


def test_usage_errors_of_a_mode_are_one_line(capsys):
    assert main(["--record", "out.csv"]) == 2
    err = capsys.readouterr().err
    assert err.splitlines() == ["imu-tui: error: --record needs --port URL"], err


@pytest.mark.parametrize(
    "option",
    [
        ("--noise-from", "allan.json"),
        ("--qa", "1e-6"),
        ("--qb", "1e-8"),
        ("--zupt-window", "0.1"),
        ("--zupt-std", "0.2"),
        ("--zupt-gtol", "2"),
        ("--zupt-atol", "0.5"),
        ("--zupt-gyro", "1"),
        ("--zupt-hold", "0"),
    ],
)
def test_batch_refuses_zupt_options_without_the_zupt_model(capsys, option):
    """`--batch F --noise-from missing.json` (model velocity) used to exit 0 with the
    file never opened; every zupt option was dropped the same way."""
    assert main(["--batch", str(BENCH), *option]) == 2
    err = capsys.readouterr().err
    assert f"{option[0]} needs --model zupt" in err, err


def test_batch_refuses_q_with_the_zupt_model(capsys):
    """zupt's process noise is qa, qb: `--q 100` gave the very numbers of `--q 1`."""
    assert main(["--batch", str(BENCH), "--model", "zupt", "--q", "100"]) == 2
    assert "--q is not used by --model zupt" in capsys.readouterr().err


def test_zupt_options_still_work_with_the_zupt_model(capsys):
    if not BENCH.exists():
        pytest.skip("recordings/bench.csv not shipped")
    code = main(
        ["--batch", str(BENCH), "--model", "zupt", "--filter", "kf", "--qa", "2e-6", "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["model"]["qa"] == pytest.approx(2e-6)


def test_help_states_every_default():
    """`imu-tui --help` names the default of every option that has one."""
    import argparse

    from imu_tui.cli import build_parser

    missing = [
        action.option_strings[-1]
        for action in build_parser()._actions
        if action.default is not None
        and action.default is not False
        and action.default != argparse.SUPPRESS
        and "default" not in (action.help or "")
    ]
    assert missing == []


SIX = BENCH.parent / "six-position.csv"
STATIC = BENCH.parent / "static.csv"


@pytest.mark.parametrize(
    "mode",
    [("--calibrate", SIX), ("--allan", STATIC), ("--sensor", "nope")],
    ids=["calibrate", "allan", "sensor"],
)
def test_bad_output_folder_or_profile_is_named(tmp_path, capsys, mode):
    """`--calibrate F --out missing/c.json` said `[Errno 2] ... 'missing/c.json.tmp'`
    (a name the user never gave) after the whole fit; `--batch F --sensor nope` ran
    and exited 0 when F has SI columns."""
    out = tmp_path / "missing" / "c.json"
    if mode[0] == "--sensor":
        assert main(["--batch", str(BENCH), "--sensor", "nope"]) == 2
        err = capsys.readouterr().err
        assert err.splitlines() == [err.splitlines()[-1]] and "--sensor" in err, err
        assert "unknown sensor profile 'nope'" in err
        return
    assert main([mode[0], str(mode[1]), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == [f"imu-tui: {out}: cannot write: no directory {out.parent}"], err
