"""``imu-tui --batch A.csv B.csv …`` (or a folder): one summary row per file.

Each file runs exactly as ``--batch FILE`` would (``batch.run_file``), in turn or
``--jobs N`` at once in separate processes. A file that fails is reported (its
row says why, and one line on stderr) and the others still run; the exit code is
1 at the end if any failed. ``--json`` prints one summary object per line (JSON
Lines, in the order given; a failure is ``{"file": …, "error": …}``). ``--out``
and ``--plot`` take a single recording.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from imu_tui.errors import DataError, UsageError

#: the files a folder given to --batch contributes
FOLDER_PATTERNS = ("*.csv", "*.csv.gz", "*.txt", "*.log")


def expand(paths: list[str]) -> list[str]:
    """The recordings named: files as given, a folder's ``FOLDER_PATTERNS`` files (sorted)."""
    out: list[str] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            found = sorted({str(f) for pat in FOLDER_PATTERNS for f in path.glob(pat)})
            if not found:
                raise DataError.at(p, None, "no recordings (*.csv, *.csv.gz, *.txt, *.log) in it")
            out += found
        else:
            out.append(p)
    return out


def _one(args: argparse.Namespace) -> dict[str, Any]:
    """Run one file (in this or a worker process): its summary, or {"file", "error"}."""
    from imu_tui.batch import run_file

    try:
        summary, _, _ = run_file(args)
        return summary
    except (DataError, OSError) as exc:
        return {"file": args.batch, "error": str(exc)}


def run_many(args: argparse.Namespace, paths: list[str]) -> int:
    """The several-files face of ``--batch``; returns the exit code."""
    if args.out or args.plot:
        raise UsageError("--out and --plot take one --batch file (several were given)")
    jobs = int(args.jobs)
    if jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {jobs}")
    files = expand(paths)
    each = [argparse.Namespace(**{**vars(args), "batch": f, "quiet": True}) for f in files]
    if jobs == 1 or len(files) == 1:
        results = [_one(a) for a in each]
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(files))) as pool:
            results = list(pool.map(_one, each))
    failed = [r for r in results if "error" in r]
    for r in failed:
        print(f"imu-tui: {r['error']}", file=sys.stderr)
    if args.json:
        for r in results:
            print(json.dumps(r))
    else:
        sys.stdout.write(render(results))
    return 1 if failed else 0


def _mean(values: list[float | None]) -> float | None:
    got = [v for v in values if v is not None and math.isfinite(v)]
    return sum(got) / len(got) if got else None


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def render(results: list[dict[str, Any]]) -> str:
    """One row per file: samples, duration, rate, each filter's RMSE against truth
    (mean over the axes; ``-`` without truth columns) and mse_meas, the loop closure
    (ins) and the number of warnings; a failed file's row gives the error."""
    labels: list[str] = []
    for r in results:
        for axis in r.get("results", {}).values():
            labels += [f for f in axis if f not in labels]
    head = ["file", "samples", "duration s", "rate Hz"]
    for f in labels:
        head += [f"{f} rmse_true m/s", f"{f} mse_meas"]
    has_ins = any("ins" in r.get("model", {}) for r in results)
    if has_ins:
        head += [f"{f} closure m" for f in labels]
    head.append("warnings")
    rows = [head]
    for r in results:
        if "error" in r:
            rows.append([str(r["file"]), "error: " + str(r["error"])])
            continue
        row = [str(r["file"]), str(r["samples"]), _fmt(r["duration_s"]), _fmt(r["rate_hz"])]
        for f in labels:
            per = [axis.get(f, {}) for axis in r["results"].values()]
            row += [_fmt(_mean([p.get("rmse_true") for p in per])),
                    _fmt(_mean([p.get("mse_meas") for p in per]))]  # fmt: skip
        if has_ins:
            ins = r["model"].get("ins", {})
            row += [_fmt(ins.get(f, {}).get("loop_closure_m")) for f in labels]
        row.append(str(len(r["warnings"])))
        rows.append(row)
    full = [r for r in rows if len(r) == len(head)]
    widths = [max(len(r[i]) for r in full) for i in range(len(head))]
    widths[0] = max(len(r[0]) for r in rows)
    out = []
    for r in rows:
        if len(r) != len(head):  # a failed file: its name, then why
            out.append(f"{r[0].ljust(widths[0])}  {r[1]}")
            continue
        pairs = enumerate(zip(r, widths, strict=True))
        cells = [c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in pairs]
        out.append("  ".join(cells))
    return "\n".join(line.rstrip() for line in out) + "\n"
