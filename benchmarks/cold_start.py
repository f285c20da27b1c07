"""Cold start: what a user waits for before any work, for both installs.

Prints medians of ``--repeat`` alternating runs (each a fresh interpreter):

- ``python -c pass`` (the interpreter alone) and ``imu-tui --help``;
- ``imu-tui --batch`` of a 100-row recording (``shapes.py``: 7 columns, host-clock
  Δt) and of a ``--rows``-row one (default 100 000: long enough for the compiled
  loops, ``batch.PLAIN_ROWS``), each the first run after install (numba's cache
  folder empty: ``NUMBA_CACHE_DIR`` pointed at a new folder, so numba compiles) and
  the second (loaded from that cache), with numba and with ``IMU_TUI_NO_NUMBA=1``.

Figures only: nothing is asserted.

    python benchmarks/cold_start.py [--repeat 3] [--rows 100000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from shapes import write_recording  # noqa: E402

MAIN = "import sys; from imu_tui.cli import main; sys.exit(main(sys.argv[1:]))"


def wall(args: list[str], env: dict[str, str]) -> float:
    """Seconds of one run of ``python ARGS`` (stdout, stderr discarded)."""
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, *args], env={**os.environ, **env}, capture_output=True, text=True
    )
    took = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"failed: {args}\n{proc.stderr}")
    return took


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rows", type=int, default=100_000)
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        small, big = Path(tmp) / "r100.csv", Path(tmp) / f"r{opts.rows}.csv"
        write_recording(small, 100)
        write_recording(big, opts.rows)
        runs: dict[str, list[float]] = {}

        def add(name: str, seconds: float) -> None:
            runs.setdefault(name, []).append(seconds)

        for i in range(max(1, opts.repeat)):
            add("python -c pass", wall(["-c", "pass"], {}))
            add("imu-tui --help", wall(["-c", MAIN, "--help"], {}))
            for path, label in ((small, "100 rows"), (big, f"{opts.rows:,} rows")):
                args = ["-c", MAIN, "--batch", str(path), "-q"]
                cache = {"NUMBA_CACHE_DIR": str(Path(tmp) / f"cache-{label}-{i}")}
                add(f"--batch {label}, numba, first run", wall(args, cache))
                add(f"--batch {label}, numba, second run", wall(args, cache))
                add(f"--batch {label}, IMU_TUI_NO_NUMBA=1", wall(args, {"IMU_TUI_NO_NUMBA": "1"}))
        base = statistics.median(runs["python -c pass"])
        print(f"medians of {opts.repeat} alternating runs, {os.cpu_count()} cores:")
        for name, values in runs.items():
            m = statistics.median(values)
            print(f"  {name:44} {m:6.2f} s  ({m / base:5.1f}× python -c pass)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
