"""The sidecar ``FILE.meta.json`` beside a recording: its name and reading it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from imu_tui.errors import DataError
from imu_tui.jsonfile import read_json


def sidecar_path(path: str | os.PathLike) -> Path:
    """``FILE`` -> ``FILE.meta.json``."""
    p = Path(path)
    return p.with_name(p.name + ".meta.json")


def load_sidecar(path: Path, warnings: list[str]) -> dict[str, Any]:
    """The sidecar dict of ``path`` (``FILE.meta.json``; for ``FILE.gz`` also the
    uncompressed name's), or {}. A bad one gets one warning naming it and what is
    wrong: unreadable (see ``imu_tui.jsonfile``), not a regular file (a directory of
    that name), not a JSON object: ignored; ``gaps`` entries that are not what
    ``RecordingWriter`` writes: those entries dropped (``check_gaps``)."""
    side = sidecar_path(path)
    if not os.path.lexists(side) and path.suffix == ".gz":
        side = sidecar_path(path.with_suffix(""))  # rec.csv.gz -> rec.csv.meta.json
    if not os.path.lexists(side):
        return {}
    try:
        data = read_json(side, "sidecar")
    except DataError as exc:
        warnings.append(f"sidecar ignored: {exc}")
        return {}
    if not isinstance(data, dict):
        warnings.append(f"sidecar ignored: {side}: not a JSON object ({_kind(data)} at the top)")
        return {}
    problem = check_gaps(data)
    if problem:
        warnings.append(f"sidecar {side}: {problem}")
    return data


_KINDS = {"int": "an integer", "float": "a number", "str": "a string", "list": "a list",
          "bool": "a boolean", "NoneType": "null", "dict": "an object"}  # fmt: skip


def _kind(value: Any) -> str:
    """``a list``, ``an integer``...: what a JSON value is, for a message."""
    return _KINDS.get(type(value).__name__, type(value).__name__)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _gap_problem(g: Any) -> str | None:
    """What makes ``g`` no gap entry of ``RecordingWriter`` (``row`` >= 0 and ``line``
    >= 1 integers, ``duration_s`` a finite number >= 0), or None."""
    if not isinstance(g, dict):
        return f"is {_kind(g)}, not an object"
    for key in ("row", "line"):
        if not _is_int(g.get(key)) or g[key] < (0 if key == "row" else 1):
            return f"has no integer {key!r}" + (f" (got {g[key]!r})" if key in g else "")
    d = g.get("duration_s")
    if not (isinstance(d, int | float) and not isinstance(d, bool) and 0 <= d < float("inf")):
        return "has no number 'duration_s' >= 0" + (f" (got {d!r})" if "duration_s" in g else "")
    return None


def check_gaps(meta: dict[str, Any]) -> str | None:
    """Keep only well-formed ``gaps`` entries in ``meta`` (in place); what was wrong with
    the first bad one and how many were dropped, or None when all are good."""
    if "gaps" not in meta:
        return None
    gaps = meta["gaps"]
    if not isinstance(gaps, list):
        del meta["gaps"]
        return f"'gaps' is {_kind(gaps)}, not a list: ignored"
    bad = [(i, p) for i, g in enumerate(gaps) if (p := _gap_problem(g)) is not None]
    if not bad:
        return None
    meta["gaps"] = [g for g in gaps if _gap_problem(g) is None]
    i, problem = bad[0]
    return f"gaps[{i}] {problem}: {len(bad)} of {len(gaps)} gap entries ignored"


def gap_note(meta: dict[str, Any], where: str) -> str | None:
    """A warning for the gaps a recording's sidecar marks (``RecordingWriter``:
    ``gaps``, ``gaps_total``, ``gaps_s``), or None; entries that are not what the
    writer writes are ignored (a sidecar is only a hint)."""
    gaps = meta.get("gaps")
    if not isinstance(gaps, list) or not gaps:
        return None
    good = [
        g
        for g in gaps
        if isinstance(g, dict)
        and isinstance(g.get("duration_s"), int | float)
        and isinstance(g.get("line"), int)
    ]
    if not good:
        return None
    total = meta.get("gaps_total")
    count = total if isinstance(total, int) and total >= len(good) else len(good)
    reconnects = sum(g.get("reason") == "reconnect" for g in good)
    longest = max(good, key=lambda g: g["duration_s"])
    return (
        f"{where}:{longest['line']}: the recording marks {count} gap(s) "
        f"({reconnects} after a reconnect), longest {float(longest['duration_s']):.6g} s "
        "before this line"
    )
