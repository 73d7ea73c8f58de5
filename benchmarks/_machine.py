"""Machine facts stored next to every benchmark figure (``machine`` lives in the installed
``studies`` package, so ``rtctl study`` has it outside the repository root too)."""

from __future__ import annotations

from studies._report import machine

__all__ = ["machine", "save_json"]


def save_json(result: dict, out) -> None:
    """Write a benchmark result to ``out`` (parents made), as every benchmark does."""
    import json
    from pathlib import Path

    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(result, indent=1) + "\n")


def loadavg() -> list[float]:
    """The 1, 5 and 15 minute load averages (a loaded machine's tails are its own, not the
    code's: every latency figure stores them at its start and end)."""
    import os

    return [round(x, 2) for x in os.getloadavg()]
