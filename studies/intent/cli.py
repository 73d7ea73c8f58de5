"""``rtctl study intent``: the options and the study's main (see the package doc)."""

from __future__ import annotations

import argparse

from rtctl.argtypes import positive_int
from rtctl.cli_support import with_defaults
from studies.intent.report import markdown
from studies.intent.settings import (
    DEFAULT_MAXENT_INPUT,
    MAXENT_INPUTS,
    QUICK_EPSILONS,
    TUNE_SEED_OFFSET,
)
from studies.intent.study import run_study


def build_parser() -> argparse.ArgumentParser:
    """The study's options (``rtctl study intent --help``)."""
    p = argparse.ArgumentParser(
        prog="rtctl study intent",
        description=(
            "The paper's change-of-intent experiment (Fig. 8(b)): record simulated six-button "
            "teleop trajectories that switch from goal A to goal B (HIL, PyBullet Panda over a "
            "virtual CAN bus), replay them open loop at 10 Hz into RT, RT with recursive fusion "
            "and MaxEnt IOC (state-updating and as released; fed velocities derived from the "
            "replayed positions and, beside, the recorded buttons), and score the argmax goal: "
            "before "
            "the switch under U(-eps, eps) position noise (robustness) and after it "
            "(adaptability). Writes study_intent.json, .md, .png and "
            "study_intent_trajectories.json under --out."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--trajectories",
        type=positive_int,
        default=None,
        help="reported trajectories (default 40; quick 3)",
    )
    p.add_argument(
        "--tune-trajectories",
        type=positive_int,
        default=None,
        help="trajectories for choosing the fusion's forgetting factor (default 20; quick 2)",
    )
    p.add_argument(
        "--noise-seeds",
        type=positive_int,
        default=None,
        help="noise draws per eps (default 20; quick 2)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"first recording seed; noise seed; tuning seeds start at seed + {TUNE_SEED_OFFSET}",
    )
    p.add_argument("--model", default="rt-operators", help="exported RT model")
    p.add_argument(
        "--out", default="results/studies", help="output directory (default results/studies)"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"a smoke run: 3 trajectories, 2 noise draws, eps {QUICK_EPSILONS} (< 1 min)",
    )
    p.add_argument(
        "--maxent-input",
        choices=tuple(MAXENT_INPUTS),
        default=DEFAULT_MAXENT_INPUT,
        help=(
            "which MaxEnt input the paper's claims and the beyond-the-paper goal are judged "
            "against: 'positions' (the spec's protocol: u_t = 0.1 unit(x_{t+1} - x_t) from the "
            "noisy positions) or 'buttons' (the operator's recorded buttons); both are reported"
        ),
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return with_defaults(p)


def main(argv: list[str] | None = None) -> int:
    """``rtctl study intent ARGS``: run the study and write the report under ``--out``."""
    from studies._report import run_and_write

    return run_and_write("intent", build_parser(), run_study, markdown, "study_intent.png", argv)
