"""``rtctl study accuracy``: the options and the study's main (see the package doc)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from export import evaluate as ev
from rtctl.argtypes import positive_int
from rtctl.cli_support import with_defaults
from studies import _report
from studies.accuracy.evaluation import run
from studies.accuracy.report import figure, markdown
from studies.accuracy.settings import MAIN_PROTOCOL, QUICK_TRAJECTORIES


def build_parser() -> argparse.ArgumentParser:
    """The study's options (``rtctl study accuracy --help``)."""
    p = argparse.ArgumentParser(
        prog="rtctl study accuracy",
        description=(
            "Reproduce the paper's Table I: ADE/FDE [mm] at protocol t = 8 of RT (most likely, "
            "best of the K = 25 model's modes, best of N samples), the residual LSTM, constant "
            "velocity and zero velocity, on our test split and on the authors'-generator "
            "reference set, the paper's numbers beside ours. Writes OUT/study_accuracy.json and "
            "OUT/study_accuracy.md."
        ),
    )
    p.add_argument(
        "--data",
        default="data/traj100k",
        help="our dataset directory (its fixed 10 %% test split is used) or a .npz file (all "
        "of it is used); default data/traj100k",
    )
    p.add_argument(
        "--reference",
        default="data/authors_generator_200.npz",
        help="reference .npz from the authors' generator, used whole "
        "(default data/authors_generator_200.npz: the authors' 200 trajectories, not shipped; "
        "docs/data-and-training.md says where they come from)",
    )
    p.add_argument(
        "--rt",
        default="models/rt-traj100k/model.pt",
        help="shipped RT checkpoint for the most-likely and best-of-N-samples rows "
        "(default models/rt-traj100k/model.pt, K = 1)",
    )
    p.add_argument(
        "--rt-modes",
        default="models/rt-traj100k-run1",
        help="RT checkpoint with K > 1 latent modes for the best-of-K-modes row, or a training "
        "run directory holding model.pt (default models/rt-traj100k-run1, the paper's K = 25)",
    )
    p.add_argument(
        "--lstm",
        default="models/lstm-traj100k/model.pt",
        help="residual-LSTM checkpoint (default models/lstm-traj100k/model.pt)",
    )
    p.add_argument(
        "--samples", type=positive_int, default=20, help="N of best-of-N samples (default 20)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the RT samples (default 0)")
    p.add_argument(
        "--protocols",
        nargs="+",
        choices=ev.PROTOCOLS,
        default=[MAIN_PROTOCOL],
        help="evaluation protocols (default t8, the paper's; adding t3-7 costs about 5x more)",
    )
    p.add_argument(
        "--out", default="results/studies", help="output directory (default results/studies)"
    )
    p.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"small run for tests: the first {QUICK_TRAJECTORIES} trajectories of each set, "
        "protocol t8 only",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table on stdout")
    return with_defaults(p)


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns 0, or 1 if a row holds a non-finite number. Bad options and
    missing files raise :class:`rtctl.errors.RtctlError` (the CLI prints it in one line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    t0 = time.monotonic()
    result = run(args, argv, t0)
    md = markdown(result)
    j, m = _report.write(args.out, "accuracy", result, md)
    png = figure(result, Path(args.out))
    if not args.quiet:
        sys.stdout.write(
            f"{md}\n\nwrote {j}, {m} and {png} in {result['provenance']['wall_s']} s\n"
        )
    bad = [row["id"] for row in result["rows"] if not _finite(row)]
    if bad:
        sys.stderr.write(f"rtctl study accuracy: non-finite ADE/FDE in rows {bad}\n")
    return 1 if bad else 0


def _finite(row: dict[str, Any]) -> bool:
    return all(
        math.isfinite(v["ade_mm"]) and math.isfinite(v["fde_mm"])
        for per_proto in row["ours"].values()
        for v in per_proto.values()
    )
