"""How far a switch between constant velocity and the model, predicted from the history, goes.

    python -m benchmarks.switch_probe --data data/op4000 --fit val --split heldout \\
        --out results/prediction/switch_probe_heldout.json

A perfect per-window choice between the two paths meets the open-loop targets
(``benchmarks.anchor_tradeoff``'s ``hindsight_bounds``). This probe asks how much of that a
simple switch learns: a logistic regression, fitted on the ``--fit`` split's windows (data kept
for tuning), predicts whether the model's most-likely path beats constant velocity from what a
runtime switch could read (the input regime, the speed now, the last input frame, how often the
input changed in the history, and the distance between the two paths); scored on ``--split``
as a hard switch (``p > 0.5``) and as a soft blend (``cv + p (model - cv)``). Deterministic:
plain gradient descent from zero, a fixed number of steps.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from benchmarks._machine import machine, save_json
from benchmarks.anchor_tradeoff import ratio_line, two_paths

#: Gradient-descent steps, step size and L2 weight of the logistic fit (standardised features).
STEPS, RATE, L2 = 3000, 0.5, 1e-3


def windows(model: str, data: str, split: str) -> dict[str, np.ndarray]:
    """The t = 8 windows of ``split`` (:func:`benchmarks.anchor_tradeoff.two_paths`) with the
    switch's features ``X (N, F)``."""
    t = two_paths(model, data, split)
    h = t["history"]
    fc = h.shape[-1]
    pos, u = h[..., :3], h[..., fc - 4 : fc - 1]
    speed = np.linalg.norm(pos[:, -1] - pos[:, -2], axis=1)
    changes = (np.abs(np.diff(u, axis=1)).sum(axis=2) > 1e-6).sum(axis=1)
    gap = np.linalg.norm(t["ml"] - t["cv"], axis=2).mean(axis=1)
    x = np.column_stack([np.eye(4)[t["regime"]], speed, np.abs(u[:, -1]), changes, gap, gap**2])
    return {**t, "X": x, "future": t["windows"].future}


def fit(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Logistic regression of ``y (N,)`` in {0, 1} on ``x (N, F)``: the weights ``(F + 1,)``, the
    standardisation (mean, sd) and the training log loss at the start and at the end."""
    mu, sd = x.mean(0), x.std(0) + 1e-9
    a = np.column_stack([(x - mu) / sd, np.ones(len(x))])
    w = np.zeros(a.shape[1])

    def loss(w: np.ndarray) -> float:
        pr = np.clip(1 / (1 + np.exp(-(a @ w))), 1e-12, 1 - 1e-12)
        return float(-(y * np.log(pr) + (1 - y) * np.log(1 - pr)).mean())

    start = loss(w)
    for _ in range(STEPS):
        pr = 1 / (1 + np.exp(-(a @ w)))
        w -= RATE * (a.T @ (pr - y) / len(y) + L2 * w)
    return w, mu, sd, [start, loss(w)]


def probe(model: str, data: str, fit_split: str, split: str) -> dict:
    """The probe's record (module docstring)."""
    from export.evaluate import window_errors

    tune, test = windows(model, data, fit_split), windows(model, data, split)
    y = (tune["e_ml"] < tune["e_cv"]).astype(float)
    w, mu, sd, losses = fit(tune["X"], y)
    p = 1 / (1 + np.exp(-(np.column_stack([(test["X"] - mu) / sd, np.ones(len(test["X"]))]) @ w)))
    e_cv, e_ml, const = test["e_cv"], test["e_ml"], test["const"]

    def ratios(e: np.ndarray) -> dict[str, float]:
        out = {"all": float(e.mean() / e_cv.mean())}
        if const.any():
            out["constant_input"] = float(e[const].mean() / e_cv[const].mean())
        return out

    cv, ml = test["cv"], test["ml"]
    scored = {
        "model": ratios(e_ml),
        "hard_switch": ratios(
            window_errors(cv + (p > 0.5)[:, None, None] * (ml - cv), test["future"])[:, 0]
        ),
        "soft_blend": ratios(
            window_errors(cv + p[:, None, None] * (ml - cv), test["future"])[:, 0]
        ),
        "hindsight_gate": ratios(np.minimum(e_cv, e_ml)),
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
        "accuracy": float(((p > 0.5) == (e_ml < e_cv)).mean()),
        "fit_log_loss": {"start": losses[0], "end": losses[1]},
        "ratios_to_cv": scored,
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
    for name, r in result["ratios_to_cv"].items():
        print(ratio_line(name, r))
    print(f"accuracy {result['accuracy']:.3f} on {result['windows']} windows")


if __name__ == "__main__":
    main()
