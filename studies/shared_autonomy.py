"""Shared-autonomy study (the paper's Table II) with simulated operators.

    rtctl study shared-autonomy [--operators 10] [--rounds 3] [--seed 0] [--quick]

Protocol (specs/shared-control.md §3.1, §4; every choice below is also written into
``study_shared_autonomy.json``):

1. **Participants.** Operator ``i`` (``i = 0 .. --operators - 1``) has the seed ``--seed + i``:
   its parameters are ``hil.operator.OperatorConfig.draw(default_rng([seed, 1]))`` (what
   ``hil.run.run(seed=seed)`` draws by itself) and every one of its runs uses the run seed
   ``seed``, so the four methods see the same first-round cube order (common random numbers;
   the operator's noise draws diverge as soon as the robot moves differently).
2. **Methods**, in an order drawn per operator from ``default_rng([seed, 2])`` (recorded; the
   simulated operator neither learns nor tires, so the order cannot change its numbers):
   ``teleop``; ``maxent-frozen`` (the MaxEnt-IOC baseline as the authors released it, whose
   predictor state never leaves the start pose, ``MaxEntConfig(frozen_state=True)``: the row the
   paper ran); ``maxent`` (state-updating, ``MaxEntConfig()``); ``rt`` (Robot Trajectron with the
   exported ``--model``, the controller's defaults). Optionally ``rt-tuned`` (``--rt-assist``):
   RT with other :class:`rtctl.assist.AssistConfig` values, to be chosen on the tuning operators
   (seeds ``TUNE_SEED0 ..``), never on the reported ones. The search this study's author ran
   there (:data:`TUNING_LOG`) found no setting better than the defaults, so none is run by
   default.
3. **Runs.** ``hil.run.run(mode, rounds=--rounds, seed)``: the lockstep HIL harness (operator
   tick 0.1 s, controller and robot at 250 Hz over the virtual CAN bus). A round is 4 trials (all
   4 cubes of ``rtctl.config.PAPER_CUBES``, seeded order), each from home.
4. **Metrics** (§3.1, §5.6): ``time_s`` = per-trial time from the first press to the grasp
   trigger [s]; ``inputs`` = per-trial operator ticks (0.1 s) with a button held; ``path_m`` =
   per-round sum over the 4 trials of the grasp point's path length [m]; also the success rate
   (the intended cube triggered), press events per trial (rising edges of the six buttons) and
   path / straight-line distance. Every trial counts, failed ones included. Per operator the
   mean over its trials (rounds for ``path_m``), then mean and sample sd (ddof 1) across
   operators, as the paper reports.
5. **Tests**, RT vs each baseline, paired across operators on the per-operator means: an exact
   two-sided sign-flip permutation test (all ``2^n`` sign patterns of the differences for
   ``n <= 16``; a seeded Monte-Carlo of ``2^16`` patterns above) and the paired t statistic
   (numpy; its two-sided p from ``scipy.stats.t`` when scipy is importable, else ``None``).
6. **Calibration check.** The operator model was calibrated (teleop path / straight ≈ 1.35, the
   paper's teleop row) on operators with seeds ``CAL_SEED0 ..``, disjoint from the reported
   ones; the study re-measures teleop on them with the calibrated draw and with
   ``OperatorConfig.draw_uncalibrated`` (the model before calibration).
7. **Goal** (stated per metric): RT reduces the metric by >= 20 % against teleop and its mean
   is below both MaxEnt variants' means.

Outputs under ``--out``: ``study_shared_autonomy.json`` (everything), ``.md`` (the table beside
the paper's) and ``.png`` (a Table II bar chart).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.errors import ConfigError

NAME = "shared_autonomy"
METHODS = ("teleop", "maxent-frozen", "maxent", "rt")
METRICS = ("time_s", "inputs", "path_m")
METRIC_LABEL = {
    "time_s": "time per trial [s]",
    "inputs": "inputs per trial",
    "path_m": "path per round [m]",
}
#: First seed of the calibration operators (the reported ones must not reach it).
CAL_SEED0 = 1000
#: First seed of the operators any RT tuning may look at (disjoint from both).
TUNE_SEED0 = 2000
#: The paper's Table II (robot-trajectron.tex, ``\\label{tab:real}``): mean, sd over 10 people.
PAPER: dict[str, dict[str, tuple[float, float]]] = {
    "teleop": {"time_s": (9.36, 0.71), "inputs": (41.8, 2.8), "path_m": (2.452, 0.246)},
    "maxent": {"time_s": (7.24, 0.33), "inputs": (33.8, 1.2), "path_m": (2.007, 0.060)},
    "rt": {"time_s": (7.17, 0.43), "inputs": (33.8, 1.3), "path_m": (1.981, 0.092)},
}
#: Which paper row each of our methods is compared with (the paper ran MaxEnt as released).
PAPER_ROW = {"teleop": "teleop", "maxent-frozen": "maxent", "rt": "rt", "rt-tuned": "rt"}
#: The straight-line sum per round the paper's ratio uses (home to each cube, spec §3.1) [m].
PAPER_STRAIGHT_M = 1.82
TARGET_RATIO = 1.35
GOAL_REDUCTION_PCT = 20.0
EXACT_FLIPS_MAX_N = 16
#: The offline calibration (hil/operator.py): teleop path / straight, pooled over the trials of
#: operators 1000-1009, one round each, ``OperatorConfig.draw`` variants.
CALIBRATION_LOG = {
    "seeds": list(range(CAL_SEED0, CAL_SEED0 + 10)),
    "rounds": 1,
    "measured": {
        "before (spec's proposals, draw_uncalibrated)": 1.585,
        "mechanisms only (multi_prob U(0.2, 0.8))": 1.374,
        "mechanisms, multi_prob U(0.6, 1.0)": 1.342,
        "mechanisms, multi_prob U(0.4, 1.0) (chosen: the wider spread of styles)": 1.336,
    },
    "diagnosis (old model; seeds 1000-1005, the three idealised rows 1000-1002)": {
        "all multi-axis": 1.531,
        "all single-axis (greedy)": 1.635,
        "no perception noise": 1.492,
        "multi-axis, no noise, no delay, no slips or pauses": 1.084,
        "the same with the reaction delay": 1.167,
        "greedy, no noise, no delay, no slips or pauses": 1.415,
    },
}


#: The search for a better RT setting, on the tuning operators only (seeds 2000-2009, one round
#: each, calibrated operators; per-operator means, then the mean over the 10): time per trial
#: [s], inputs per trial, path per round [m], success rate. No setting beat the defaults on all
#: three metrics without losing success (a wrong cube grasped), so no tuned variant is reported.
TUNING_LOG: dict[str, Any] = {
    "seeds": list(range(TUNE_SEED0, TUNE_SEED0 + 10)),
    "rounds": 1,
    "columns": ["time_s", "inputs", "path_m", "success_rate"],
    "baselines": {
        "teleop": [6.83, 65.2, 2.435, 1.00],
        "maxent-frozen": [5.29, 51.0, 1.894, 1.00],
        "maxent": [5.26, 50.5, 1.874, 1.00],
    },
    "rt": {
        "defaults (gamma 1.3, grid map, predict_every 2, w_g floor 0.1, tff_point 4, "
        "w_tr_max 0.7)": [5.54, 52.4, 1.944, 1.00],
        "gamma 0.8": [5.74, 54.1, 2.009, 1.00],
        "gamma 1.6": [5.82, 55.5, 2.055, 0.93],
        "gamma 2.0": [5.52, 52.8, 1.953, 0.88],
        "gamma 3.0": [5.48, 52.5, 1.946, 0.85],
        "analytic (normalised) goal probabilities, gamma 0.3": [5.76, 54.0, 2.003, 0.97],
        "analytic (normalised) goal probabilities, gamma 0.5": [5.36, 51.0, 1.890, 0.82],
        "analytic (normalised) goal probabilities, gamma 1.0": [5.22, 49.9, 1.835, 0.85],
        "predict_every 1 (no decimation)": [5.63, 54.3, 2.011, 1.00],
        "predict_every 3": [5.58, 53.9, 1.999, 1.00],
        "goal_modes all": [5.54, 52.4, 1.944, 1.00],
        "w_g floor 0.2": [5.47, 52.2, 1.932, 0.97],
        "w_g floor 0.3": [5.63, 53.8, 1.990, 0.93],
        "tff_point 1 (the paper's first point)": [5.61, 54.1, 2.005, 0.95],
        "tff_point 8": [5.72, 54.6, 2.024, 0.97],
        "w_tr_max 0.4": [5.55, 53.0, 1.969, 1.00],
    },
    "findings": [
        "RT's goal belief (the authors' grid map on the 0.12 m plane, unnormalised) peaks at "
        "0.25-0.30, so w_g = 1.3 p_max stays <= 0.4; it is often confidently wrong early (the "
        "predicted path of a diagonal press from home crosses the plane near the cube along that "
        "diagonal, e.g. seed 2001's first trial believed cube 3 for 1.8 s while heading for cube "
        "0) and sometimes collapses to ~0 for every cube mid-reach (w_g back at its 0.1 floor).",
        "Every setting that strengthens the goal field (gamma >= 1.6, normalised probabilities, "
        "a higher floor, the first predicted point) shortens some reaches but pulls others onto "
        "the wrong cube: success falls to 82-97 %. Weaker (gamma 0.8) loses the help.",
        "Decimation: predicting every tick or every 3rd is worse than the authors' every 2nd.",
        "MaxEnt's help has a fixed strength, whatever its confidence: the user's command is "
        "bisected with an equally long pull toward the belief-weighted cubes, which from home "
        "points mostly down, as does the straight line to every cube (0.39 m down vs 0.1-0.3 m "
        "sideways); a frozen "
        "(near-uniform) belief is never confidently wrong, so the released baseline is as good "
        "as the state-updating one here.",
        "History rate is not a controller option: the controller samples the history every "
        "0.1 s, pauses included, where the authors' loop only samples active iterations.",
    ],
}


# --------------------------------------------------------------------------- statistics


def sign_flip_test(d: np.ndarray, max_exact: int = EXACT_FLIPS_MAX_N, seed: int = 0) -> float:
    """Two-sided paired sign-flip permutation p-value of the differences ``d (n,)``.

    Under H0 (no difference) every sign pattern of ``d`` is equally likely; the p-value is the
    fraction of patterns whose ``|sum|`` reaches the observed ``|sum(d)|`` (ties included, with a
    relative tolerance of 1e-9). Exact over all ``2^n`` patterns for ``n <= max_exact``, else a
    seeded Monte Carlo over ``2^max_exact`` patterns (the observed one included).
    """
    d = np.asarray(d, dtype=np.float64)
    n = d.size
    if n == 0:
        return float("nan")
    if n <= max_exact:
        bits = (np.arange(2**n)[:, None] >> np.arange(n)) & 1
    else:
        rng = np.random.default_rng(seed)
        bits = np.vstack([np.zeros((1, n), int), rng.integers(0, 2, (2**max_exact - 1, n))])
    sums = np.abs((1 - 2 * bits) @ d)
    obs = abs(float(d.sum()))
    return float(np.mean(sums >= obs - 1e-9 * max(1.0, obs)))


def paired_t(d: np.ndarray) -> dict[str, float | None]:
    """Paired t statistic of the differences ``d (n,)``: ``mean / (sd / sqrt(n))``, its degrees
    of freedom and, when scipy is importable, its two-sided p-value (else ``None``)."""
    d = np.asarray(d, dtype=np.float64)
    n = d.size
    sd = float(d.std(ddof=1)) if n > 1 else float("nan")
    if n < 2 or not sd > 0:
        return {"t": None, "df": n - 1, "p": None}
    t = float(d.mean() / (sd / math.sqrt(n)))
    try:
        from scipy import stats
    except ImportError:
        p = None
    else:
        p = float(2 * stats.t.sf(abs(t), n - 1))
    return {"t": t, "df": n - 1, "p": p}


def mean_sd(values: list[float]) -> dict[str, Any]:
    """Mean and sample sd (ddof 1; 0 for one value) of ``values``, with n and the values."""
    v = np.asarray(values, dtype=np.float64)
    return {
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "n": int(v.size),
        "values": [float(x) for x in v],
    }


# --------------------------------------------------------------------------- seeds and runs


def operator_config(seed: int, calibrated: bool = True):
    """The participant of ``seed`` (as ``hil.run.run(seed=seed)`` draws it)."""
    from hil.operator import OperatorConfig

    rng = np.random.default_rng([seed, 1])
    return OperatorConfig.draw(rng) if calibrated else OperatorConfig.draw_uncalibrated(rng)


def method_order(seed: int, methods: tuple[str, ...]) -> list[str]:
    """The operator's randomised order of ``methods`` (seeded by ``[seed, 2]``)."""
    perm = np.random.default_rng([seed, 2]).permutation(len(methods))
    return [methods[int(i)] for i in perm]


