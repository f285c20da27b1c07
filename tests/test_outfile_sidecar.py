"""No output may take an input's sidecar name (``INPUT.meta.json``): the next run would
read it as the input's sidecar. Refused in ``outfile``'s input check, for every mode
that writes a file: one line naming the path, exit 1, nothing written."""

import gzip
import os
import shutil
from pathlib import Path

import pytest
from test_hardening import RECORDINGS, run  # (tests/ is on sys.path)

from imu_tui.errors import DataError
from imu_tui.io import outfile


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    shutil.copy(RECORDINGS / "six-position.csv", tmp_path / "x.csv")  # no sidecar copied
    shutil.copy(RECORDINGS / "static.csv", tmp_path / "s.csv")
    return tmp_path


@pytest.mark.parametrize(
    "argv, target, source",
    [
        (["--calibrate", "x.csv", "--out", "x.csv.meta.json"], "x.csv.meta.json", "x.csv"),
        (["--allan", "s.csv", "--kalibr", "s.csv.meta.json"], "s.csv.meta.json", "s.csv"),
        (["--allan", "s.csv", "--out", "s.csv.meta.json"], "s.csv.meta.json", "s.csv"),
        (["--batch", "x.csv", "--out", "x.csv.meta.json"], "x.csv.meta.json", "x.csv"),
        (["--batch", "x.csv.gz", "--out", "x.csv.meta.json"], "x.csv.meta.json", "x.csv.gz"),
    ],
)
def test_an_output_on_an_inputs_sidecar_name_is_refused(folder, argv, target, source):
    with open(folder / "x.csv", "rb") as f, gzip.open(folder / "x.csv.gz", "wb") as g:
        g.write(f.read())
    before = sorted(os.listdir(folder))
    proc = run(*argv, cwd=folder)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.splitlines() == [
        f"imu-tui: {target}: is the sidecar name of input {source} (the next run would "
        "read it as its sidecar); refusing to write it"
    ]
    assert sorted(os.listdir(folder)) == before  # nothing written, no temporary left


def test_the_sidecar_check_follows_links_and_other_names(tmp_path):
    rec = tmp_path / "rec.csv"
    rec.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n")
    (tmp_path / "sub").mkdir()
    other = tmp_path / "sub" / ".." / "rec.csv.meta.json"  # another spelling, not there yet
    with pytest.raises(DataError, match="sidecar name of input"):
        outfile.check_target(other, [rec])
    side = tmp_path / "rec.csv.meta.json"
    side.write_text("{}")
    link = tmp_path / "hard.json"
    os.link(side, link)  # a hard link of an existing sidecar
    with pytest.raises(DataError, match="sidecar name of input"):
        outfile.check_target(link, [rec])
    sym = tmp_path / "sym.json"
    sym.symlink_to("rec.csv.meta.json")
    with pytest.raises(DataError, match="sidecar name of input"):
        outfile.check_target(sym, [rec])
    # another file beside it is fine; the sidecar of a file that is no input is an
    # existing recording's: refused without force, fine with it
    assert outfile.check_target(tmp_path / "est.csv", [rec]) == tmp_path / "est.csv"
    with pytest.raises(DataError, match="sidecar of recording rec.csv; --force"):
        outfile.check_target(side, [tmp_path / "other.csv"])
    assert outfile.check_target(side, [tmp_path / "other.csv"], force=True) == side


def test_stdin_has_no_sidecar_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert outfile.check_target("-.meta.json", ["-"]) == tmp_path / "-.meta.json"
    with pytest.raises(DataError, match="sidecar name of input"):
        outfile.check_target("x.meta.json", ["x"])  # (the same check on a plain name)
