"""The accuracy study's fixed choices: the paper's Table I, the authors' checkpoint's numbers, the
protocol, the evaluation sets and models, and the table's rows."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: Where the paper's numbers come from.
PAPER_SOURCE = (
    "robot-trajectron.tex, Table I 'The performance comparison in Traj100k' (tab:simulation)"
)

#: Table I as printed, ADE/FDE [mm]: method -> column -> (ADE, FDE), or None where it says "-".
PAPER_TABLE: dict[str, dict[str, tuple[float, float] | None]] = {
    "Vanilla LSTM": {"Best-of-20": None, "Most likely": (136.95, 115.47)},
    "Robot Trajectron": {"Best-of-20": (17.82, 26.97), "Most likely": (30.58, 49.94)},
}

#: The authors' released RT checkpoint on trajectories of the reference run, t = 8, ADE/FDE
#: [mm] (as the reference run's notes give them): evidence that the paper's figures are what their
#: training reaches on this task.
AUTHORS_CHECKPOINT_MM = {"most_likely": (33.7, 62.1), "best_of_25_modes": (22.1, 39.5)}

#: The paper's protocol; ``--protocols`` may add the t in {3..7} one.
MAIN_PROTOCOL = "t8"

#: ``--quick``: evaluate only this many trajectories of each set, protocol t = 8 only.
QUICK_TRAJECTORIES = 60

#: The two evaluation sets: key -> (option, attribute of the parsed arguments).
DATASETS = {"test": ("--data", "data"), "reference": ("--reference", "reference")}

#: The three models: key -> (option, required kind).
MODELS = {"rt": ("--rt", "rt"), "rt_modes": ("--rt-modes", "rt"), "lstm": ("--lstm", "lstm")}


@dataclass(frozen=True)
class Row:
    """One line of the table.

    Attributes:
        id: key in the JSON.
        label: text in the table; ``{K}`` and ``{N}`` are filled in.
        source: ``"rt"``, ``"rt_modes"``, ``"lstm"`` (a key of :data:`MODELS`) or
            ``"baselines"``.
        metric: key of the evaluator's metrics: ``most_likely``, ``best_of_modes`` (for
            ``best_of_{K}_modes``), ``best_of_samples`` (``best_of_{N}_samples``) or a baseline.
        paper: ``(method, column)`` of :data:`PAPER_TABLE` printed beside it, or None.
    """

    id: str
    label: str
    source: str
    metric: str
    paper: tuple[str, str] | None


ROWS = (
    Row(
        "rt_most_likely", "RT most likely", "rt", "most_likely", ("Robot Trajectron", "Most likely")
    ),
    Row(
        "rt_best_of_modes",
        "RT best-of-{K} modes",
        "rt_modes",
        "best_of_modes",
        ("Robot Trajectron", "Best-of-20"),
    ),
    Row(
        "rt_best_of_samples",
        "RT best-of-{N} samples",
        "rt",
        "best_of_samples",
        ("Robot Trajectron", "Best-of-20"),
    ),
    Row(
        "lstm_most_likely", "residual LSTM", "lstm", "most_likely", ("Vanilla LSTM", "Most likely")
    ),
    Row("constant_velocity", "constant velocity", "baselines", "constant_velocity", None),
    Row("zero_velocity", "zero velocity", "baselines", "zero_velocity", None),
)


def paper_entry(row: Row) -> dict[str, Any] | None:
    """The paper's numbers printed beside ``row`` (with the column they come from), or None."""
    if row.paper is None or PAPER_TABLE[row.paper[0]][row.paper[1]] is None:
        return None
    ade, fde = PAPER_TABLE[row.paper[0]][row.paper[1]]
    return {"method": row.paper[0], "column": row.paper[1], "ade_mm": ade, "fde_mm": fde}


def paper_block() -> dict[str, Any]:
    """The paper's Table I for the JSON, as printed (``None`` where it prints "-") [mm]."""

    def mm(v: tuple[float, float] | None) -> dict[str, float] | None:
        return None if v is None else {"ade_mm": v[0], "fde_mm": v[1]}

    return {
        "source": PAPER_SOURCE,
        "protocol": "t = 8 (authors' main.py evaluation; mm = units x 1000/15)",
        "table": {m: {c: mm(v) for c, v in cols.items()} for m, cols in PAPER_TABLE.items()},
        "authors_checkpoint_on_reference_run_mm": {
            k: mm(v) for k, v in AUTHORS_CHECKPOINT_MM.items()
        },
    }
