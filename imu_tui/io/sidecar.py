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
