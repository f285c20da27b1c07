"""``imu_tui.io.outfile`` and the writers built on it, in process: unique hidden
temporaries, a commit that checks again, cleanup on every exit path, the recording
lock, and the TUI's record key and CAL.json save."""

from __future__ import annotations

import os

import numpy as np
import pytest

from imu_tui.errors import DataError
from imu_tui.io import outfile
from imu_tui.io.outfile import OutputFile, write_atomic


def test_two_writers_of_one_path_use_their_own_temporaries(tmp_path):
    """The fixed OUT.tmp of --allan/--calibrate collided between concurrent runs."""
    target = tmp_path / "x.json"
    a, b = OutputFile(target, encoding="utf-8"), OutputFile(target, encoding="utf-8")
    assert a.tmp != b.tmp
    for w in (a, b):
        name = os.path.basename(w.tmp)
        assert name.startswith(".x.json.") and name.endswith(".tmp")
    a.write("a\n")
    b.write("b\n")
    a.commit()
    b.commit()
    assert target.read_text() == "b\n"
    assert os.listdir(tmp_path) == ["x.json"]


def test_an_error_inside_with_keeps_the_earlier_file(tmp_path):
    target = tmp_path / "x.csv"
    target.write_text("earlier\n")
    with pytest.raises(RuntimeError), OutputFile(target) as out:
        out.write(b"half")
        raise RuntimeError("boom")
    assert target.read_text() == "earlier\n"
    assert os.listdir(tmp_path) == ["x.csv"]


def test_commit_checks_the_target_again(tmp_path):
    """A FIFO put where the file goes while the run worked is not replaced."""
    target = tmp_path / "x.csv"
    out = OutputFile(target)
    out.write(b"data\n")
    os.mkfifo(target)
    with pytest.raises(DataError, match=r"x\.csv: is a FIFO"):
        out.commit()
    assert os.listdir(tmp_path) == ["x.csv"] and not target.is_file()


def test_remove_temporaries_names_what_was_not_written(tmp_path):
    """What atexit and the SIGTERM/SIGHUP handler run."""
    out = OutputFile(tmp_path / "y.csv")
    out.write(b"partial")
    assert outfile.remove_temporaries() == [str(tmp_path / "y.csv")]
    assert os.listdir(tmp_path) == []
    out.abort()  # afterwards: nothing more to do, no error
    assert outfile.remove_temporaries() == []


def test_write_atomic_refuses_an_input_and_a_dangling_link_is_written_through(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("input\n")
    with pytest.raises(DataError, match="is an input of this run"):
        write_atomic(src, "x", inputs=[src])
    assert src.read_text() == "input\n"
    link = tmp_path / "link.json"
    link.symlink_to("new.json")
    write_atomic(link, "{}\n")
    assert (tmp_path / "new.json").read_text() == "{}\n" and link.is_symlink()


def test_calibration_save_refuses_a_fifo(tmp_path):
    """The TUI's CAL.json save goes through the same checks."""
    from imu_tui.calibration.fit import fit_bias_only

    cal = fit_bias_only(np.array([0.1, 0.2, 9.9]), 9.80665, ["x.csv"])
    fifo = tmp_path / "cal.json"
    os.mkfifo(fifo)
    with pytest.raises(DataError, match=r"cal\.json: is a FIFO"):
        cal.save(fifo)
    cal.save(tmp_path / "ok.json")
    assert sorted(os.listdir(tmp_path)) == ["cal.json", "ok.json"]


def _rows(writer, n: int) -> None:
    z = np.zeros((n, 3))
    writer.write(np.arange(n) * 0.01, np.arange(n), z, z, z, z)


def test_a_second_recording_writer_of_one_file_is_refused(tmp_path):
    from imu_tui.io.recording import RecordingWriter, in_use

    path = tmp_path / "r.csv"
    first = RecordingWriter(path, {}, flush_interval_s=None)
    _rows(first, 5)
    first.flush()
    assert in_use(path)
    with pytest.raises(DataError, match=r"r\.csv: in use"):
        RecordingWriter(path, {}, flush_interval_s=None)
    _rows(first, 5)
    first.close()
    assert not in_use(path)
    assert path.read_text().count("\n") == 11  # nothing truncated by the refused one
    with pytest.raises(FileExistsError):
        RecordingWriter(path, {}, flush_interval_s=None, exclusive=True)


def test_the_record_key_never_overwrites(tmp_path):
    from imu_tui.tui.recorder import Recorder

    folder = tmp_path / "recs"
    folder.mkdir()
    (folder / "t.csv").write_text("earlier\n")
    (folder / "t-1.csv.meta.json").write_text("{}\n")  # a sidecar alone also takes a name
    r = Recorder(folder)
    path = r.start({"sensor": "si"}, name="t")
    r.stop()
    assert path == folder / "t-2.csv"
    assert (folder / "t.csv").read_text() == "earlier\n"
    assert (folder / "t-1.csv.meta.json").read_text() == "{}\n"
