"""The change-of-intent study end to end: record, tune the fusion, replay, and assemble the
result's JSON (with the protocol's choices written out)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from rtctl.config import PAPER_CUBES
from rtctl.errors import ConfigError
from rtctl.models import resolve_model
from studies.intent.evaluation import (
    Counts,
    claims,
    compare,
    evaluate,
    recording_stats,
    summarise,
    tuning_score,
)
from studies.intent.recording import record, save_recordings
from studies.intent.report import figure
from studies.intent.settings import (
    DEFAULT_MAXENT_INPUT,
    EPSILONS,
    ESTIMATORS,
    LAMBDAS,
    MAXENT_INPUTS,
    MIN_ZONE_TICKS,
    OUTLIER,
    PAPER,
    PAPER_CLAIMS,
    POSITION_DECIMALS,
    QUICK_EPSILONS,
    SWITCH_FRACTION,
    TIE_RTOL,
    TUNE_SEED_OFFSET,
)

#: How the fusion's forgetting factor is chosen (stored in the JSON).
LAMBDA_CRITERION = (
    "(mean over eps of Acc(eps) + Ada) / 2 of RT + fusion, largest; ties: smaller "
    "lambda. It involves no MaxEnt estimator, so it does not depend on MaxEnt's "
    "input (not re-tuned when that changed)"
)


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """The run's sizes: explicit options (positive, checked by the parser), else the full or
    ``--quick`` defaults."""
    q = args.quick

    def pick(value: int | None, full: int, quick: int) -> int:
        return value if value is not None else (quick if q else full)

    s: dict[str, Any] = {
        "trajectories": pick(args.trajectories, 40, 3),
        "tune_trajectories": pick(args.tune_trajectories, 20, 2),
        "noise_seeds": pick(args.noise_seeds, 20, 2),
        "epsilons": QUICK_EPSILONS if q else EPSILONS,
    }
    return s


def run_study(args: argparse.Namespace, argv: list[str], t0: float) -> dict[str, Any]:
    """Record, tune, replay and summarise; returns the JSON result (figure and files written)."""
    from rtctl import ControllerConfig, Predictor
    from rtctl.data import sha256_file
    from studies._report import provenance

    st = _settings(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prog = not args.no_progress
    cfg = ControllerConfig(mode="rt", model=args.model, goals=PAPER_CUBES)
    predictor = Predictor(args.model, gate=cfg.path_gate)  # the path the controller's belief reads
    recs, seeds, dropped = record(st["trajectories"], args.seed, "record", prog)
    tune_first = args.seed + TUNE_SEED_OFFSET
    tune, tune_seeds, _ = record(st["tune_trajectories"], tune_first, "record (tuning)", prog)
    if set(seeds) & set(tune_seeds):
        raise ConfigError("tuning and reported seeds overlap; use fewer --trajectories")
    save_recordings(
        out / "study_intent_trajectories.json",
        {"reported": (recs, seeds), "tuning": (tune, tune_seeds)},
    )
    eps = st["epsilons"]
    tune_draws = max(1, min(5, st["noise_seeds"]))
    ct = evaluate(tune, predictor, cfg, eps, tune_draws, tune_first, LAMBDAS, "tune", prog)
    scores = {lam: tuning_score(ct, f"rt_fused@{lam:g}", eps) for lam in LAMBDAS}
    lam = max(LAMBDAS, key=lambda x: (scores[x], -x))
    c = evaluate(recs, predictor, cfg, eps, st["noise_seeds"], args.seed, LAMBDAS, "replay", prog)
    c.alias("rt_fused", f"rt_fused@{lam:g}")
    judged = MAXENT_INPUTS[args.maxent_input]
    result: dict[str, Any] = {
        "study": "intent",
        "paper": {**PAPER, "claims": list(PAPER_CLAIMS)},
        "protocol": protocol(cfg),
        "quick": bool(args.quick),
        "epsilons_m": list(eps),
        "n_trajectories": len(recs),
        "n_noise_seeds": st["noise_seeds"],
        "ticks": {
            "robustness": int(c.robust_ticks.sum()),
            "adaptability": int(c.adapt_ticks.sum()),
        },
        "seeds": {
            "recording": seeds,
            "noise": args.seed,
            "tuning_recording": tune_seeds,
            "tuning_noise": tune_first,
        },
        "dropped_trials": dropped,
        "maxent_input": maxent_input(args.maxent_input),
        "recording_stats": recording_stats(recs),
        "estimators": {n: summarise(c, n, eps) for n in ESTIMATORS},
        "remedy": {
            "name": "rt_fused",
            "lambda": lam,
            "outlier": OUTLIER,
            "selected_on": {
                "seeds": tune_seeds,
                "n_trajectories": len(tune),
                "noise_draws": tune_draws,
                "criterion": LAMBDA_CRITERION,
                "scores": {f"{k:g}": round(v, 4) for k, v in scores.items()},
            },
            "sensitivity_on_reported": {
                f"{k:g}": round(tuning_score(c, f"rt_fused@{k:g}", eps), 4) for k in LAMBDAS
            },
        },
        "beyond_paper_goal": beyond_paper_goal(c, eps, args.maxent_input),
        "claims": claims(c, eps, "rt", judged),
        "claims_rt_fused": claims(c, eps, "rt_fused", judged),
        "claims_rt_filter": claims(c, eps, "rt_filter", judged),
        "model": {"path": str(args.model), "sha256": sha256_file(resolve_model(args.model))},
        "files": {
            "recordings": "study_intent_trajectories.json",
            "figure": "study_intent.png",
        },
    }
    figure(result, out / "study_intent.png")
    result["provenance"] = provenance("intent", argv, time.monotonic() - t0)
    return result


def maxent_input(judged_input: str) -> dict[str, Any]:
    """The JSON's ``maxent_input`` block: which MaxEnt pair the claims are judged against."""
    judged = MAXENT_INPUTS[judged_input]
    other_input = next(k for k in MAXENT_INPUTS if k != judged_input)
    other = MAXENT_INPUTS[other_input]
    return {
        "judged_against": judged_input,
        "estimators": list(judged),
        "spec_protocol": DEFAULT_MAXENT_INPUT,
        "note": (
            f"The paper's claims and the beyond-the-paper goal are judged against the "
            f"MaxEnt variants fed '{judged_input}' ({', '.join(judged)}; "
            f"--maxent-input); the '{other_input}'-fed ones ({', '.join(other)}) are "
            "reported beside. The spec's protocol (§3.3) is 'positions': the paper's "
            "recordings held positions only, so its MaxEnt saw the position noise too."
        ),
    }


