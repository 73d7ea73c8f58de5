"""Operator styles for the shared-autonomy benchmark: seeded parameter sets of :mod:`hil.operator`.

Each style is a kind of user; :func:`style_config` gives the participant of an operator seed in
that style, an :class:`hil.operator.OperatorConfig`. Every style starts from the calibrated
six-button participant of the seed (``OperatorConfig.draw(default_rng([seed, 1]))``, as
``hil.run`` and the shared-autonomy study draw it: its dead band, perception noise, slips and
pauses) and changes what makes the style, with the style's own draws from
``default_rng([seed, 1, 1 + STYLES.index(style)])``, so the same seed is "the same person" in
every style and the styles' draws never overlap. Ranges are uniform, per participant.

==============  ===========================================================================
style           what it models (parameters, units)
==============  ===========================================================================
six_button      the calibrated six-button operator, exactly ``OperatorConfig.draw``
continuous      a joystick / SpaceMouse: a float twist [m/s] toward the aim point
                (``input="twist"``, a new decision every 0.1 s tick), top speed U(0.085, 0.115)
                m/s (the controller caps it at v_max = 0.1), slowing within U(0.05, 0.12) m,
                direction noise sd U(0.1, 0.3) correlated over U(0.3, 1.0) s
noisy           a noisily rational presser: Boltzmann policy over the 26 directions with
                beta U(2.5, 4) (the default operator's is 10), perception noise sd x U(1.5, 2.5)
laggy           Reddy et al. 2018's laggy pilot: repeats its last command with probability
                p_repeat U(0.75, 0.9) each 0.1 s tick
single_axis     one button at a time, the axis with the largest weighted error first (greedy,
                multi_prob = 0)
hesitant        stops before most new presses: with p_hesitate U(0.5, 0.9) it first releases
                everything for 2 to U{4..8} ticks (0.1 s each) and re-aims on a fresh look;
                pauses p_pause U(0.05, 0.1) per decision
switch          changes its mind once per trial, between 20 % and 80 % of the way, after a
                latency of lo..lo+2 ticks, lo U{2..4} (run with ``RunConfig(switch=True)``,
                which draws the new goal)
==============  ===========================================================================

``python -m hil.styles`` (:func:`main`) tunes and reports them: teleop lockstep runs of every
style on the tuning seeds 3000.. (disjoint from the reported seeds 0..999, the operator
calibration seeds 1000.. and the RT tuning seeds 2000..), written to
``results/operator_styles.json``. Time per trial is from the first non-zero input to the grasp
trigger, inputs the 0.1 s ticks with a non-zero input (a button held, the stick pushed),
both from the operator's recorded ticks (the same figures the trial books count from the
``Buttons`` and ``Twist`` frames), and
path / straight is summed over successful trials, as :func:`hil.trial.summarize` does.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hil.operator import OperatorConfig
from hil.twist_operator import TwistConfig
from rtctl.data import OPERATOR_STYLES
from rtctl.errors import ConfigError

#: The styles, in the benchmark's order: the operator data's style codes
#: (:data:`rtctl.data.OPERATOR_STYLES`, the one list of them).
STYLES: tuple[str, ...] = OPERATOR_STYLES
#: First tuning seed of ``python -m hil.styles`` (module doc).
TUNING_SEED = 3000


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _continuous(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    hand = TwistConfig(
        speed=_u(rng, 0.085, 0.115),
        min_speed=0.01,
        slow_radius=_u(rng, 0.05, 0.12),
        noise=_u(rng, 0.1, 0.3),
        noise_tau_s=_u(rng, 0.3, 1.0),
    )
    return replace(base, input="twist", decide_every=(1, 1), twist=hand)


def _noisy(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    k = _u(rng, 1.5, 2.5)
    return replace(base, policy="boltzmann", beta=_u(rng, 2.5, 4.0), sigma0=base.sigma0 * k)


def _laggy(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, p_repeat=_u(rng, 0.75, 0.9))


def _single_axis(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, policy="greedy", multi_prob=0.0)


def _hesitant(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    hi = int(rng.integers(4, 9))
    return replace(
        base,
        p_hesitate=_u(rng, 0.5, 0.9),
        hesitate_ticks=(2, hi),
        p_pause=_u(rng, 0.05, 0.1),
    )


def _switch(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    lo = int(rng.integers(2, 5))
    return replace(base, switch_fraction=(0.2, 0.8), switch_latency=(lo, lo + 2))


_MAKE: dict[str, Callable[[OperatorConfig, np.random.Generator], OperatorConfig]] = {
    "continuous": _continuous,
    "noisy": _noisy,
    "laggy": _laggy,
    "single_axis": _single_axis,
    "hesitant": _hesitant,
    "switch": _switch,
}


def style_config(name: str, seed: int) -> OperatorConfig:
    """The participant of operator seed ``seed`` in style ``name`` (one of :data:`STYLES`;
    module doc). ``six_button`` is exactly ``OperatorConfig.draw(default_rng([seed, 1]))``.

    Raises:
        ConfigError: ``name`` is not a style.
    """
    if name not in STYLES:
        raise ConfigError(f"operator style {name!r}; expected one of {', '.join(STYLES)}")
    base = OperatorConfig.draw(np.random.default_rng([seed, 1]))
    if name == "six_button":
        return base
    return _MAKE[name](base, np.random.default_rng([seed, 1, 1 + STYLES.index(name)]))


# -- tuning and reporting -----------------------------------------------------------------------
def trial_figures(trial: dict[str, Any], every: int, rate_hz: float) -> dict[str, Any]:
    """One recorded trial (a :class:`hil.trial.Trial` as a dict, with ``buttons``): success,
    time [s] from the first non-zero input to the end, inputs (ticks with a non-zero input),
    path and straight line [m]. ``every``: control cycles per 0.1 s operator tick."""
    ticks = np.asarray(trial["buttons"] or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    moving = np.flatnonzero(np.any(ticks != 0, axis=1))
    first = int(moving[0]) * every if len(moving) else 0
    return {
        "success": bool(trial["success"]),
        "time_s": (trial["steps"] - first) / rate_hz,
        "inputs": int(len(moving)),
        "path_m": float(trial["path_m"]),
        "straight_m": float(trial["straight_m"]),
    }


def run_one(job: dict[str, Any]) -> list[dict[str, Any]]:
    """The teleop lockstep run of ``job`` (``style``, ``seed``, ``rounds``, ``max_trial_s``):
    :func:`trial_figures` per trial (a spawn pool's worker function)."""
    from hil.run import RunConfig, run
    from rtctl.features import steps_per_tick

    style, seed = job["style"], job["seed"]
    cfg = RunConfig(
        mode="teleop",
        model=None,
        operator=style_config(style, seed),
        switch=style == "switch",
        rounds=job["rounds"],
        seed=seed,
        max_trial_s=job["max_trial_s"],
        record_paths=True,
    )
    report = run(cfg).to_dict()
    every = steps_per_tick(cfg.rate_hz)
    return [trial_figures(t, every, cfg.rate_hz) for t in report["trials"]]


def summarize_style(trials: list[dict[str, Any]], max_trial_s: float) -> dict[str, Any]:
    """A style's figures over its trials: success rate, mean time, inputs and path / straight
    over the successful trials, and mean time with a failure costing ``max_trial_s``."""
    ok = [t for t in trials if t["success"]]

    def mean(key: str) -> float | None:
        return float(np.mean([t[key] for t in ok])) if ok else None

    cost = [t["time_s"] if t["success"] else max_trial_s for t in trials]
    return {
        "trials": len(trials),
        "success_rate": len(ok) / len(trials) if trials else None,
        "time_s_mean": mean("time_s"),
        "time_s_mean_failure_as_timeout": float(np.mean(cost)) if trials else None,
        "inputs_mean": mean("inputs"),
        "path_over_straight": (
            float(sum(t["path_m"] for t in ok) / sum(t["straight_m"] for t in ok)) if ok else None
        ),
    }


def run_jobs(jobs: list[dict[str, Any]], workers: int) -> list[list[dict[str, Any]]]:
    """:func:`run_one` over ``jobs`` in order (a spawn pool when ``workers > 1``) with a
    progress bar; the results do not depend on ``workers`` (every run is seeded)."""
    from rtctl.progress import Progress

    bar = Progress(len(jobs), desc="operator styles", unit="run")
    out: list[list[dict[str, Any]]] = []
    try:
        if workers <= 1:
            for job in jobs:
                out.append(run_one(job))
                bar.update(extra=f"done {job['style']} seed {job['seed']}")
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(workers) as pool:
                for job, r in zip(jobs, pool.imap(run_one, jobs, chunksize=1), strict=True):
                    out.append(r)
                    bar.update(extra=f"done {job['style']} seed {job['seed']}")
    finally:
        bar.close()
    return out


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m hil.styles",
        description="Tune and report the benchmark's operator styles: teleop lockstep runs "
        "of every style on the tuning seeds (hil/styles.py).",
    )
    ap.add_argument("--seeds", type=int, default=5, help="tuning seeds per style (default 5)")
    ap.add_argument(
        "--first-seed", type=int, default=TUNING_SEED, help=f"first seed (default {TUNING_SEED})"
    )
    ap.add_argument("--styles", nargs="+", choices=STYLES, default=list(STYLES))
    ap.add_argument("--rounds", type=int, default=1, help="rounds per run (default 1)")
    ap.add_argument("--max-trial-s", type=float, default=40.0, help="trial time-out [s]")
    ap.add_argument("--workers", type=int, default=1, help="processes (spawn pool; default 1)")
    ap.add_argument("--out", default="results/operator_styles.json", help="the JSON written")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.styles``: every style's teleop figures on the tuning seeds (module
    doc), printed and written to ``--out``."""
    args = _parser().parse_args(argv)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    jobs = [
        {"style": s, "seed": seed, "rounds": args.rounds, "max_trial_s": args.max_trial_s}
        for s in args.styles
        for seed in seeds
    ]
    t0 = time.monotonic()
    results = run_jobs(jobs, args.workers)
    per_style: dict[str, list[dict[str, Any]]] = {s: [] for s in args.styles}
    for job, trials in zip(jobs, results, strict=True):
        per_style[job["style"]].extend(trials)
    figures = {s: summarize_style(t, args.max_trial_s) for s, t in per_style.items()}
    cmd = "python -m hil.styles" + "".join(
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


if __name__ == "__main__":
    raise SystemExit(main())
