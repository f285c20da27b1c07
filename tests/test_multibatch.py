"""``--batch`` over several files or a folder: one row (or JSON line) per file, a bad
file reported while the others run, exit 1 at the end; --jobs gives the same answers."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REC = ROOT / "recordings"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "imu_tui", *map(str, args)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_each_file_gets_a_row_and_a_bad_one_does_not_stop_the_rest(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n0,0,0,9.8\n0.01,abc,0,9.8\n")
    files = [REC / "bench.csv", bad, REC / "white-accel.csv"]
    proc = cli("--batch", *files)
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and f"{bad}:3" in proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].split()[:4] == ["file", "samples", "duration", "s"]
    assert [line.split()[0] for line in lines[1:]] == [str(f) for f in files]
    assert lines[2].split()[1] == "error:"
    single = json.loads(cli("--batch", REC / "bench.csv", "--json").stdout)
    assert lines[1].split()[1] == str(single["samples"])


def test_json_lines_match_single_runs_and_jobs_change_nothing(tmp_path):
    folder = tmp_path / "recs"
    folder.mkdir()
    for name in ("bench.csv", "white-accel.csv", "thesis-ramp.csv"):
        shutil.copy(REC / name, folder / name)
    (folder / "notes.md").write_text("not a recording\n")
    one = cli("--batch", folder, "--json")
    two = cli("--batch", folder, "--json", "--jobs", "2")
    assert one.returncode == two.returncode == 0, one.stderr + two.stderr
    rows = [json.loads(line) for line in one.stdout.splitlines()]
    assert [Path(r["file"]).name for r in rows] == [
        "bench.csv",
        "thesis-ramp.csv",
        "white-accel.csv",
    ]
    assert one.stdout == two.stdout
    alone = json.loads(cli("--batch", folder / "bench.csv", "--json").stdout)
    assert rows[0] == alone


def test_out_and_plot_take_one_file():
    proc = cli("--batch", REC / "bench.csv", REC / "walk.csv", "--out", "x.csv")
    assert proc.returncode == 2 and "--out and --plot take one --batch file" in proc.stderr
    proc = cli("--batch", REC / "bench.csv", REC / "walk.csv", "--jobs", "0")
    assert proc.returncode == 2 and "--jobs must be >= 1" in proc.stderr