def run_kwargs(method: str, model: str, rt_assist: dict | None = None) -> dict[str, Any]:
    """``hil.run.run`` arguments of ``method`` (mode, model, controller overrides);
    ``rt_assist``: the :class:`rtctl.assist.AssistConfig` fields of ``rt-tuned``."""
    from rtctl.assist import AssistConfig
    from rtctl.intent import MaxEntConfig

    if method == "teleop":
        return {"mode": "teleop", "model": None, "controller": None}
    if method == "maxent-frozen":
        return {"mode": "maxent", "model": None, "controller": {"maxent": MaxEntConfig(True)}}
    if method == "maxent":
        return {"mode": "maxent", "model": None, "controller": {"maxent": MaxEntConfig()}}
    if method == "rt":
        return {"mode": "rt", "model": model, "controller": None}
    if method == "rt-tuned":
        assist = AssistConfig(**(rt_assist or {}))
        return {"mode": "rt", "model": model, "controller": {"assist": assist}}
    raise ConfigError(f"unknown method {method!r}")


def press_events(buttons: list[list[int]]) -> int:
    """Rising edges of the six buttons (+x, -x, +y, -y, +z, -z) over a trial's ticks."""
    b = np.asarray(buttons, dtype=int).reshape(-1, 3)
    if b.size == 0:
        return 0
    held = np.concatenate([b == 1, b == -1], axis=1)
    prev = np.vstack([np.zeros((1, 6), bool), held[:-1]])
    return int((held & ~prev).sum())


