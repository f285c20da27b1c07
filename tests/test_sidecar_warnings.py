"""A bad sidecar gets one warning naming it and what is wrong (README, Safety): invalid
JSON, a directory of that name, not an object, a malformed ``gaps`` list or entry. The
run goes on (a sidecar is a hint) and the good gap entries are still used."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from test_hardening import run  # (tests/ is on sys.path)

from imu_tui.io.sidecar import check_gaps, load_sidecar

BENCH = Path(__file__).resolve().parents[1] / "recordings" / "bench.csv"
GOOD_GAP = {"row": 3, "line": 5, "t_s": 0.03, "duration_s": 0.5, "reason": "time"}


def batch(path: Path) -> subprocess.CompletedProcess:
    return run("--batch", path, "--filter", "kf", "--json", cwd=path.parent)


def make_sidecar(side: Path, content: object) -> None:
    if content == "DIR":
        side.mkdir()
    elif isinstance(content, str):
        side.write_text(content)
    else:
        side.write_text(json.dumps(content))


@pytest.mark.parametrize(
    "content, what",
    [
        ({"gaps": [{"row": "x"}]}, "gaps[0] has no integer 'row' (got 'x'): 1 of 1 gap"),
        ({"gaps": [GOOD_GAP, 7]}, "gaps[1] is an integer, not an object: 1 of 2 gap"),
        ({"gaps": [{"row": 3, "line": 5}]}, "gaps[0] has no number 'duration_s' >= 0"),
        ({"gaps": 5}, "'gaps' is an integer, not a list: ignored"),
        ("DIR", "sidecar ignored: {side}: sidecar is not a regular file"),
        ([1, 2], "sidecar ignored: {side}: not a JSON object (a list at the top)"),
        ("{x", "sidecar ignored: {side}:1: not valid JSON"),
    ],
)
def test_a_bad_sidecar_gets_one_warning_naming_it(tmp_path, content, what):
    rec = tmp_path / "rec.csv"
    shutil.copy(BENCH, rec)
    side = tmp_path / "rec.csv.meta.json"
    make_sidecar(side, content)
    proc = batch(rec)
    assert proc.returncode == 0, proc.stderr
    warnings = json.loads(proc.stdout)["warnings"]
    about = [w for w in warnings if str(side) in w]
    assert len(about) == 1, warnings
    assert what.format(side=side) in about[0]
    gap_notes = [w for w in warnings if "the recording marks" in w]
    assert len(gap_notes) == (1 if content == {"gaps": [GOOD_GAP, 7]} else 0)


def test_a_good_sidecar_gets_no_warning(tmp_path):
    side = tmp_path / "rec.csv.meta.json"
    side.write_text(json.dumps({"sensor": "si", "gaps": [GOOD_GAP]}))
    warnings: list[str] = []
    meta = load_sidecar(tmp_path / "rec.csv", warnings)
    assert warnings == []
    assert meta["gaps"] == [GOOD_GAP]


def test_check_gaps_keeps_the_good_entries():
    meta = {"gaps": [GOOD_GAP, {"row": True, "line": 2, "duration_s": 1}, GOOD_GAP]}
    assert check_gaps(meta) == "gaps[1] has no integer 'row' (got True): 1 of 3 gap entries ignored"
    assert meta["gaps"] == [GOOD_GAP, GOOD_GAP]
    assert check_gaps({"sensor": "si"}) is None
