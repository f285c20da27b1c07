"""File-name options: an empty name, ``-`` as an output, a pipe read as ``/dev/stdin``,
and a ``--columns`` map missing an axis. Each refusal is one stderr line, the exit code
of a usage error (2), and nothing written in the folder."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from test_hardening import CMD, RECORDINGS, run  # (tests/ is on sys.path)


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    shutil.copy(RECORDINGS / "static.csv", tmp_path / "s.csv")
    shutil.copy(RECORDINGS / "six-position.csv", tmp_path / "x.csv")
    return tmp_path


@pytest.mark.parametrize(
    "argv, line",
    [
        (["--allan", "s.csv", "--kalibr", ""], "--kalibr needs a file name, got ''"),
        (["--allan", "s.csv", "--out", ""], "--out needs a file name, got ''"),
        (["--batch", "s.csv", "--out", ""], "--out needs a file name, got ''"),
        (["--calibrate", "x.csv", "--out", ""], "--out needs a file name, got ''"),
        (["--batch", ""], "--batch needs a file name, got ''"),
        (["--batch", "s.csv", "--calibration", ""], "--calibration needs a file name, got ''"),
        (
            ["--batch", "s.csv", "--out", "-"],
            "--out -: output to stdout is not supported (stdout carries the summary); "
            "give a file name (./- for a file named -)",
        ),
        (
            ["--allan", "s.csv", "--kalibr", "-"],
            "--kalibr -: output to stdout is not supported (stdout carries the summary); "
            "give a file name (./- for a file named -)",
        ),
        (
            ["--batch", "s.csv", "--columns", "t=1,ax=2,ay=3"],
            "--columns: az missing (ax, ay given): name all three, ax=NAME,ay=NAME,az=NAME",
        ),
        (
            ["--batch", "s.csv", "--columns", "t=1,ax=2,ay=3,az=4,gx=5"],
            "--columns: gy, gz missing (gx given): name all three, gx=NAME,gy=NAME,gz=NAME",
        ),
    ],
)
def test_refused_with_one_usage_line(folder, argv, line):
    before = sorted(os.listdir(folder))
    proc = run(*argv, cwd=folder)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [f"imu-tui: error: {line}"]
    assert proc.stdout == ""
    assert sorted(os.listdir(folder)) == before  # no "-", no temporary


def test_dot_slash_dash_is_a_file_named_dash(folder):
    proc = run("--batch", "s.csv", "--filter", "kf", "--out", "./-", cwd=folder)
    assert proc.returncode == 0, proc.stderr
    assert (folder / "-").read_text().startswith("t_s,")


def test_a_pipe_read_as_dev_stdin_is_named_stdin(folder):
    data = b"t_s,ax_mps2,ay_mps2,az_mps2\n0,0,0,9.8\n0.01,x,0,9.8\n"
    for name in ("-", "/dev/stdin"):
        proc = subprocess.run(
            [*CMD, "--batch", name], input=data, capture_output=True, timeout=120, cwd=folder
        )
        assert proc.returncode == 1, proc.stderr
        err = proc.stderr.decode().splitlines()
        assert len(err) == 1 and err[0].startswith("imu-tui: <stdin>:3: "), err
