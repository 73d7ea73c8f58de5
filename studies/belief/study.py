"""The belief study end to end: record (cached), replay, calibrate on the tuning trials,
measure on the evaluation trials, assemble the JSON."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.models import resolve_model
from studies.belief import settings as S
from studies.belief.calibrate import Batch, batch, filter_probs, fit, log_score
from studies.belief.evidence import Evidence, evidence
from studies.belief.metrics import cluster_bootstrap, normalised, summary, tick_table
from studies.belief.recording import make_jobs, record


def fused(ev: Evidence, lam: float) -> np.ndarray:
    """RT + goal fusion (``ControllerConfig(goal_fusion=lam)``) from the replayed goal maps: the
    controller's RTBelief fuses each map the step it takes effect (:func:`rtctl.goals.fuse_step`),
    its belief held in between and 0.01/G before the first."""
    from rtctl.goals import fuse_step

    T, G = ev.grid.shape
    out = np.empty((T, G))
    log_b, p = np.zeros(G), np.full(G, 1.0 / G)
    for t in range(T):
        if ev.effect[t]:
            log_b, p = fuse_step(log_b, ev.grid[t], lam)
        out[t] = p
    return out


def _rows(probs: np.ndarray, bt: Batch, evs: list[Evidence]) -> list[np.ndarray]:
    return [probs[i, : len(e.truth), : e.G] for i, e in enumerate(evs)]


def _tune(bt: Batch, evs: list[Evidence], quick: bool) -> dict[str, Any]:
    """Fit every filter variant and RT + fusion's lambda on the tuning trials."""
    fits = {}
    for name, v in S.VARIANTS.items():
        fits[name] = fit(bt, v["map"], dict(v["fixed"]), max_evals=60 if quick else 400)
    lam_scores = {}
    for lam in S.LAMBDAS:
        rows = [fused(e, lam) for e in evs]
        pad = np.zeros(bt.cos3.shape)
        for i, r in enumerate(rows):
            pad[i, : len(r), : r.shape[1]] = r
        lam_scores[f"{lam:g}"] = round(log_score(bt, pad), 5)
    lam = max(S.LAMBDAS, key=lambda x: (lam_scores[f"{x:g}"], -x))
    return {"variants": fits, "fusion_lambda": lam, "fusion_log_scores": lam_scores}


def _methods(evs: list[Evidence], cal: dict[str, Any]) -> dict[str, list[np.ndarray]]:
    """Every method's normalised belief per evaluation trial."""
    bt = batch(evs)
    out: dict[str, list[np.ndarray]] = {
        "rt": [normalised(e.rt) for e in evs],
        "rt_fusion": [fused(e, cal["fusion_lambda"]) for e in evs],
        "maxent": [normalised(e.maxent) for e in evs],
    }
    for name, v in S.VARIANTS.items():
        p = cal["variants"][name]["params"]
        out[name] = _rows(filter_probs(bt, p, v["map"]), bt, evs)
    return out


def _measure(evs: list[Evidence], probs: dict[str, list[np.ndarray]]) -> dict[str, Any]:
    tables = {
        m: [tick_table(p, e.truth) for p, e in zip(probs[m], evs, strict=True)] for m in probs
    }
    cells = sorted({f"{e.trial.scene}/{e.trial.style}" for e in evs})
    per_cell = {}
    for c in cells:
        idx = [i for i, e in enumerate(evs) if f"{e.trial.scene}/{e.trial.style}" == c]
        per_cell[c] = {
            m: {k: v for k, v in summary([tables[m][i] for i in idx]).items() if k != "reliability"}
            for m in probs
        }
    ops = [e.trial.seed for e in evs]
    vs = {}
    for m in ("filter", "filter_motion", "rt", "rt_fusion"):
        vs[m] = {
            "accuracy_early_minus_maxent_ci95": cluster_bootstrap(
                tables[m], tables["maxent"], ops, "correct", True
            ),
            "log_score_minus_maxent_ci95": cluster_bootstrap(
                tables[m], tables["maxent"], ops, "log", False
            ),
        }
    return {
        "overall": {m: summary(tables[m]) for m in probs},
        "per_cell": per_cell,
        "vs_maxent": vs,
    }


def targets(overall: dict[str, Any], method: str = "filter") -> dict[str, Any]:
    """The issue's three targets for ``method``, met or missed by how much."""
    f, me = overall[method], overall["maxent"]
    cw = f["confidently_wrong_early"]
    acc_gap = round(f["accuracy_early"] - me["accuracy_early"], 4)
    parts = [
        round(a - b, 4) for a, b in zip(f["log_score_parts"], me["log_score_parts"], strict=True)
    ]
    return {
        "confidently_wrong_early": {
            "value": cw, "target": f"<= {S.TARGETS['confidently_wrong_max']}",
            "met": cw <= S.TARGETS["confidently_wrong_max"],
            "missed_by": round(max(cw - S.TARGETS["confidently_wrong_max"], 0), 4),
        },
        "accuracy_early_over_maxent": {
            "value": acc_gap, "target": f">= +{S.TARGETS['accuracy_over_maxent']}",
            "met": acc_gap >= S.TARGETS["accuracy_over_maxent"],
            "missed_by": round(max(S.TARGETS["accuracy_over_maxent"] - acc_gap, 0), 4),
        },
        "log_score_over_maxent_per_fifth": {
            "value": parts, "target": "> 0 in every fifth",
            "met": all(d > 0 for d in parts),
            "fifths_missed": [i + 1 for i, d in enumerate(parts) if d <= 0],
        },
    }  # fmt: skip


