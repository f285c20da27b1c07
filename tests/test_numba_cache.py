"""numba that cannot cache compiled code (a user whose HOME and package folder are not
writable) falls back, with one note and exit 0: to a private folder under TMPDIR, or
to compiling in memory. As root, permissions stop nothing, so the subprocess makes
numba's cache locators fail instead (every folder, or every one but the private one)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
SCRIPT = """
import sys, tempfile
from numba.core import caching
real = caching._CacheLocator.ensure_cache_path
private = tempfile.gettempdir() + "/imu-tui-numba-"
def ensure(self):
    if sys.argv[1] == "none" or not self.get_cache_path().startswith(private):
        raise PermissionError(13, "Permission denied", self.get_cache_path())
    real(self)
caching._CacheLocator.ensure_cache_path = ensure
from imu_tui.cli import main
sys.exit(main(sys.argv[2:]))
"""


def run_unwritable(tmp_path: Path, writable: str, *argv: object) -> subprocess.CompletedProcess:
    env = {"TMPDIR": str(tmp_path), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    return subprocess.run(
        [sys.executable, "-c", SCRIPT, writable, *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


@pytest.mark.parametrize(
    "model, recording", [("velocity", "bench.csv"), ("ins", "walk.csv")], ids=["velocity", "ins"]
)
def test_no_writable_cache_folder_compiles_in_memory_with_one_note(tmp_path, model, recording):
    proc = run_unwritable(
        tmp_path, "none", "--batch", RECORDINGS / recording, "--model", model, "--json", "-q"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == [
        "note: numba: no folder can hold compiled code; compiling in memory each run (slower start)"
    ]
    assert '"results"' in proc.stdout
    assert list(tmp_path.iterdir()) == []  # no folder made for nothing


def test_only_the_private_folder_writable_caches_there_with_one_note(tmp_path):
    proc = run_unwritable(tmp_path, "private", "--batch", RECORDINGS / "bench.csv", "-q")
    assert proc.returncode == 0, proc.stderr
    folder = next(tmp_path.glob("imu-tui-numba-*"))
    assert proc.stderr.splitlines() == [
        f"note: numba: the package's folder is not writable; compiled code cached in {folder}"
    ]
    assert any(folder.rglob("*.nbi"))  # the index numba reads next time
    assert folder.stat().st_mode & 0o077 == 0  # closed to other users
