"""How far a switch between constant velocity and the model, predicted from the history, goes.

    python -m benchmarks.switch_probe --data data/op4000 --fit val --split heldout \\
        --out results/prediction/switch_probe_heldout.json

A perfect per-window choice between the two paths meets the open-loop targets
(``benchmarks.anchor_tradeoff``'s ``hindsight_bounds``). This probe asks how much of that a
switch learns from what a runtime switch could read, with three sets of features:

* ``history``: the input regime, the speed now, the last input frame, how often the input
  changed in the history, and the distance between the two paths;
* ``goals_and_encoding``: those, plus where the goal candidates lie along the present heading
  (weighted by the model's own goal posterior: the chance that the aimed cube is reached along
  the heading within the horizon, the expected time to reach it, the expected lateral offset,
  the posterior's peak, the height) and the model's encoding of the history ``h_x`` (what its
  decoder reads);
* ``gate``: the shipped anchor's gate features (:data:`rtctl.anchor_gate.FEATURES`).

Each set is fitted on the ``--fit`` split's windows (data kept for tuning) two ways: a logistic
regression of "the model's path beats constant velocity" (scored as a hard switch ``p > 0.5``
and as a soft blend ``cv + p (model - cv)``), and a gain ``g = sigmoid(w . x + b)`` fitted on
the blended path's own ADE (``ade_blend``: :func:`export.anchor_fit.fit_blend`, what ``rtctl
anchor --gate`` fits). Scored on ``--split``. Deterministic: plain gradient descent from zero,
a fixed number of steps.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from benchmarks._machine import machine, save_json
from benchmarks.anchor_tradeoff import ratio_line, two_paths

#: Gradient-descent steps, step size and L2 weight of the fits (standardised features).
STEPS, RATE, L2 = 3000, 0.5, 1e-3
#: The prediction horizon [s] the goal features look along the heading.
HORIZON_S = 1.2


def _goal_features(t: dict, goal_probs: np.ndarray) -> np.ndarray:
    """``(N, 5)`` where the candidates lie along the present heading (module docstring)."""
    from export.windows import window_goals

    h = t["windows"].history
    p, v, u = h[:, -1, :3], h[:, -1, 3:6], h[:, -1, 9:12]
    speed = np.maximum(np.linalg.norm(v, axis=1), 0.02)
    n = np.linalg.norm(u, axis=1, keepdims=True)
    heading = np.divide(u, n, out=np.zeros_like(u), where=n > 1e-9)
    rel = window_goals(h) - p[:, None]
    valid = ~np.isnan(rel[..., 0])
    rel = np.nan_to_num(rel)
    along = (rel * heading[:, None]).sum(-1)
    lateral = np.linalg.norm(rel - along[..., None] * heading[:, None], axis=-1)
    w = np.where(valid, goal_probs, 0.0)
    ahead = valid & (along > 0)
    soon = ahead & (along < speed[:, None] * HORIZON_S)
    tau = np.where(ahead, np.minimum(along / speed[:, None], 5.0), 5.0)
    return np.column_stack(
        [(w * soon).sum(1), (w * tau).sum(1), (w * lateral).sum(1), w.max(1), p[:, 2]]
    )


def windows(model: str, data: str, split: str) -> dict:
    """The t = 8 windows of ``split`` (:func:`benchmarks.anchor_tradeoff.two_paths`) with each
    feature set ``X`` (name -> ``(N, F)``)."""
    from export.windows import FRAME_DIM, window_goals
    from rtctl.anchor import IDENTITY
    from rtctl.anchor_gate import history_features, path_features
    from rtctl.predictor import Predictor

    t = two_paths(model, data, split)
    h = t["history"]
    fc = h.shape[-1]
    pos, u = h[..., :3], h[..., fc - 4 : fc - 1]
    speed = np.linalg.norm(pos[:, -1] - pos[:, -2], axis=1)
    changes = (np.abs(np.diff(u, axis=1)).sum(axis=2) > 1e-6).sum(axis=1)
    gap = np.linalg.norm(t["ml"] - t["cv"], axis=2).mean(axis=1)
    basic = np.column_stack([np.eye(4)[t["regime"]], speed, np.abs(u[:, -1]), changes, gap, gap**2])
    p = Predictor(model, anchor=IDENTITY)
    full = t["windows"].history
    enc = [
        p.encode_states(full[s : s + 2048], window_goals(full[s : s + 2048]))
        for s in range(0, len(full), 2048)
    ]
    h_x = np.concatenate([e.h_x for e in enc])
    if p.goal_input and full.shape[-1] == FRAME_DIM:
        goals = _goal_features(t, np.concatenate([e.goal_probs for e in enc]))
    else:
        goals = np.zeros((len(full), 5))
    rich = np.column_stack([basic, goals, h_x])
    o, v = h[:, -1, :3], h[:, -1, 3:6]
    gate = np.column_stack(
        [history_features(h, t["regime"]), path_features(t["ml"][:, None], o, v)[:, 0]]
    )
    x = {"history": basic, "gate": gate, "goals_and_encoding": rich}
    return {**t, "X": x, "future": t["windows"].future}


def _design(x: np.ndarray, mu: np.ndarray, sd: np.ndarray) -> np.ndarray:
    return np.column_stack([(x - mu) / sd, np.ones(len(x))])


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 1 / (1 + np.exp(-z))


def fit(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Logistic regression of ``y (N,)`` in {0, 1} on ``x (N, F)``: the weights ``(F + 1,)``, the
    standardisation (mean, sd) and the training log loss at the start and at the end."""
    mu, sd = x.mean(0), x.std(0) + 1e-9
    a = _design(x, mu, sd)
    w = np.zeros(a.shape[1])

    def loss(w: np.ndarray) -> float:
        pr = np.clip(_sigmoid(a @ w), 1e-12, 1 - 1e-12)
        return float(-(y * np.log(pr) + (1 - y) * np.log(1 - pr)).mean())

    start = loss(w)
    for _ in range(STEPS):
        w -= RATE * (a.T @ (_sigmoid(a @ w) - y) / len(y) + L2 * w)
    return w, mu, sd, [start, loss(w)]