def summarise_run(res: dict, rounds: int) -> dict[str, Any]:
    """Per-trial records, per-round path and the run's means (see the module doc, step 4)."""
    trials = []
    for t in res["trials"]:
        rec = {k: t[k] for k in ("round", "goal", "grasped", "success", "time_s", "inputs")}
        rec.update(
            path_m=t["path_m"], straight_m=t["straight_m"], presses=press_events(t["buttons"])
        )
        trials.append(rec)
    per_round = [sum(t["path_m"] for t in trials if t["round"] == r) for r in range(rounds)]
    straight = sum(t["straight_m"] for t in trials)
    return {
        "trials": trials,
        "path_per_round_m": per_round,
        "means": {
            "time_s": float(np.mean([t["time_s"] for t in trials])),
            "inputs": float(np.mean([t["inputs"] for t in trials])),
            "path_m": float(np.mean(per_round)),
            "presses": float(np.mean([t["presses"] for t in trials])),
            "success_rate": float(np.mean([t["success"] for t in trials])),
            "path_over_straight": float(sum(t["path_m"] for t in trials) / straight),
        },
    }


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One ``hil.run.run`` of ``job`` (seed, method, rounds, model, calibrated, rt_assist), as a
    summary (:func:`summarise_run`); top level so that a process pool can call it."""
    from hil.run import run

    cfg = operator_config(job["seed"], job["calibrated"])
    res = run(
        **run_kwargs(job["method"], job["model"], job.get("rt_assist")),
        rounds=job["rounds"],
        seed=job["seed"],
        operator_cfg=cfg,
        progress=False,
        record_paths=True,
    )
    return summarise_run(res, job["rounds"])


def run_jobs(jobs: list[dict[str, Any]], workers: int, desc: str) -> list[dict[str, Any]]:
    """:func:`run_one` over ``jobs`` (in order; a spawn pool when ``workers > 1``), with a
    progress bar over runs. The results do not depend on ``workers``: every run is seeded."""
    from rtctl.progress import Progress

    bar = Progress(len(jobs), desc=desc, unit="run")
    out: list[dict[str, Any]] = []
    try:
        if workers <= 1:
            for job in jobs:
                out.append(run_one(job))
                bar.update(extra=f"done {job['method']} seed {job['seed']}")
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(workers) as pool:
                for job, r in zip(jobs, pool.imap(run_one, jobs, chunksize=1), strict=True):
                    out.append(r)
                    bar.update(extra=f"done {job['method']} seed {job['seed']}")
    finally:
        bar.close()
    return out


# --------------------------------------------------------------------------- aggregation


def aggregate(operators: list[dict], methods: list[str]) -> dict[str, dict[str, Any]]:
    """Mean ± sd across operators of each method's per-operator means."""
    keys = (*METRICS, "presses", "success_rate", "path_over_straight")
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


