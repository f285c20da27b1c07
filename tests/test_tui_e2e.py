"""End to end, as a user would: the real ``imu-tui --port socket://…`` in a tmux
terminal against ``imu-tui --emulate --listen``, driven by keys, read back with
``tmux capture-pane``."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

TMUX = shutil.which("tmux")
pytestmark = pytest.mark.skipif(TMUX is None, reason="tmux is not installed (.ci/run installs it)")


def _screen(sock: str, session: str) -> str:
    out = subprocess.run(
        [TMUX, "-L", sock, "capture-pane", "-p", "-t", session],
        capture_output=True,
        text=True,
        timeout=10,
    )
    return out.stdout


def _wait_screen(sock: str, session: str, text: str, timeout: float = 30.0) -> str:
    deadline = time.monotonic() + timeout
    screen = ""
    while time.monotonic() < deadline:
        screen = _screen(sock, session)
        if text in screen:
            return screen
        time.sleep(0.2)
    raise AssertionError(f"{text!r} never appeared on the screen:\n{screen}")


def _keys(sock: str, session: str, *keys: str) -> None:
    subprocess.run([TMUX, "-L", sock, "send-keys", "-t", session, *keys], check=True, timeout=10)


def test_tui_in_tmux_against_the_emulator(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    emu = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "imu_tui",
            "--emulate",
            "--listen",
            "127.0.0.1:0",
            "--rate",
            "200",
            "--seed",
            "3",
            "-q",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
    )
    sock, session = f"imu-tui-test-{os.getpid()}", "e2e"
    try:
        url = emu.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:"), url
        cmd = f"cd {tmp_path} && {sys.executable} -m imu_tui --port {url} --filter kf,afkf1"
        subprocess.run(
            [TMUX, "-L", sock, "new-session", "-d", "-s", session, "-x", "80", "-y", "24", cmd],
            check=True,
            timeout=10,
            env=env,
        )
        screen = _wait_screen(sock, session, "streaming")
        assert "velocity x [m/s]" in screen and "log10 λ x" in screen
        _wait_screen(sock, session, "? help")  # the footer keys
        _keys(sock, session, "e")  # the wrong model, live
        _wait_screen(sock, session, "[phi=0.9]")
        _keys(sock, session, "a")
        _wait_screen(sock, session, "velocity y [m/s]")
        _keys(sock, session, "r")  # record
        _wait_screen(sock, session, "● REC imu-")
        deadline = time.monotonic() + 30  # some rows on the screen's count first
        while time.monotonic() < deadline:
            m = re.search(r"● REC imu-\S+ (\d+) rows", _screen(sock, session))
            if m and int(m.group(1)) > 20:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("no rows recorded:\n" + _screen(sock, session))
        _keys(sock, session, "r")
        screen = _wait_screen(sock, session, "saved recordings/imu-")
        # unplug: the problem row shows it at 80x24, below a status that a
        # recording made long
        emu.terminate()
        emu.wait(10)
        screen = _wait_screen(sock, session, "⚠ link lost")
        rows = screen.rstrip("\n").split("\n")
        assert "link lost" in rows[-2] and "saved imu-" in rows[-3], screen
        assert "? help" in rows[-1]
        _keys(sock, session, "?")
        _wait_screen(sock, session, "imu-tui keys")
        _keys(sock, session, "Escape")
        deadline = time.monotonic() + 10  # (ESC then q at once would read as alt+q)
        while "imu-tui keys" in _screen(sock, session) and time.monotonic() < deadline:
            time.sleep(0.2)
        _keys(sock, session, "q")
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            alive = subprocess.run(
                [TMUX, "-L", sock, "has-session", "-t", session], capture_output=True
            )
            if alive.returncode != 0:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("imu-tui did not quit on q:\n" + _screen(sock, session))
        recs = sorted(Path(tmp_path, "recordings").glob("imu-*.csv"))
        assert len(recs) == 1
        lines = recs[0].read_text().splitlines()
        assert lines[0].startswith("t_s,seq,ax_raw") and len(lines) > 20
        assert Path(str(recs[0]) + ".meta.json").exists()
    finally:
        subprocess.run([TMUX, "-L", sock, "kill-server"], capture_output=True, timeout=10)
        emu.terminate()
        emu.wait(10)
