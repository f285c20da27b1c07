"""``--batch`` picks compiled or plain loops by the file's length; the outputs are the
same bytes either way, and the first compile is announced (``jit.cold``)."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from imu_tui import batch, jit
from imu_tui.cli import main

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
CASES = [
    ("bench.csv", ()),
    ("bench.csv", ("--filter", "kf,ffkf,afkf1,afkf2", "--c0", "window:20")),
    ("carry.csv", ("--model", "zupt", "--filter", "kf,afkf1,afkf2")),
    ("white-accel.csv", ("--model", "joint", "--axes", "x,y,z", "--r", "1e-4,1e-3,1e-2")),
]


def run(tmp_path: Path, name: str, recording: str, args: tuple[str, ...]) -> tuple[bytes, str]:
    out = tmp_path / f"{name}.csv"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        rc = main(["--batch", str(RECORDINGS / recording), *args, "--out", str(out), "--json"])
    assert rc == 0
    return out.read_bytes(), stdout.getvalue()


@pytest.mark.parametrize(("recording", "args"), CASES, ids=["default", "all", "zupt", "joint"])
def test_plain_and_compiled_runs_write_the_same_bytes(tmp_path, monkeypatch, recording, args):
    rows = sum(1 for _ in open(RECORDINGS / recording)) - 1
    model = args[args.index("--model") + 1] if "--model" in args else "velocity"
    monkeypatch.setattr(batch, "_numba_loaded", lambda: False)  # as in a fresh process
    monkeypatch.setitem(batch.PLAIN_ROWS, model, 2 * rows)
    assert not batch.compile_for(str(RECORDINGS / recording), model)
    plain = run(tmp_path, "plain", recording, args)
    assert not jit._PLAIN[0], "the choice is undone after the run"
    monkeypatch.setitem(batch.PLAIN_ROWS, model, rows // 3)
    assert batch.compile_for(str(RECORDINGS / recording), model)
    fast = run(tmp_path, "fast", recording, args)
    assert plain[0].count(b"\n") == rows + 1
    assert plain == fast


def test_a_short_file_never_imports_numba(tmp_path):
    """A 100-row file runs uncompiled: numba's start-up is not paid (nor scipy's)."""
    code = (
        "import sys; from imu_tui.cli import main; "
        f"rc = main(['--batch', {str(RECORDINGS / 'walk.csv')!r}, '-q', '--json']); "
        "print('numba' in sys.modules, 'scipy' in sys.modules, file=sys.stderr); sys.exit(rc)"
    )
    head = (RECORDINGS / "walk.csv").read_text().splitlines(True)[:101]
    path = tmp_path / "short.csv"
    path.write_text("".join(head))
    code = code.replace(str(RECORDINGS / "walk.csv"), str(path))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.split() == ["False", "False"]


def test_numba_is_imported_without_scipy(tmp_path):
    """numba's import-time BLAS probe would import scipy.linalg (0.2 s); the loops use
    no BLAS, so jit keeps scipy out, and scipy still imports normally afterwards."""
    code = (
        "import sys; from imu_tui import jit; assert jit.numba_available(); "
        "print('numba' in sys.modules, 'scipy' in sys.modules); "
        "import scipy.linalg; print(scipy.linalg.__name__)"
    )
    env = {k: v for k, v in os.environ.items() if k != "IMU_TUI_NO_NUMBA"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "False", "scipy.linalg"]


def test_cold_until_the_loops_are_cached(tmp_path):
    """jit.cold(): True while a loop has no compiled code on disk (the progress bar then
    says "compiling filters…"), False once a run has cached it."""
    code = (
        "import numpy as np; from imu_tui import jit; from imu_tui.estimation import "
        "FilterBank, FilterConfig, ModelSpec; "
        "b = FilterBank(ModelSpec(n_axes=1), [FilterConfig('kf')]); print(jit.cold()); "
        "b.process(np.full(5, 0.01), np.zeros(5)); print(jit.cold())"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("IMU_TUI_NO_NUMBA", None)
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        for _ in range(2)
    ]
    for proc in runs:
        assert proc.returncode == 0, proc.stderr
    assert runs[0].stdout.split() == ["True", "False"]
    assert runs[1].stdout.split() == ["False", "False"]


def progress_text(path: Path, cache: Path) -> str:
    """What ``--batch`` shows on a terminal's stderr (a pty), escape codes removed."""
    import pty
    import re

    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "COLUMNS": "120"}
    env.pop("IMU_TUI_NO_NUMBA", None)
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "imu_tui", "--batch", str(path), "--json"],
        stdin=slave, stdout=subprocess.DEVNULL, stderr=slave, env=env,
    )  # fmt: skip
    os.close(slave)
    out = b""
    while True:
        try:
            piece = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not piece:
            break
        out += piece
    os.close(master)
    assert proc.wait(timeout=600) == 0
    return re.sub(r"\x1b\[[0-9;?]*[a-zA-Z]", "", out.decode(errors="replace"))


def test_the_progress_bar_says_compiling_on_the_first_run_only(tmp_path):
    rows = batch.PLAIN_ROWS["velocity"] + 5000  # long enough for the compiled loops
    lines = (RECORDINGS / "bench.csv").read_text().splitlines(True)
    header, body = lines[0], lines[1:]
    path = tmp_path / "long.csv"
    with open(path, "w") as fh:  # bench.csv's rows again and again, time continued
        fh.write(header)
        for k in range(rows):
            cells = body[k % len(body)].split(",", 1)
            fh.write(f"{k / 100:.2f},{cells[1]}")
    first = progress_text(path, tmp_path / "cache")
    second = progress_text(path, tmp_path / "cache")
    assert "compiling filters…" in first and "long.csv" in first
    assert "compiling filters…" not in second and "long.csv" in second
