"""The style study's runs: each style's teleop lockstep runs on the tuning seeds, and the
figures of a trial and a style.

Time per trial is from the first non-zero input to the grasp trigger, inputs the 0.1 s ticks
with a non-zero input (a button held, the stick pushed), both from the operator's recorded
ticks (the same figures the trial books count from the ``Buttons`` and ``Twist`` frames), and
path / straight is summed over successful trials, as :func:`hil.nodes.trial.summarize` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hil.person.styles import style_config
from hil.run import RunConfig, run
from rtctl.features import steps_per_tick


def trial_figures(trial: dict[str, Any], every: int, rate_hz: float) -> dict[str, Any]:
    """One recorded trial (a :class:`hil.nodes.trial.Trial` as a dict, with ``buttons``): success,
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
