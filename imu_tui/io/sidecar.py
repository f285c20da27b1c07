"""The sidecar ``FILE.meta.json`` beside a recording: its name and reading it."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def sidecar_path(path: str | os.PathLike) -> Path:
    """``FILE`` -> ``FILE.meta.json``."""
    p = Path(path)
    return p.with_name(p.name + ".meta.json")


def load_sidecar(path: Path, warnings: list[str]) -> dict[str, Any]:
    """The sidecar dict of ``path`` (``FILE.meta.json``; for ``FILE.gz`` also the
    uncompressed name's), or {}; an unreadable one is ignored with a warning."""
    side = sidecar_path(path)
    if not side.is_file() and path.suffix == ".gz":
        side = sidecar_path(path.with_suffix(""))  # rec.csv.gz -> rec.csv.meta.json
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        warnings.append(f"{side}: sidecar ignored ({exc})")
        return {}
    return data if isinstance(data, dict) else {}
