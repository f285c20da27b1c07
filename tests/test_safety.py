"""Nothing lost, nothing overwritten, nothing left behind, no traceback: every mode
that writes a file, in subprocesses, against devices, FIFOs, symlinks, its own
inputs, an existing recording, a second writer and SIGTERM/SIGHUP."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
import tty
from pathlib import Path

import numpy as np
import pytest
from test_record import finish, rows_in, start_emulator  # (tests/ is on sys.path)

CMD = [sys.executable, "-m", "imu_tui"]
RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"


def run(*args: object, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*CMD, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def snapshot(folder: Path) -> dict[str, tuple[str, str]]:
    """Every entry of ``folder`` (hidden ones too): kind and content hash or link target."""
    out = {}
    for name in sorted(os.listdir(folder)):
        p = folder / name
        st = os.lstat(p)
        if stat.S_ISLNK(st.st_mode):
            out[name] = ("link", os.readlink(p))
        elif stat.S_ISREG(st.st_mode):
            out[name] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
        else:
            out[name] = ("other", oct(stat.S_IFMT(st.st_mode)))
    return out


def one_error_line(proc: subprocess.CompletedProcess, code: int = 1) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def copy_input(tmp_path: Path, name: str) -> Path:
    dest = tmp_path / name
    shutil.copyfile(RECORDINGS / name, dest)
    return dest


# each writing mode with its inputs copied into the test folder: (argv before --out)
def mode_argv(tmp_path: Path, mode: str) -> list[object]:
    if mode == "batch":
        return ["--batch", copy_input(tmp_path, "bench.csv"), "-q"]
    if mode == "allan":
        return ["--allan", copy_input(tmp_path, "static.csv"), "-q"]
    if mode == "calibrate":
        return ["--calibrate", copy_input(tmp_path, "six-position.csv"), "-q"]
    return ["--simulate", "static", "--duration", "20", "-q"]


MODES = ["batch", "allan", "calibrate", "simulate"]


# -- defect 1: a device, a FIFO, a folder, a symlink as --out ------------------------
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("target", ["link-to-dev-null", "fifo", "directory"])
def test_out_is_never_a_device_a_fifo_or_a_folder(tmp_path, mode, target):
    """`--out /dev/null` (as root) replaced the device with a regular file; here a
    symlink to /dev/null stands for it, so a wrong answer cannot hurt the machine."""
    argv = mode_argv(tmp_path, mode)
    out = tmp_path / "out"
    if target == "link-to-dev-null":
        out.symlink_to("/dev/null")
    elif target == "fifo":
        os.mkfifo(out)
    else:
        out.mkdir()
    before = snapshot(tmp_path)
    line = one_error_line(run(*argv, "--out", out))
    what = {"link-to-dev-null": "character device", "fifo": "FIFO", "directory": "directory"}
    assert line.startswith(f"imu-tui: {out}: is a") and what[target] in line, line
    assert snapshot(tmp_path) == before  # nothing replaced, nothing left behind
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_out_writes_through_a_symlink_to_a_regular_file(tmp_path):
    """A symlink given as --out was replaced by the new file; now its target gets it."""
    argv = mode_argv(tmp_path, "allan")
    real = tmp_path / "real.json"
    real.write_text("earlier\n")
    os.chmod(real, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real.name)
    proc = run(*argv, "--out", link)
    assert proc.returncode == 0, proc.stderr
    assert os.readlink(link) == real.name  # still the link
    assert json.loads(real.read_text())["samples"] > 0  # the target holds the result
    assert stat.S_IMODE(real.stat().st_mode) == 0o640  # and keeps its permissions
    assert sorted(os.listdir(tmp_path)) == ["link.json", "real.json", "static.csv"]


def test_a_new_out_file_gets_the_usual_permissions(tmp_path):
    """The hidden temporary is created 0600; the finished file must not stay so."""
    argv = mode_argv(tmp_path, "batch")
    out = tmp_path / "est.csv"
    proc = subprocess.run(
        ["sh", "-c", 'umask 022 && exec "$@"', "sh", *CMD, *map(str, argv), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


# -- defect 2: --out of an input -------------------------------------------------------
@pytest.mark.parametrize("mode", ["batch", "allan", "calibrate"])
@pytest.mark.parametrize("how", ["same-name", "hard-link", "symlink"])
def test_out_that_is_an_input_is_refused(tmp_path, mode, how):
    argv = mode_argv(tmp_path, mode)
    src = Path(argv[1])
    out = {"same-name": src, "hard-link": tmp_path / "other.csv", "symlink": tmp_path / "l.csv"}[
        how
    ]
    if how == "hard-link":
        os.link(src, out)
    elif how == "symlink":
        out.symlink_to(src.name)
    before = snapshot(tmp_path)
    line = one_error_line(run(*argv, "--out", out))
    assert line.startswith(f"imu-tui: {out}: is an input of this run"), line
    assert snapshot(tmp_path) == before


def test_batch_out_of_its_calibration_file_is_refused(tmp_path):
    rec = copy_input(tmp_path, "six-position.csv")
    cal = tmp_path / "cal.json"
    assert run("--calibrate", rec, "--out", cal, "-q").returncode == 0
    before = snapshot(tmp_path)
    line = one_error_line(run("--batch", rec, "--calibration", cal, "--out", cal, "-q"))
    assert f"{cal}: is an input of this run" in line
    assert snapshot(tmp_path) == before


def test_out_in_a_missing_folder_names_the_users_path(tmp_path):
    argv = mode_argv(tmp_path, "batch")
    out = tmp_path / "no" / "est.csv"
    before = snapshot(tmp_path)
    line = one_error_line(run(*argv, "--out", out))
    assert line == f"imu-tui: {out}: cannot write: no directory {out.parent}"
    assert snapshot(tmp_path) == before


# -- defect 6: SIGTERM / SIGHUP while writing --------------------------------------------
@pytest.fixture(scope="module")
def long_recording(tmp_path_factory) -> Path:
    """1.2M rows (about 4 s of --batch --out here): long enough to be stopped mid-way."""
    path = tmp_path_factory.mktemp("long") / "long.csv"
    n = 1_200_000
    rng = np.random.default_rng(11)
    a = rng.normal(0, 0.1, (n, 3)) + [0, 0, 9.8]
    rows = np.column_stack([np.arange(n) / 100.0, a])
    header = "t_s,ax_mps2,ay_mps2,az_mps2"
    np.savetxt(path, rows, fmt="%.2f", delimiter=",", header=header, comments="")
    return path


def signal_while_writing(argv: list[object], folder: Path, sig: int) -> tuple[int, str, str]:
    """Start ``imu-tui argv``, wait until its hidden temporary is in ``folder``, send
    ``sig``; returns (exit code, stderr, the temporary's name)."""
    proc = subprocess.Popen([*CMD, *map(str, argv)], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        hidden: list[str] = []
        while not hidden:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no temporary appeared"
            time.sleep(0.005)
            hidden = [n for n in os.listdir(folder) if n.startswith(".") and n.endswith(".tmp")]
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err, hidden[0]


A_DAY_AT_1KHZ = ["--simulate", "bench", "--duration", "86400", "--rate", "1000"]  # never done


@pytest.mark.parametrize("mode", ["batch", "simulate"])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_while_writing_leaves_no_partial_file(tmp_path, long_recording, mode, sig):
    """Each SIGTERM/SIGHUP left a hidden partial file (227 MB) behind."""
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "result.csv"
    argv = ["--batch", long_recording, "-q"] if mode == "batch" else A_DAY_AT_1KHZ
    code, err, tmp = signal_while_writing([*argv, "--out", out], out_dir, sig)
    assert tmp.startswith(".result.csv.")
    assert code == 128 + sig, err
    name = signal.Signals(sig).name
    assert err.splitlines() == [f"imu-tui: stopped by {name}; not written: {out}"], err
    assert os.listdir(out_dir) == []


def test_ctrl_c_while_writing_leaves_no_partial_file(tmp_path):
    argv = [*A_DAY_AT_1KHZ, "--out", tmp_path / "sim.csv"]
    code, err, _ = signal_while_writing(argv, tmp_path, signal.SIGINT)
    assert code == 130 and err.splitlines() == ["imu-tui: interrupted"], err
    assert os.listdir(tmp_path) == []


def test_an_existing_out_survives_a_signal(tmp_path, long_recording):
    out = tmp_path / "est.csv"
    out.write_text("an earlier result\n")
    argv = ["--batch", long_recording, "--out", out, "-q"]
    code, err, _ = signal_while_writing(argv, tmp_path, signal.SIGTERM)
    assert code == 143 and len(err.splitlines()) == 1, err
    assert out.read_text() == "an earlier result\n"
    assert os.listdir(tmp_path) == ["est.csv"]


@pytest.mark.parametrize("mode", ["allan", "calibrate"])
def test_allan_and_calibrate_leave_no_temporary(tmp_path, mode):
    """They wrote a fixed, visible OUT.tmp: left on failure, shared between runs."""
    argv = mode_argv(tmp_path, mode)
    out = tmp_path / "result.json"
    proc = run(*argv, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert sorted(os.listdir(tmp_path)) == sorted([Path(argv[1]).name, "result.json"])
    json.loads(out.read_text())


# -- defects 3 and 4: --record --------------------------------------------------------
def earlier_recording(tmp_path: Path) -> Path:
    rec = tmp_path / "run.csv"
    rec.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n0,0,0,9.8\n0.01,0,0,9.8\n")
    (tmp_path / "run.csv.meta.json").write_text('{"format_version": 1}\n')
    return rec


@pytest.mark.parametrize("which", ["recording", "sidecar"])
def test_record_refuses_an_existing_recording_without_force(tmp_path, which):
    rec = earlier_recording(tmp_path)
    if which == "sidecar":
        rec.unlink()
    before = snapshot(tmp_path)
    line = one_error_line(run("--record", rec, "--port", "loop://", "--duration", "1"))
    shown = rec if which == "recording" else rec.with_name("run.csv.meta.json")
    assert line == f"imu-tui: {shown}: exists; --force overwrites it"
    assert snapshot(tmp_path) == before


def test_record_refuses_a_device_even_with_force(tmp_path):
    out = tmp_path / "cap.csv"
    out.symlink_to("/dev/null")
    before = snapshot(tmp_path)
    line = one_error_line(run("--record", out, "--port", "loop://", "--force"))
    assert line.startswith(f"imu-tui: {out}: is a character device"), line
    assert snapshot(tmp_path) == before
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_failed_start_leaves_an_existing_recording_untouched(tmp_path):
    """With --force and a silent port, the recording was cut to a header."""
    rec = earlier_recording(tmp_path)
    before = snapshot(tmp_path)
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        proc = run("--record", rec, "--port", os.ttyname(slave), "--duration", "0.5", "--force")
    finally:
        os.close(master)
        os.close(slave)
    assert "no data lines in" in one_error_line(proc)
    assert snapshot(tmp_path) == before


def test_force_overwrites_an_existing_recording(tmp_path):
    rec = earlier_recording(tmp_path)
    emu, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "200")
    try:
        proc = run("--record", rec, "--port", url, "--duration", "1", "--force", "-q")
    finally:
        finish(emu)
    assert proc.returncode == 0, proc.stderr
    rows = rec.read_text().splitlines()
    assert rows[0].startswith("t_s,seq,") and len(rows) > 50
    assert json.loads(rec.with_name("run.csv.meta.json").read_text())["samples"] == len(rows) - 1
    assert sorted(os.listdir(tmp_path)) == ["run.csv", "run.csv.meta.json"]


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
def test_a_second_record_of_one_file_fails_at_once(tmp_path, force):
    """Two --record on one file both exited 0, leaving NUL holes and a wrong count."""
    out = tmp_path / "cap.csv"
    emu, url = start_emulator("--listen", "127.0.0.1:0", "--rate", "500")
    emu2, url2 = start_emulator("--listen", "127.0.0.1:0", "--rate", "500")
    first = subprocess.Popen([*CMD, "--record", str(out), "--port", url, "-q"])
    try:
        rows_in(out, 100)
        extra = ["--force"] if force else []
        second = run("--record", out, "--port", url2, "--duration", "5", *extra, timeout=20)
        line = one_error_line(second)
        assert line == f"imu-tui: {out}: in use: another recording is writing it"
        rows_in(out, 200)  # the first goes on
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=30) == 0
    finally:
        if first.poll() is None:
            first.kill()
        finish(emu)
        finish(emu2)
    data = out.read_bytes()
    assert b"\0" not in data
    rows = data.count(b"\n") - 1
    assert json.loads(out.with_name("cap.csv.meta.json").read_text())["samples"] == rows
    summary = run("--batch", out, "--json", "-q")
    assert summary.returncode == 0, summary.stderr
    assert json.loads(summary.stdout)["samples"] == rows
    assert sorted(os.listdir(tmp_path)) == ["cap.csv", "cap.csv.meta.json"]


def test_two_records_started_together_leave_one_valid_file(tmp_path):
    """Neither file exists at the start: the first to receive data takes the file,
    the other is refused then (exit 1, one line), and never writes into it."""
    out = tmp_path / "cap.csv"
    emus = [start_emulator("--listen", "127.0.0.1:0", "--rate", "500") for _ in range(2)]
    procs = [
        subprocess.Popen(
            [*CMD, "--record", str(out), "--port", url, "--duration", "2", "-q"],
            stderr=subprocess.PIPE,
            text=True,
        )
        for _, url in emus
    ]
    try:
        results = [(p.wait(timeout=60), p.communicate()[1]) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for emu, _ in emus:
            finish(emu)
    codes = sorted(code for code, _ in results)
    assert codes == [0, 1], results
    err = next(e for code, e in results if code == 1).strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"imu-tui: {out}: "), err
    assert "in use" in err[0] or "exists" in err[0], err
    rows = out.read_bytes().count(b"\n") - 1
    assert json.loads(out.with_name("cap.csv.meta.json").read_text())["samples"] == rows > 0
    assert run("--batch", out, "-q").returncode == 0


@pytest.mark.parametrize(
    "mode",
    [
        ["--batch", "IN", "--out", "TARGET", "-q"],
        ["--simulate", "static", "--duration", "1", "--out", "TARGET", "-q"],
        ["--calibrate", "IN", "--out", "TARGET", "-q"],
        ["--allan", "IN", "--out", "TARGET", "-q"],
    ],
    ids=["batch", "simulate", "calibrate", "allan"],
)
@pytest.mark.parametrize("kind", ["with-sidecar", "sidecar", "third-party"])
def test_no_output_replaces_an_existing_recording_without_force(tmp_path, mode, kind):
    """Every output refuses an existing recording (a file with a sidecar, a recording's
    sidecar, another tool's table naming IMU columns) unless --force, and leaves it as
    it was; an existing estimates file is replaced as before."""
    rec_dir = Path(__file__).resolve().parents[1] / "recordings"
    src = tmp_path / "in.csv"
    shutil.copy(rec_dir / "static.csv", src)
    keep = tmp_path / "keep.csv"
    shutil.copy(rec_dir / "bench.csv", keep)
    if kind == "with-sidecar":
        shutil.copy(rec_dir / "bench.csv.meta.json", tmp_path / "keep.csv.meta.json")
        target = keep
    elif kind == "sidecar":
        target = tmp_path / "keep.csv.meta.json"
        shutil.copy(rec_dir / "bench.csv.meta.json", target)
    else:  # a table another tool wrote: its header names IMU axes
        keep.write_text("time,acc_x,acc_y,acc_z\n0,0,0,9.8\n0.01,0,0,9.8\n")
        target = keep
    before = target.read_bytes()
    args = [str(src) if a == "IN" else str(target) if a == "TARGET" else a for a in mode]
    proc = subprocess.run([sys.executable, "-m", "imu_tui", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "--force overwrites it" in proc.stderr and "Traceback" not in proc.stderr
    assert target.read_bytes() == before
    forced = subprocess.run([sys.executable, "-m", "imu_tui", *args, "--force"],
                            capture_output=True, text=True, timeout=300)  # fmt: skip
    assert forced.returncode == 0, forced.stderr
    assert target.read_bytes() != before
    est = tmp_path / "est.csv"
    for _ in range(2):  # an estimates file is no recording: replaced without --force
        again = subprocess.run([sys.executable, "-m", "imu_tui", "--batch", str(src),
                                "--out", str(est), "-q"], capture_output=True, text=True,
                               timeout=300)  # fmt: skip
        assert again.returncode == 0, again.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["--batch", "IN", "--out", "est.csv.gz"],
        ["--simulate", "static", "--duration", "1", "--out", "sim.csv.gz"],
        ["--calibrate", "IN", "--out", "cal.json.xz"],
    ],
    ids=["batch", "simulate", "calibrate"],
)
def test_a_compressed_output_name_is_refused(tmp_path, args):
    """Other tools trust a .gz name: plain text under it would be unreadable to them."""
    src = Path(__file__).resolve().parents[1] / "recordings" / "static.csv"
    args = [str(src) if a == "IN" else a for a in args]
    proc = subprocess.run([sys.executable, "-m", "imu_tui", *args], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "compressed output is not written" in proc.stderr
    assert os.listdir(tmp_path) == []


def test_simulate_refuses_a_file_larger_than_the_free_space(tmp_path):
    """A typo in --duration (1e9 s: 1e11 rows) is refused before any work, naming the
    size and the free space; a normal duration in the same folder is written."""
    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--simulate", "bench",
                           "--duration", "1e9", "--out", str(tmp_path / "s.csv")],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    free = shutil.disk_usage(tmp_path).free
    assert 1e11 * 220 > free  # (the premise: no disk holds this)
    assert proc.returncode == 2, proc.stderr
    assert "rows need up to" in proc.stderr and "GB free" in proc.stderr
    assert os.listdir(tmp_path) == []
    ok = subprocess.run([sys.executable, "-m", "imu_tui", "--simulate", "bench",
                         "--duration", "2", "--out", str(tmp_path / "s.csv"), "-q"],
                        capture_output=True, text=True, timeout=60)  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    rows = (tmp_path / "s.csv").read_text().splitlines()[1:]
    assert max(len(r) + 1 for r in rows) < 220  # the bound holds for real rows
