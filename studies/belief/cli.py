"""``python -m studies.belief``: the options and the study's main (see the package doc)."""

from __future__ import annotations

import argparse

from rtctl.argtypes import positive_int
from rtctl.cli_support import with_defaults
from studies.belief.report import markdown
from studies.belief.study import run_study


def build_parser() -> argparse.ArgumentParser:
    """The study's options."""
    p = argparse.ArgumentParser(
        prog="python -m studies.belief",
        description=(
            "Goal beliefs on replayed trials (issue 15): record simulated teleop trials through "
            "the lockstep HIL (cached under --cache), replay the identical inputs through RT's "
            "grid map, RT + goal fusion, MaxEnt IOC and the recursive Bayes filter "
            "(rtctl.belief_filter), fit the filter on tuning seeds only, and score the "
            "evaluation seeds. Writes study_belief.json, .md and study_belief_reliability.png "
            "under --out."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--model", default="rt-operators", help="exported RT model")
    p.add_argument(
        "--out", default="results/studies", help="output directory (default results/studies)"
    )
    p.add_argument("--cache", default="runs/belief_cache", help="recorded runs' cache")
    p.add_argument("--no-cache", action="store_true", help="record without a cache")
    p.add_argument("--workers", type=positive_int, default=1, help="recording processes")
    p.add_argument("--quick", action="store_true", help="a smoke run (3 runs, < 1 min)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return with_defaults(p)


def main(argv: list[str] | None = None) -> int:
    """Run the study and write the report under ``--out``."""
    from studies._report import run_and_write

    figure = "study_belief_reliability.png"
    return run_and_write("belief", build_parser(), run_study, markdown, figure, argv)