def beyond_paper_goal(c: Counts, eps, judged_input: str) -> dict[str, Any]:
    """RT and RT + fusion against the better MaxEnt variant fed ``judged_input`` at every eps,
    and, beside, against the other input's pair."""
    judged = MAXENT_INPUTS[judged_input]
    other_input = next(k for k in MAXENT_INPUTS if k != judged_input)
    other = MAXENT_INPUTS[other_input]
    return {
        "statement": (
            "RT at least as accurate as the better MaxEnt variant at every eps (MaxEnt fed "
            f"'{judged_input}')"
        ),
        "rt": compare(c, eps, "rt", judged),
        "rt_fused": compare(c, eps, "rt_fused", judged),
        "rt_filter": compare(c, eps, "rt_filter", judged),
        f"vs_{other_input}_fed": {
            "rt": compare(c, eps, "rt", other),
            "rt_fused": compare(c, eps, "rt_fused", other),
            "rt_filter": compare(c, eps, "rt_filter", other),
        },
    }


def protocol(cfg) -> dict[str, Any]:
    """The protocol's choices, as stored in the JSON."""
    return {
        "recording": (
            "hil.run.run(mode='teleop', switch=True, record_paths=True), one round per seed, "
            f"operator OperatorConfig.draw(seed) with switch_fraction {SWITCH_FRACTION}; kept: "
            f"switched, grasped B, >= {MIN_ZONE_TICKS} ticks before and after the switch"
        ),
        "rate_hz": 10,
        "rt": (
            "Predictor on the controller's history (last 10 positions, >= 3, reset after a "
            f"{cfg.history_reset_jump} m jump), decode(goal_modes={cfg.goal_modes!r}), "
            f"goals_from_prediction with {cfg.goal}; prediction at every tick (the controller: "
            "every 2nd); initial belief 0.01/G"
        ),
        "maxent": (
            "MaxEntPredictor(MaxEntConfig()) and MaxEntConfig(frozen_state=True), reset at the "
            "first (noisy) position; at tick t update(x_t, v_u) with v_u = "
            f"{cfg.v_max} unit(x_(t+1) - x_t) from the same (noisy) positions RT sees (spec "
            "§3.3); update() applies the command gain 1.3 itself (u = 1.3 v_u, not applied "
            "twice); updated on ticks with a non-zero displacement (with noise: all); the last "
            "replayed tick has no successor and no update; the robustness replay includes the "
            "noisy first post-switch position x_s as the successor of the last scored tick (not "
            "scored, not seen by RT)"
        ),
        "maxent_buttons": (
            "the same two predictors fed the recorded buttons instead, as the controller's "
            "maxent mode: updated on ticks with a button held with "
            f"user_velocity(buttons, {cfg.v_max}) at the (noisy) position"
        ),
        "rt_fused": (
            "log b_t = lambda log b_(t-1) + log((q_t + k) / (1 + G k)), q_t = RT's scores "
            f"normalised over goals (uniform if all 0), k = {OUTLIER}"
        ),
        "tie_rule": (
            "A tick counts as correct only if the intended goal is strictly the most probable; "
            f"ties (within relative {TIE_RTOL:g}) count as wrong, so ticks without an estimate "
            "yet (RT's first 2 ticks, MaxEnt before its first update, RT's grid map when no "
            "mode crosses the table plane) count as wrong. All ticks are scored."
        ),
        "noise": (
            "i.i.d. U(-eps, eps) per axis on every replayed position before the switch (common "
            "draws scaled by eps); the recorded buttons unchanged; eps = 0 replayed once"
        ),
        "accuracy": "correct ticks / ticks of the zone, pooled over trajectories",
        "positions_rounded_m": 10.0**-POSITION_DECIMALS,
    }
