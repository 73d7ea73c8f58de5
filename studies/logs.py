"""Measurement logs the studies report but do not re-measure (a calibration, a tuning search),
kept as JSON files under the repository's ``results/``, read when a study assembles its result.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rtctl.errors import DataError

#: The repository's ``results/`` directory (beside this package).
RESULTS = Path(__file__).resolve().parents[1] / "results" / "studies"


def load(name: str, directory: str | Path | None = None) -> dict[str, Any]:
    """The JSON object of the log ``name`` in ``directory`` (default :data:`RESULTS`).

    Raises:
        DataError: the file is missing or not a JSON object, in one line naming the file.
    """
    path = Path(RESULTS if directory is None else directory) / name
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DataError(path, "no such measurement log (restore it from git)") from None
    except OSError as exc:
        raise DataError(path, f"cannot read the measurement log: {exc.strerror}") from None
    try:
        log = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(path, f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(log, dict):
        raise DataError(path, f"expected a JSON object, got {type(log).__name__}")
    return log