def probe(model: str, data: str, fit_split: str, split: str) -> dict:
    """The probe's record (module docstring)."""
    from export.anchor_fit import fit_blend
    from export.evaluate import window_errors

    tune, test = windows(model, data, fit_split), windows(model, data, split)
    e_cv, e_ml, const = test["e_cv"], test["e_ml"], test["const"]
    cv, ml = test["cv"], test["ml"]

    def ratios(e: np.ndarray) -> dict[str, float]:
        out = {"all": float(e.mean() / e_cv.mean())}
        if const.any():
            out["constant_input"] = float(e[const].mean() / e_cv[const].mean())
        return out

    def blended(g: np.ndarray) -> dict[str, float]:
        return ratios(window_errors(cv + g[:, None, None] * (ml - cv), test["future"])[:, 0])

    y = (tune["e_ml"] < tune["e_cv"]).astype(float)
    features = {}
    for name, x in tune["X"].items():
        w, mu, sd, losses = fit(x, y)
        p = _sigmoid(_design(test["X"][name], mu, sd) @ w)
        wb, bias, mub, sdb, ade = fit_blend(
            x, tune["ml"], tune["cv"], tune["future"], np.ones(len(x))
        )
        g = _sigmoid((test["X"][name] - mub) / sdb @ wb + bias)
        features[name] = {
            "features": x.shape[1],
            "accuracy": float(((p > 0.5) == (e_ml < e_cv)).mean()),
            "fit_log_loss": {"start": losses[0], "end": losses[1]},
            "fit_ade_m": {"start": ade[0], "end": ade[1]},
            "ratios_to_cv": {
                "hard_switch": blended((p > 0.5).astype(float)),
                "soft_blend": blended(p),
                "ade_blend": blended(g),
            },
        }
    return {
        "model": model,
        "data": data,
        "fit_split": fit_split,
        "split": split,
        "fit_windows": len(y),
        "windows": len(e_cv),
        "constant_input_windows": int(const.sum()),
        "model_better_share_fit": float(y.mean()),
        "bounds": {"model": ratios(e_ml), "hindsight_gate": ratios(np.minimum(e_cv, e_ml))},
        "switches": features,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="rt-operators", help="exported RT graph (its own path)")
    ap.add_argument("--data", required=True, help="operator data")
    ap.add_argument("--fit", default="val", help="the split the switch is fitted on (default val)")
    ap.add_argument(
        "--split", default="heldout", help="the split it is scored on (default heldout)"
    )
    ap.add_argument("--out", default="results/prediction/switch_probe.json", help="JSON to write")
    argv = sys.argv[1:]
    args = ap.parse_args(argv)
    result = {
        "command": "python -m benchmarks.switch_probe " + " ".join(argv),
        "machine": machine(),
        **probe(args.model, args.data, args.fit, args.split),
    }
    save_json(result, args.out)
    for name, r in result["bounds"].items():
        print(ratio_line(name, r))
    for feats, s in result["switches"].items():
        for name, r in s["ratios_to_cv"].items():
            print(ratio_line(f"{feats} {name}", r))
        print(f"{feats}: accuracy {s['accuracy']:.3f} on {result['windows']} windows")


if __name__ == "__main__":
    main()
