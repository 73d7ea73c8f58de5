"""From the runs to the study's numbers: per-operator means aggregated across operators, the
paired tests of RT against each baseline, the goal, the calibration ratios, the result's JSON."""

from __future__ import annotations

from typing import Any

import numpy as np

from rtctl.models import resolve_model
from studies.shared_autonomy.settings import (
    GOAL_REDUCTION_PCT,
    METRICS,
    NAME,
    PAPER,
    PAPER_ROW,
    TARGET_RATIO,
)
from studies.stats import EXACT_FLIPS_MAX_N, mean_sd, paired_t, sign_flip_test


def aggregate(operators: list[dict], methods: list[str]) -> dict[str, dict[str, Any]]:
    """Mean ± sd across operators of each method's per-operator means."""
    keys = ("success_rate", *METRICS, "time_penalised_s", "presses", "path_over_straight")
    return {
        m: {k: mean_sd([op["runs"][m]["means"][k] for op in operators]) for k in keys}
        for m in methods
    }


def paired_tests(operators: list[dict], methods: list[str], rt: str) -> dict[str, Any]:
    """RT (``rt``) vs every other method, per metric: mean difference, t, p (t), p (sign flip)."""
    out: dict[str, Any] = {}
    for base in (m for m in methods if m != rt and not m.startswith("rt")):
        out[base] = {}
        for k in METRICS:
            d = np.array(
                [op["runs"][rt]["means"][k] - op["runs"][base]["means"][k] for op in operators]
            )
            out[base][k] = {
                "mean_diff": float(d.mean()),
                **{f"{a}": b for a, b in paired_t(d).items()},
                "p_sign_flip": sign_flip_test(d),
                "sign_flip": "exact" if d.size <= EXACT_FLIPS_MAX_N else "monte-carlo 2^16",
            }
    return out


def relative_change(summary: dict, rt: str, base: str = "teleop") -> dict[str, float]:
    """``100 (rt - base) / base`` of the across-operator means [%] (negative = a reduction)."""
    return {
        k: 100.0 * (summary[rt][k]["mean"] - summary[base][k]["mean"]) / summary[base][k]["mean"]
        for k in METRICS
    }


def paper_relative_change() -> dict[str, float]:
    """The paper's RT vs teleop change [%] per metric."""
    return {k: 100.0 * (PAPER["rt"][k][0] / PAPER["teleop"][k][0] - 1.0) for k in METRICS}


def evaluate_goal(summary: dict, rt: str) -> dict[str, Any]:
    """The goal per metric: >= 20 % below teleop and below both MaxEnt variants' means."""
    rel = relative_change(summary, rt)
    out: dict[str, Any] = {}
    for k in METRICS:
        r = summary[rt][k]["mean"]
        checks = {
            f"reduction_vs_teleop_ge_{GOAL_REDUCTION_PCT:g}pct": -rel[k] >= GOAL_REDUCTION_PCT,
            **{f"below_{b}": r < summary[b][k]["mean"] for b in ("maxent-frozen", "maxent")},
        }
        out[k] = {"met": all(checks.values()), "reduction_pct": -rel[k], **checks}
    out["all_met"] = all(out[k]["met"] for k in METRICS)
    return out


def ratio_stats(runs: list[dict]) -> dict[str, Any]:
    """Teleop path / straight over calibration runs: pooled and mean ± sd across operators."""
    tr = [t for r in runs for t in r["trials"]]
    pooled = sum(t["path_m"] for t in tr) / sum(t["straight_m"] for t in tr)
    per = [r["means"]["path_over_straight"] for r in runs]
    return {
        "pooled": float(pooled),
        **mean_sd(per),
        "success_rate": float(np.mean([t["success"] for t in tr])),
    }


def build_result(
    args, argv, methods, operators, runs, cal_seeds, wall_s, offline: dict[str, dict]
) -> dict[str, Any]:
    """Everything the JSON holds (see the package doc); ``offline``: the ``calibration`` and
    ``tuning`` measurement logs (:func:`settings.calibration_log`, :func:`settings.tuning_log`)."""
    from hil.person.operator import CALIBRATION
    from rtctl.data import sha256_file
    from studies import _report

    summary = aggregate(operators, methods)
    rts = [m for m in methods if m.startswith("rt")]
    cal = {
        "target_ratio": TARGET_RATIO,
        "seeds": cal_seeds,
        "rounds": 1,
        "changes": list(CALIBRATION),
        "offline": offline["calibration"],
        "before": ratio_stats([runs[(s, "teleop", False)] for s in cal_seeds])
        if cal_seeds
        else None,
        "after": ratio_stats([runs[(s, "teleop", True)] for s in cal_seeds]) if cal_seeds else None,
        "reported_teleop": ratio_stats([op["runs"]["teleop"] for op in operators]),
    }
    return {
        "study": NAME,
        "config": {
            "operators": args.operators,
            "rounds": args.rounds,
            "seed": args.seed,
            "model": args.model,
            "quick": args.quick,
            "workers": args.workers,
            "rt_assist": args.rt_assist,
            "operator_seeds": [op["seed"] for op in operators],
            "run_seed": "the operator's seed, for every method (common random numbers)",
        },
        "methods": methods,
        "metrics": {
            "success_rate": "fraction of trials that triggered on the intended cube (first: "
            "the other metrics are over successful trials)",
            "time_s": "per successful trial, time from the first press to the grasp trigger [s]",
            "inputs": "per successful trial, operator ticks (0.1 s) with a button held",
            "path_m": "a round's worth of path: the mean successful trial's grasp-point path "
            "length x 4 trials [m]",
            "time_penalised_s": "per trial, the time with a failure counted as the 40 s "
            "time-out [s]",
            "presses": "per successful trial, rising edges of the six buttons (secondary)",
            "path_over_straight": "over successful trials, sum of paths / sum of straight "
            "lines from home to (cube x, y, 0.095 m)",
            "aggregation": "per-operator means, then mean and sd (ddof 1) across operators",
        },
        "summary": summary,
        "relative_change_vs_teleop_pct": {rt: relative_change(summary, rt) for rt in rts},
        "paper_relative_change_pct": paper_relative_change(),
        "tests": {rt: paired_tests(operators, methods, rt) for rt in rts},
        "goal": {rt: evaluate_goal(summary, rt) for rt in rts},
        "paper": {
            "source": "robot-trajectron.tex, Table II (tab:real); mean, sd over 10 participants",
            "rows": {k: {m: list(v) for m, v in row.items()} for k, row in PAPER.items()},
            "compared_with": PAPER_ROW,
            "relative_change_rt_vs_teleop_pct": paper_relative_change(),
        },
        "calibration": cal,
        "rt_tuning": offline["tuning"],
        "operators": operators,
        "model": {"path": args.model, "sha256": sha256_file(resolve_model(args.model))},
        "provenance": _report.provenance("shared-autonomy", argv, wall_s),
    }
