"""What every study stores next to its numbers: the command, machine, git commit and wall time
(file hashes: :func:`rtctl.data.sha256_file`), and where the JSON and Markdown go."""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any


def machine() -> dict[str, Any]:
    """CPU model, usable cores, Python, UTC date and git commit of this run."""
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return {
        "cpu": cpu,
        "cpus_usable": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": commit,
    }


def provenance(name: str, argv: list[str] | None, wall_s: float, **extra: Any) -> dict[str, Any]:
    """The ``provenance`` block of a study's JSON: command line, machine, git commit, wall time."""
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


def run_and_write(
    name: str,
    parser: argparse.ArgumentParser,
    run_study: Callable[[argparse.Namespace, list[str], float], dict],
    markdown: Callable[[dict], str],
    figure: str,
    argv: list[str] | None,
) -> int:
    """A study's ``main``: parse ``argv`` (default: the command line), run the study, write
    ``study_NAME.json`` and ``.md`` under ``--out`` (:func:`write`), print the markdown and what
    was written (the study's own ``figure`` file among it)."""
    t0 = time.monotonic()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    result = run_study(args, argv, t0)
    j, m = write(args.out, name, result, markdown(result))
    sys.stdout.write(Path(m).read_text())
    sys.stdout.write(f"\nwrote {j}, {m}, {Path(args.out) / figure}\n")
    return 0
