"""Pipes, FIFOs and stdin for --batch (spooled, bounded wait), and the diagnoses of
CR-only line ends, long headers and quoted CSV cells: subprocesses, each asserting
the exit code, the one stderr line and that nothing is left behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imu_tui.errors import DataError
from imu_tui.io.spool import open_input
from imu_tui.io.table import open_table

CMD = [sys.executable, "-m", "imu_tui"]
STATIC = Path(__file__).resolve().parents[1] / "recordings" / "static.csv"


def env_with(tmp: Path, **extra: str) -> dict[str, str]:
    """The environment with TMPDIR in the test folder (to see what a run leaves)."""
    spool = tmp / "tmpdir"
    spool.mkdir(exist_ok=True)
    return {**os.environ, "TMPDIR": str(spool), **extra}


def batch_json(*args: str, stdin=None, env=None, input_bytes=None, timeout=120):
    return subprocess.run(
        [*CMD, "--batch", *args, "--json"],
        stdin=stdin,
        input=input_bytes,
        capture_output=True,
        env=env,
        timeout=timeout,
    )


def one_line(proc) -> str:
    err = proc.stderr.decode()
    assert proc.returncode == 1, (proc.returncode, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


def summary(proc) -> dict:
    assert proc.returncode == 0, proc.stderr.decode()
    return json.loads(proc.stdout)


def test_stdin_dash_and_dev_stdin_read_a_pipe_like_the_file(tmp_path):
    env = env_with(tmp_path)
    want = summary(batch_json(str(STATIC), env=env))
    for name in ("-", "/dev/stdin"):
        cat = subprocess.Popen(["cat", str(STATIC)], stdout=subprocess.PIPE)
        got = summary(batch_json(name, stdin=cat.stdout, env=env))
        cat.wait()
        assert got["file"] == "<stdin>"  # (README: a pipe is named <stdin> either way)
        assert got["samples"] == want["samples"] == 6000
        assert got["model"] == want["model"]
    assert os.listdir(tmp_path / "tmpdir") == []  # the spool has no name


def test_fifo_with_a_late_writer_is_read(tmp_path):
    fifo = tmp_path / "imu.fifo"
    os.mkfifo(fifo)
    data = STATIC.read_bytes()

    def writer():
        time.sleep(0.3)  # the reader waits for the writer to open
        with open(fifo, "wb") as f:
            for lo in range(0, len(data), 4096):  # in pieces, like a live producer
                f.write(data[lo : lo + 4096])

    t = threading.Thread(target=writer, daemon=True)
    t.start()
    got = summary(batch_json(str(fifo), env=env_with(tmp_path)))
    t.join(5)
    assert got["samples"] == 6000 and got["file"] == str(fifo)
    assert os.listdir(tmp_path / "tmpdir") == []


def test_fifo_nobody_writes_stops_after_the_wait(tmp_path):
    fifo = tmp_path / "silent.fifo"
    os.mkfifo(fifo)
    proc = batch_json(str(fifo), env=env_with(tmp_path, IMU_TUI_PIPE_WAIT_S="0.5"))
    line = one_line(proc)
    assert line.startswith(f"imu-tui: {fifo}: nothing arrived for 0.5 s after 0 bytes"), line
    assert "IMU_TUI_PIPE_WAIT_S" in line
    assert os.listdir(tmp_path / "tmpdir") == [] and fifo.exists()


def test_stalled_pipe_after_some_data_stops_and_names_the_bytes(tmp_path):
    r, w = os.pipe()
    os.write(w, STATIC.read_bytes()[:1000])  # the writer keeps the pipe open, silent
    try:
        proc = batch_json("-", stdin=r, env=env_with(tmp_path, IMU_TUI_PIPE_WAIT_S="0.5"))
    finally:
        os.close(r)
        os.close(w)
    assert "<stdin>: nothing arrived for 0.5 s after 1000 bytes (stalled)" in one_line(proc)


def _unread(fd: int) -> int:
    """Bytes waiting in the pipe whose read end is ``fd`` (FIONREAD)."""
    import array
    import fcntl
    import termios

    n = array.array("i", [0])
    fcntl.ioctl(fd, termios.FIONREAD, n)
    return n[0]


def test_sigterm_while_spooling_leaves_nothing(tmp_path):
    r, w = os.pipe()
    os.write(w, STATIC.read_bytes()[:50000])
    proc = subprocess.Popen(
        [*CMD, "--batch", "-"], stdin=r, stderr=subprocess.PIPE, env=env_with(tmp_path)
    )
    # started and spooling: the child has taken every byte and waits for more
    deadline = time.monotonic() + 60
    while _unread(r):
        assert time.monotonic() < deadline, "the run never read the pipe"
        time.sleep(0.01)
    os.close(r)
    proc.send_signal(signal.SIGTERM)
    proc.wait(30)
    os.close(w)
    assert proc.returncode in (143, -signal.SIGTERM)
    assert os.listdir(tmp_path / "tmpdir") == []


def test_errors_in_piped_data_name_stdin_and_the_line(tmp_path):
    text = STATIC.read_text().splitlines()
    text[10] = text[10].replace("0.", "x.", 1)
    proc = batch_json("-", input_bytes=("\n".join(text) + "\n").encode(), env=env_with(tmp_path))
    assert one_line(proc).startswith("imu-tui: <stdin>:11: not a number in column t_s")
    empty = batch_json("-", input_bytes=b"", env=env_with(tmp_path))
    assert one_line(empty) == "imu-tui: <stdin>: empty file (no header row)"


def test_regular_file_is_not_spooled(tmp_path):
    src = open_input(str(STATIC))
    assert src.path == str(STATIC) and src.spooled is None and src.keep is None


def test_spool_reopens_as_often_as_the_reader_needs(tmp_path):
    r, w = os.pipe()
    os.write(w, STATIC.read_bytes()[:20000])
    os.close(w)
    fd = os.dup(0)
    os.dup2(r, 0)
    try:
        src = open_input("-", wait_s=5)
    finally:
        os.dup2(fd, 0)
        os.close(fd)
        os.close(r)
    assert src.spooled == 20000
    reader = open_table(src.path, name=src.name)
    n1 = sum(len(c) for c in reader)
    n2 = sum(len(c) for c in reader)  # a second pass reads the spool again
    assert n1 == n2 > 100
    src.close()


def rows(n: int, note=lambda k: "ok") -> list[str]:
    out = ["t_s,ax_mps2,ay_mps2,az_mps2,note"]
    for k in range(n):
        out.append(f"{k / 100:.2f},{0.01 * (k % 7):.2f},-0.02,9.81,{note(k)}")
    return out


def read_all(path: Path):
    reader = open_table(path)
    chunks = list(reader)
    return reader, np.concatenate([c.accel_mps2 for c in chunks])


def test_cr_only_file_reads_like_its_lf_twin(tmp_path):
    lines = rows(400)
    lf, cr = tmp_path / "lf.csv", tmp_path / "cr.csv"
    lf.write_text("\n".join(lines) + "\n")
    cr.write_bytes(("\r".join(lines) + "\r").encode())
    r_lf, a_lf = read_all(lf)
    r_cr, a_cr = read_all(cr)
    np.testing.assert_array_equal(a_lf, a_cr)
    assert any("CR-only line endings" in w for w in r_cr.warnings)
    assert not any("CR-only" in w for w in r_lf.warnings)
    got = summary(batch_json(str(cr), env=env_with(tmp_path)))
    assert got["samples"] == 400
    assert sum("CR-only line endings" in w for w in got["warnings"]) == 1


def test_header_longer_than_64_kib_is_read(tmp_path):
    extra = ",".join(f"spare_channel_{i:05d}" for i in range(5000))  # ~100 KiB
    assert len(extra) > 1 << 16
    lines = [f"t_s,ax_mps2,ay_mps2,az_mps2,{extra}"]
    ones = ",".join(["1"] * 5000)
    lines += [f"{k / 100:.2f},0,0,9.81,{ones}" for k in range(300)]
    path = tmp_path / "wide.csv"
    path.write_text("\n".join(lines) + "\n")
    got = summary(batch_json(str(path), env=env_with(tmp_path)))
    assert got["samples"] == 300


def test_a_first_line_over_1_mib_without_line_end_says_so(tmp_path):
    path = tmp_path / "one-line.csv"
    path.write_bytes(b"t_s," + b"a" * (2 << 20))
    line = one_line(batch_json(str(path), env=env_with(tmp_path)))
    assert line == (
        f"imu-tui: {path}:1: the first line is longer than 1 MiB without a line end: "
        "not a CSV header"
    )


def test_quoted_comma_in_an_unused_column_is_no_ragged_row(tmp_path):
    lines = rows(500, lambda k: '"stand, still"' if k % 50 == 3 else "ok")
    path = tmp_path / "quoted.csv"
    path.write_text("\n".join(lines) + "\n")
    _, a = read_all(path)
    assert a.shape == (500, 3)
    np.testing.assert_allclose(a[:, 0], 0.01 * (np.arange(500) % 7))
    got = summary(batch_json(str(path), env=env_with(tmp_path)))
    assert got["samples"] == 500


def test_quoted_header_cells_and_escaped_quotes(tmp_path):
    lines = ['"t_s","ax_mps2","ay_mps2","az_mps2","note, free text"']
    lines += [f'{k / 100:.2f},0.5,0,9.81,"he said ""hi"", twice"' for k in range(300)]
    path = tmp_path / "q.csv"
    path.write_text("\n".join(lines) + "\n")
    reader, a = read_all(path)
    assert reader.header[-1] == "note, free text" and a.shape == (300, 3)
    np.testing.assert_allclose(a[:, 0], 0.5)


def test_ragged_and_bad_quoted_cells_still_named(tmp_path):
    lines = rows(300)
    lines[120] = lines[120] + ",extra"
    path = tmp_path / "ragged.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"ragged.csv:121: ragged row: 6 cells, the header has 5"):
        read_all(path)
    lines = rows(300)
    lines[50] = '0.49,"0,5",-0.02,9.81,ok'  # a quoted comma in a used column
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r":51: not a number in column ax_mps2: '0,5'"):
        read_all(path)
