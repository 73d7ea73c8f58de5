"""The HIL runs of the shared-autonomy study: one ``hil.run.run`` per (operator, method), its
per-trial summary, and a (process-pool) loop over the jobs."""

from __future__ import annotations

from typing import Any

import numpy as np

from rtctl.errors import ConfigError
from studies.shared_autonomy.settings import operator_config


def run_kwargs(method: str, model: str, rt_assist: dict | None = None) -> dict[str, Any]:
    """``hil.run.run`` arguments of ``method`` (mode, model, controller overrides);
    ``rt_assist``: the :class:`rtctl.assist.AssistConfig` fields of ``rt-tuned``."""
    from rtctl.assist import AssistConfig
    from rtctl.intent import MaxEntConfig

    if method == "teleop":
        return {"mode": "teleop", "model": None, "controller": None}
    if method == "maxent-frozen":
        return {
            "mode": "maxent",
            "model": None,
            "controller": {"maxent": MaxEntConfig(frozen_state=True)},
        }
    if method == "maxent":
        return {"mode": "maxent", "model": None, "controller": {"maxent": MaxEntConfig()}}
    if method == "rt":
        return {"mode": "rt", "model": model, "controller": None}
    if method == "rt-tuned":
        assist = AssistConfig(**(rt_assist or {}))
        return {"mode": "rt", "model": model, "controller": {"assist": assist}}
    raise ConfigError(f"unknown method {method!r}")


def press_events(buttons: list[list[int]]) -> int:
    """Rising edges of the six buttons (+x, -x, +y, -y, +z, -z) over a trial's ticks; a
    continuous input (a twist per tick) counts the sign of each axis as its button."""
    b = np.sign(np.asarray(buttons, dtype=float)).astype(int).reshape(-1, 3)
    if b.size == 0:
        return 0
    held = np.concatenate([b == 1, b == -1], axis=1)
    prev = np.vstack([np.zeros((1, 6), bool), held[:-1]])
    return int((held & ~prev).sum())


def summarise_run(res: dict, rounds: int, max_trial_s: float = 40.0) -> dict[str, Any]:
    """Per-trial records, per-round path and the run's means (see the package doc, step 4).

    Success (the intended cube grasped) comes first; time, inputs, presses and path are over
    the successful trials only (a wrong grasp is often short: a far cube intended, the near
    one on the same line grasped), path as a round's worth (the mean successful trial's path x
    the trials per round); ``time_penalised_s`` is the mean over every trial with a failure
    costing ``max_trial_s`` [s], the run's time-out (issue 14, defect 4). Without a success
    the over-success means are NaN. On a table with obstacles each trial also has its
    ``collision`` (the arm touched one) and the means the share of trials with one
    (``collisions``), over every trial."""
    trials = []
    for t in res["trials"]:
        rec = {k: t[k] for k in ("round", "goal", "grasped", "success", "time_s", "inputs")}
        rec.update(
            path_m=t["path_m"], straight_m=t["straight_m"], presses=press_events(t["buttons"])
        )
        if "contacts" in t:  # a table with obstacles: the trial's collision (else no key)
            rec["collision"] = bool(t["contacts"]["collision"])
        trials.append(rec)
    per_round = [sum(t["path_m"] for t in trials if t["round"] == r) for r in range(rounds)]
    ok = [t for t in trials if t["success"]]
    per_trial = len(trials) / rounds if rounds else 0.0

    def over_ok(key: str) -> float:
        return float(np.mean([t[key] for t in ok])) if ok else float("nan")

    return {
        "trials": trials,
        "path_per_round_m": per_round,
        "means": {
            "success_rate": float(np.mean([t["success"] for t in trials])),
            "time_s": over_ok("time_s"),
            "inputs": over_ok("inputs"),
            "path_m": over_ok("path_m") * per_trial,
            "presses": over_ok("presses"),
            "time_penalised_s": float(
                np.mean([t["time_s"] if t["success"] else max_trial_s for t in trials])
            ),
            "path_over_straight": float(
                sum(t["path_m"] for t in ok) / sum(t["straight_m"] for t in ok)
            )
            if ok
            else float("nan"),
            **(
                {"collisions": float(np.mean([t["collision"] for t in trials]))}
                if trials and "collision" in trials[0]
                else {}
            ),
        },
    }


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One ``hil.run.run`` of ``job`` (seed, method, rounds, model, calibrated, rt_assist), as a
    summary (:func:`summarise_run`); top level so that a process pool can call it."""
    from hil.run import RunConfig, run

    kw = run_kwargs(job["method"], job["model"], job.get("rt_assist"))
    res = run(
        RunConfig(
            mode=kw["mode"],
            model=kw["model"],
            controller=kw["controller"] or {},
            rounds=job["rounds"],
            seed=job["seed"],
            operator=operator_config(job["seed"], job["calibrated"]),
            record_paths=True,
        )
    ).to_dict()
    return summarise_run(res, job["rounds"])


def make_jobs(seeds, methods_of, rounds, model, calibrated, rt_assist) -> list[dict[str, Any]]:
    """One job (:func:`run_one`'s argument) per seed in ``seeds`` and method in
    ``methods_of(seed)``, all with the same ``rounds``, ``model``, ``calibrated`` and
    ``rt_assist``."""
    return [
        {
            "seed": s,
            "method": m,
            "rounds": rounds,
            "model": model,
            "calibrated": calibrated,
            "rt_assist": rt_assist,
        }
        for s in seeds
        for m in methods_of(s)
    ]