# --------------------------------------------------------------------------- calibration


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


# --------------------------------------------------------------------------- report


def _fmt(ms: dict | tuple, nd: int) -> str:
    m, s = (ms["mean"], ms["sd"]) if isinstance(ms, dict) else ms
    return f"{m:.{nd}f} ± {s:.{nd}f}"


_ND = {"time_s": 2, "inputs": 1, "path_m": 3}


def _p(x: float | None) -> str:
    return "n/a" if x is None else (f"{x:.4f}" if x >= 1e-4 else f"{x:.1e}")


def markdown(result: dict) -> str:
    """The study's Markdown report (table beside the paper's, tests, calibration, goal)."""
    s, cfg = result["summary"], result["config"]
    lines = [
        "# Shared-autonomy study (Table II) with simulated operators",
        "",
        f"Command: `{result['provenance']['command']}`; wall time "
        f"{result['provenance']['wall_s']:.0f} s. {cfg['operators']} simulated operators × "
        f"{cfg['rounds']} round(s) × 4 trials per method (lockstep HIL, PyBullet Panda, virtual "
        f"CAN bus); model `{cfg['model']}` (sha256 `{result['model']['sha256'][:12]}…`).",
        "",
        "Ours: mean ± sd across operators of per-operator means. Time and inputs per trial, path "
        "per round (4 trials); inputs are 0.1 s operator ticks with a button held. Paper: Table II "
        "(10 people, real FR3); its MaxEnt IOC row ran the released (frozen-state) code, so it "
        "stands beside maxent-frozen.",
        "",
        "| method | time [s] | paper | inputs | paper | path/round [m] | paper | success | "
        "path/straight | presses |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in result["methods"]:
        row = [m]
        for k in METRICS:
            row.append(_fmt(s[m][k], _ND[k]))
            pr = PAPER_ROW.get(m)
            row.append(_fmt(PAPER[pr][k], _ND[k]) if pr else "–")
        row += [
            f"{100 * s[m]['success_rate']['mean']:.0f} %",
            f"{s[m]['path_over_straight']['mean']:.3f}",
            f"{s[m]['presses']['mean']:.1f}",
        ]
        lines.append("| " + " | ".join(row) + " |")
    rel, prel = result["relative_change_vs_teleop_pct"], result["paper_relative_change_pct"]
    lines += [
        "",
        "RT vs teleop [%] (negative = reduction): "
        + ", ".join(f"{k} {rel['rt'][k]:+.1f} (paper {prel[k]:+.1f})" for k in METRICS)
        + ".",
        "",
        "## Paired tests, RT vs each baseline (across operators)",
        "",
        "Exact two-sided sign-flip permutation test on the per-operator differences (all 2^n sign "
        "patterns) and paired t test (t from numpy, p from scipy.stats.t).",
        "",
        "| RT vs | metric | mean diff | t | p (t) | p (sign flip) |",
        "|---|---|---|---|---|---|",
    ]
    for rt, tests in result["tests"].items():
        for base, per in tests.items():
            for k in METRICS:
                x = per[k]
                t = "n/a" if x["t"] is None else f"{x['t']:+.2f}"
                lines.append(
                    f"| {rt} vs {base} | {k} | {x['mean_diff']:+.{_ND[k]}f} | {t} | {_p(x['p'])} "
                    f"| {_p(x['p_sign_flip'])} |"
                )
    lines += ["", "## Goal", ""]
    lines.append(
        f"RT reduces time, inputs and path vs teleop by ≥ {GOAL_REDUCTION_PCT:g} % each and beats "
        "both MaxEnt variants (means) on all three:"
    )
    lines.append("")
    for rt, goal in result["goal"].items():
        for k in METRICS:
            g = goal[k]
            lines.append(
                f"- {rt}, {k}: **{'met' if g['met'] else 'not met'}** (reduction "
                f"{g['reduction_pct']:.1f} %; below maxent-frozen: {g['below_maxent-frozen']}; "
                f"below maxent: {g['below_maxent']})"
            )
    lines += ["", "## Operator calibration", ""] + calibration_lines(result["calibration"])
    lines += ["", "## RT settings searched (tuning operators only)", ""]
    lines += tuning_lines(result["rt_tuning"])
    lines += ["", "## What differs and why", ""] + discussion(result)
    return "\n".join(lines)


def calibration_lines(cal: dict) -> list[str]:
    """The calibration paragraph of the report."""
    b, a = cal["before"], cal["after"]
    out = [
        f"Target: teleop path / straight ≈ {cal['target_ratio']} (the paper's "
        f"{PAPER['teleop']['path_m'][0]} m per round over the {PAPER_STRAIGHT_M} m straight-line "
        f"sum). Measured in teleop on {len(cal['seeds'])} calibration operators (seeds "
        f"{cal['seeds'][0]}..{cal['seeds'][-1]}, {cal['rounds']} round(s) each, disjoint from "
        "the reported seeds):",
        "",
        f"- before (`OperatorConfig.draw_uncalibrated`): {b['pooled']:.3f} pooled, "
        f"{_fmt(b, 3)} across operators;",
        f"- after (`OperatorConfig.draw`): {a['pooled']:.3f} pooled, {_fmt(a, 3)} across "
        "operators;",
        f"- on the reported operators' teleop runs: {cal['reported_teleop']['pooled']:.3f}.",
        "",
        "Changes:",
        "",
    ]
    return out + [f"- {c}" for c in cal["changes"]]


def tuning_lines(log: dict) -> list[str]:
    """The RT tuning search as a table plus its findings."""
    out = [
        f"Operators {log['seeds'][0]}..{log['seeds'][-1]} ({log['rounds']} round each), "
        "disjoint from the reported and calibration ones; mean over operators.",
        "",
        "| setting | time [s] | inputs | path/round [m] | success |",
        "|---|---|---|---|---|",
    ]
    rows = [(k, v) for k, v in log["baselines"].items()] + [
        (f"rt: {k}", v) for k, v in log["rt"].items()
    ]
    for name, (t, i, p, ok) in rows:
        out.append(f"| {name} | {t:.2f} | {i:.1f} | {p:.3f} | {100 * ok:.0f} % |")
    return out + [""] + [f"- {f}" for f in log["findings"]]


def discussion(result: dict) -> list[str]:
    """2-4 sentences on what differs from the paper and why, phrased from the numbers."""
    s = result["summary"]
    tel = s["teleop"]
    per_input = tel["path_m"]["mean"] / 4 / tel["inputs"]["mean"]
    paper_per_input = PAPER["teleop"]["path_m"][0] / 4 / PAPER["teleop"]["inputs"][0]
    rel = result["relative_change_vs_teleop_pct"]["rt"]
    prel = result["paper_relative_change_pct"]
    fro, upd = s["maxent-frozen"]["path_m"]["mean"], s["maxent"]["path_m"]["mean"]
    out = [
        f"Absolute inputs are not comparable: ours count 0.1 s ticks ({per_input * 1000:.1f} mm "
        f"of path per input in teleop) while the paper's loop ran at ≈6.8 Hz "
        f"({paper_per_input * 1000:.1f} mm per input), and our simulated operator idles less "
        f"(teleop {tel['time_s']['mean']:.2f} s per trial vs the paper's "
        f"{PAPER['teleop']['time_s'][0]} s), so compare relative changes.",
        f"RT changes time / inputs / path by {rel['time_s']:+.1f} / {rel['inputs']:+.1f} / "
        f"{rel['path_m']:+.1f} % against teleop (paper {prel['time_s']:+.1f} / "
        f"{prel['inputs']:+.1f} / {prel['path_m']:+.1f} %, i.e. the paper itself misses 20 % on "
        "inputs and path).",
        _rt_vs_maxent(result),
        f"MaxEnt as released (frozen state, {fro:.3f} m per round) and state-updating "
        f"({upd:.3f} m) differ by {100 * (fro / upd - 1):+.1f} %: the frozen belief stays near "
        "uniform, and a near-uniform pull toward the cube cluster already helps here.",
    ]
    return out


def _rt_vs_maxent(result: dict) -> str:
    """One sentence: RT against the two MaxEnt variants (path), with the sign-flip p-values."""
    s, tests = result["summary"], result["tests"]["rt"]
    rt = s["rt"]["path_m"]["mean"]
    parts = []
    for b in ("maxent-frozen", "maxent"):
        d = 100.0 * (rt / s[b]["path_m"]["mean"] - 1.0)
        parts.append(f"{d:+.1f} % against {b} (p = {_p(tests[b]['path_m']['p_sign_flip'])})")
    return (
        f"RT's path per round is {' and '.join(parts)}; MaxEnt's help has a fixed strength (the "
        "command is bisected with a pull toward the belief-weighted cubes, mostly down from "
        "home, like every straight line to a cube), while RT's goal field follows a belief that "
        "is often wrong early, and strengthening it grasps wrong cubes (see the tuning table)."
    )


def figure(result: dict, path: Path) -> None:
    """Table II as bars: 3 panels, our mean ± sd per method, the paper's values as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, methods = result["summary"], result["methods"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    x = np.arange(len(methods))
    colors = plt.get_cmap("tab10")(np.arange(len(methods)))
    for ax, k in zip(axes, METRICS, strict=True):
        ax.bar(
            x,
            [s[m][k]["mean"] for m in methods],
            yerr=[s[m][k]["sd"] for m in methods],
            color=colors,
            capsize=4,
            label="ours (sim)",
        )
        for i, m in enumerate(methods):
            pr = PAPER_ROW.get(m)
            if pr:
                mu, sd = PAPER[pr][k]
                ax.errorbar(
                    i,
                    mu,
                    yerr=sd,
                    fmt="D",
                    color="k",
                    capsize=3,
                    ms=5,
                    label="paper (real)" if i == 0 else None,
                )
        ax.set_xticks(x, methods, rotation=20)
        ax.set_title(METRIC_LABEL[k])
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        f"Shared autonomy, {result['config']['operators']} simulated operators × "
        f"{result['config']['rounds']} rounds (mean ± sd across operators)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    """The study's options."""
    p = argparse.ArgumentParser(
        prog="rtctl study shared-autonomy",
        description=__doc__.split("\n\n", 1)[0]
        + ": teleop, MaxEnt IOC (as released and state-updating) and Robot Trajectron driven by "
        "simulated six-button operators through the lockstep HIL harness; writes "
        "study_shared_autonomy.{json,md,png} under --out with the paper's numbers beside ours.",
    )
    p.add_argument("--operators", type=_positive, default=10, help="simulated participants (10)")
    p.add_argument("--rounds", type=_positive, default=3, help="rounds of 4 trials per method (3)")
    p.add_argument(
        "--seed", type=int, default=0, help="base seed: operator i has seed SEED + i (0)"
    )
    p.add_argument("--model", default="models/rt-traj100k.onnx", help="exported RT model (.onnx)")
    p.add_argument("--out", default="results", help="output directory (results)")
    p.add_argument(
        "--calibration-operators",
        type=int,
        default=10,
        help=f"teleop calibration check on operators {CAL_SEED0}.. (10; 0 skips it)",
    )
    p.add_argument(
        "--rt-assist",
        type=_assist_overrides,
        default=None,
        metavar="FIELD=VALUE,...",
        help="also run 'rt-tuned': RT with these AssistConfig fields, e.g. gamma=1.6,w_g_floor=0.2 "
        f"(choose them on the tuning operators {TUNE_SEED0}.., never on the reported ones)",
    )
    p.add_argument(
        "--quick", action="store_true", help="2 operators, 1 round, 1 calibration operator (CI)"
    )
    p.add_argument("--workers", type=_positive, default=1, help="worker processes (1)")
    return p


def _positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return v


def _assist_overrides(text: str) -> dict[str, float | int | str]:
    """``gamma=1.6,tff_point=1`` -> AssistConfig fields (validated by constructing one)."""
    from dataclasses import fields

    from rtctl.assist import AssistConfig
    from rtctl.errors import ConfigError

    known = {f.name: f.type for f in fields(AssistConfig)}
    out: dict[str, float | int | str] = {}
    for item in filter(None, text.split(",")):
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in known:
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected FIELD=VALUE, FIELD one of {list(known)}"
            )
        v: float | int | str = value.strip()
        for cast in (int, float):
            try:
                v = cast(value)
                break
            except ValueError:
                continue
        out[key.strip()] = v
    try:
        AssistConfig(**out)  # type: ignore[arg-type]
    except (ConfigError, TypeError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    return out


def _jobs(seeds, methods_of, rounds, model, calibrated, rt_assist) -> list[dict[str, Any]]:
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


def main(argv: list[str] | None = None) -> int:
    """Run the study (see the module doc); returns 0."""
    args = build_parser().parse_args(argv)
    if args.quick:
        args.operators, args.rounds, args.calibration_operators = 2, 1, 1
    seeds = [args.seed + i for i in range(args.operators)]
    if not (seeds[-1] < CAL_SEED0 or seeds[0] >= TUNE_SEED0 + 1000):
        raise SystemExit(
            f"rtctl study shared-autonomy: operator seeds {seeds[0]}..{seeds[-1]} overlap the "
            f"calibration/tuning seeds {CAL_SEED0}..{TUNE_SEED0 + 999}"
        )
    methods = list(METHODS) + (["rt-tuned"] if args.rt_assist is not None else [])
    model = args.model
    if not Path(model).is_file():
        raise SystemExit(f"rtctl study shared-autonomy: no model at {model}")
    t0 = time.monotonic()
    orders = {s: method_order(s, tuple(methods)) for s in seeds}
    cal_seeds = [CAL_SEED0 + j for j in range(args.calibration_operators)]
    jobs = _jobs(seeds, orders.__getitem__, args.rounds, model, True, args.rt_assist)
    cal_jobs = [
        *_jobs(cal_seeds, lambda s: ["teleop"], 1, model, True, None),
        *_jobs(cal_seeds, lambda s: ["teleop"], 1, model, False, None),
    ]
    res = run_jobs(jobs + cal_jobs, args.workers, "shared-autonomy")
    runs = dict(
        zip(((j["seed"], j["method"], j["calibrated"]) for j in jobs + cal_jobs), res, strict=True)
    )
    operators = [
        {
            "index": i,
            "seed": s,
            "params": asdict(operator_config(s)),
            "method_order": orders[s],
            "runs": {m: runs[(s, m, True)] for m in methods},
        }
        for i, s in enumerate(seeds)
    ]
    result = build_result(args, argv, methods, operators, runs, cal_seeds, time.monotonic() - t0)
    write_outputs(args.out, result)
    return 0


def build_result(args, argv, methods, operators, runs, cal_seeds, wall_s) -> dict[str, Any]:
    """Everything the JSON holds (see the module doc)."""
    from hil.operator import CALIBRATION
    from studies import _report

    summary = aggregate(operators, methods)
    rts = [m for m in methods if m.startswith("rt")]
    cal = {
        "target_ratio": TARGET_RATIO,
        "seeds": cal_seeds,
        "rounds": 1,
        "changes": list(CALIBRATION),
        "offline": CALIBRATION_LOG,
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
            "time_s": "per-trial time from the first press to the grasp trigger [s]",
            "inputs": "per-trial operator ticks (0.1 s) with a button held",
            "path_m": "per-round sum over 4 trials of the grasp point's path length [m]",
            "presses": "per-trial rising edges of the six buttons (secondary)",
            "success_rate": "fraction of trials that triggered on the intended cube",
            "path_over_straight": "sum of trial paths / sum of straight lines from home to "
            "(cube x, y, 0.095 m)",
            "aggregation": "per-operator means (all trials), then mean and sd (ddof 1) across "
            "operators",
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
        "rt_tuning": TUNING_LOG,
        "operators": operators,
        "model": {"path": args.model, "sha256": _report.sha256(args.model)},
        "provenance": _report.provenance("shared-autonomy", argv, wall_s),
    }


def write_outputs(out_dir: str, result: dict) -> None:
    """JSON, Markdown and PNG under ``out_dir``; prints where they went and the goal verdict."""
    from studies import _report

    md = markdown(result)
    j, m = _report.write(out_dir, NAME, result, md)
    png = Path(out_dir) / f"study_{NAME}.png"
    figure(result, png)
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("| method"))
    table = lines[i : lines.index("", i)]  # the main table, up to the blank line after it
    sys.stdout.write("\n".join(table) + "\n")
    verdict = ", ".join(
        f"{k} {'met' if result['goal']['rt'][k]['met'] else 'not met'}" for k in METRICS
    )
    sys.stdout.write(f"wrote {j}, {m}, {png}; goal (rt): {verdict}\n")