def run_study(args: argparse.Namespace, argv: list[str], t0: float) -> dict[str, Any]:
    """Record, replay, calibrate, measure; returns the JSON result."""
    from rtctl import ControllerConfig, Predictor
    from rtctl.belief_filter import BeliefFilterConfig
    from rtctl.config import PAPER_CUBES
    from rtctl.data import sha256_file
    from studies._report import provenance

    prog = not args.no_progress
    cache = None if args.no_cache else Path(args.cache)
    tune_spec = S.QUICK_TUNE_JOBS if args.quick else S.tune_jobs()
    eval_spec = S.QUICK_EVAL_JOBS if args.quick else S.EVAL_JOBS
    tune_jobs, eval_jobs = make_jobs(tune_spec), make_jobs(eval_spec)
    if {j["seed"] for j in tune_jobs} & {j["seed"] for j in eval_jobs}:
        raise AssertionError("tuning and evaluation seeds overlap")
    t_rec = time.monotonic()
    tune = record(tune_jobs, cache, args.workers, "record (tuning)", prog)
    ev_trials = record(eval_jobs, cache, args.workers, "record (evaluation)", prog)
    t_rec = time.monotonic() - t_rec
    cfg = ControllerConfig(mode="rt", model=args.model, goals=PAPER_CUBES)
    predictor = Predictor(args.model, gate=cfg.path_gate)  # the path the controller's belief reads
    t_rep = time.monotonic()
    tune_ok = [t for t in tune if t.success and len(t.cubes) >= 2]
    tune_ev = [evidence(t, predictor, cfg) for t in tune_ok]
    kept = [t for t in ev_trials if t.success and len(t.cubes) >= S.MIN_CUBES]
    evs = [evidence(t, predictor, cfg) for t in kept]
    t_rep = time.monotonic() - t_rep
    t_fit = time.monotonic()
    cal = _tune(batch(tune_ev), tune_ev, args.quick)
    t_fit = time.monotonic() - t_fit
    res = _measure(evs, _methods(evs, cal))
    shipped = BeliefFilterConfig()
    fitted = cal["variants"]["filter"]["params"]
    result: dict[str, Any] = {
        "study": "belief",
        "quick": bool(args.quick),
        "protocol": protocol(),
        "labels": dict(S.LABELS),
        "recordings": {
            "tuning": {"jobs": _spec_json(tune_spec), "trials": len(tune), "used": len(tune_ok)},
            "evaluation": {
                "jobs": _spec_json(eval_spec),
                "trials": len(ev_trials),
                "failed": sum(not t.success for t in ev_trials),
                "measured": len(kept),
            },
        },  # fmt: skip
        "calibration": {
            **cal,
            "objective": "mean log p(true goal) over every tick of the tuning trials with >= 2 "
            "cubes (successful ones), Nelder-Mead from the best point of a small grid",
            "shipped_defaults": {k: getattr(shipped, k) for k in fitted},
            "shipped_equals_fit": all(
                abs(getattr(shipped, k) - v) <= 1e-4 * max(1.0, abs(v)) for k, v in fitted.items()
            ),
        },
        **res,
        "targets": targets(res["overall"]),
        "targets_motion_only": targets(res["overall"], "filter_motion"),
        "model": {"path": str(args.model), "sha256": sha256_file(resolve_model(args.model))},
        "wall_s": {"record": round(t_rec, 1), "replay": round(t_rep, 1), "fit": round(t_fit, 1)},
        "files": {"figure": "study_belief_reliability.png"},
    }
    from studies.belief.report import figure

    figure(result, Path(args.out) / "study_belief_reliability.png")
    result["provenance"] = provenance("belief", argv, time.monotonic() - t0)
    result["provenance"]["command"] = " ".join(["python -m studies.belief", *argv])
    return result


def _spec_json(spec) -> list[dict[str, Any]]:
    return [{"scene": a, "style": b, "seeds": list(c), "rounds": d} for a, b, c, d in spec]


def protocol() -> dict[str, Any]:
    """The scoring rules, written out."""
    return {
        "recording": "lockstep HIL teleop runs (inputs independent of any assistant), "
        "record_paths=True; the cubes on the table rebuilt per trial",
        "replay": "every belief stepped as rtctl.Controller steps it (25 control steps per 0.1 s "
        "tick at 250 Hz, a history sample per tick, RT's staged prediction every 2nd sample)",
        "measured_trials": f">= {S.MIN_CUBES} cubes on the table, the intended cube grasped",
        "early": f"ticks t < {S.EARLY_FRACTION} T of each trial",
        "confidently_wrong": f"some wrong cube has normalised p >= {S.CONFIDENT}",
        "accuracy": "strict argmax is the intended cube (ties wrong)",
        "log_score": f"mean log max(p_true, {S.LOG_FLOOR}) over the ticks of each fifth "
        "(tick t in fifth floor(5 t / T)), pooled over trials",
        "rt_normalisation": "RT's grid map is unnormalised table-plane mass: it is scored by its "
        "scores normalised over the cubes (the initial 0.01/G is uniform)",
        "pooling": "tick-pooled over trials; intervals: bootstrap over operator seeds",
    }
