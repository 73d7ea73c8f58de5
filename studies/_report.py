"""What every study stores next to its numbers: the command, seeds, model hash, wall time."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any


def sha256(path: str | Path) -> str:
    """Hex sha256 of a file (a model's identity in the report)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def provenance(name: str, argv: list[str] | None, wall_s: float, **extra: Any) -> dict[str, Any]:
    """The ``provenance`` block of a study's JSON: command line, machine, git commit, wall time."""
    from benchmarks._machine import machine

    args = list(sys.argv[1:] if argv is None else argv)
    return {
        "command": " ".join(["rtctl", "study", name, *args]),
        "wall_s": round(wall_s, 1),
        "machine": machine(),
        **extra,
    }


def write(out_dir: str | Path, name: str, result: dict, markdown: str) -> tuple[Path, Path]:
    """Write ``study_NAME.json`` and ``study_NAME.md`` under ``out_dir`` (made if missing)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    j, m = out / f"study_{name}.json", out / f"study_{name}.md"
    j.write_text(json.dumps(result, indent=1) + "\n")
    m.write_text(markdown.rstrip() + "\n")
    return j, m
