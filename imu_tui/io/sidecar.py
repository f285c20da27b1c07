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
    uncompressed name's), or {}; an unreadable one (see ``imu_tui.jsonfile``) is
    ignored with a warning."""
    side = sidecar_path(path)
    if not side.is_file() and path.suffix == ".gz":
        side = sidecar_path(path.with_suffix(""))  # rec.csv.gz -> rec.csv.meta.json
    if not side.is_file():
        return {}
    try:
        data = read_json(side, "sidecar")
    except DataError as exc:
        warnings.append(f"sidecar ignored: {exc}")
        return {}
    return data if isinstance(data, dict) else {}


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
