"""``python -m studies.styles``: the options and the study's main (see the package doc)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from hil.person.styles import STYLES, TUNING_SEED
from rtctl.cli_support import with_defaults
from studies.jobs import run_jobs
from studies.styles.tuning import run_one, summarize_style


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m studies.styles",
        description="Tune and report the benchmark's operator styles: teleop lockstep runs "
        "of every style on the tuning seeds (studies/styles).",
    )
    ap.add_argument("--seeds", type=int, default=5, help="tuning seeds per style (default 5)")
    ap.add_argument(
        "--first-seed", type=int, default=TUNING_SEED, help=f"first seed (default {TUNING_SEED})"
    )
    ap.add_argument("--styles", nargs="+", choices=STYLES, default=list(STYLES))
    ap.add_argument("--rounds", type=int, default=1, help="rounds per run (default 1)")
    ap.add_argument("--max-trial-s", type=float, default=40.0, help="trial time-out [s]")
    ap.add_argument("--workers", type=int, default=1, help="processes (spawn pool; default 1)")
    ap.add_argument("--out", default="results/data/operator_styles.json", help="the JSON written")
    return with_defaults(ap)


def main(argv: list[str] | None = None) -> int:
    """``python -m studies.styles``: every style's teleop figures on the tuning seeds (the
    package doc), printed and written to ``--out``."""
    args = _parser().parse_args(argv)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    jobs = [
        {"style": s, "seed": seed, "rounds": args.rounds, "max_trial_s": args.max_trial_s}
        for s in args.styles
        for seed in seeds
    ]
    t0 = time.monotonic()
    results = run_jobs(run_one, jobs, args.workers, "operator styles", "style")
    per_style: dict[str, list[dict[str, Any]]] = {s: [] for s in args.styles}
    for job, trials in zip(jobs, results, strict=True):
        per_style[job["style"]].extend(trials)
    figures = {s: summarize_style(t, args.max_trial_s) for s, t in per_style.items()}
    cmd = "python -m studies.styles" + "".join(
        f" {a}" for a in (sys.argv[1:] if argv is None else argv)
    )
    out = {
        "command": cmd,
        "mode": "teleop",
        "seeds": seeds,
        "rounds": args.rounds,
        "max_trial_s": args.max_trial_s,
        "workers": args.workers,
        "styles": figures,
        "wall_s": round(time.monotonic() - t0, 1),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    w = sys.stdout.write
    w(f"operator styles, teleop, seeds {seeds[0]}..{seeds[-1]}, {args.rounds} round(s) each\n")
    w(f"{'style':12s} {'success':>8s} {'time s':>7s} {'path/str':>9s} {'inputs':>7s}\n")
    for s, f in figures.items():
        w(
            f"{s:12s} {_fmt(f['success_rate'], '8.0%')} {_fmt(f['time_s_mean'], '7.2f')} "
            f"{_fmt(f['path_over_straight'], '9.3f')} {_fmt(f['inputs_mean'], '7.1f')}\n"
        )
    w(f"wrote {args.out} ({out['wall_s']} s)\n")
    return 0
