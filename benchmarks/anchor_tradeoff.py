"""What a physics anchor can buy, and what it costs: the most-likely ADE over every window and
over the constant-input windows, as a ratio to constant velocity, with one gain on the model's
departure from constant velocity swept from 0 (constant velocity) to 1 (the model), per input
regime and for all of them together.

    python -m benchmarks.anchor_tradeoff --model rt-operators \\
        --data data/op4000 --split heldout --out results/prediction/anchor_tradeoff.json

Beside the sweep, two bounds chosen in hindsight, per window, from the same two paths: ``gate``
(the better of constant velocity and the model: what a perfect "keep going" / "turn" switch
between them would score) and ``best_gain`` (the best gain of the grid: what any anchor or gate
of this family, however it read the history, would score). Where even they miss a target, no
choice between these two paths can meet it: the model's path itself must change.

The model runs once (its own path, :data:`rtctl.anchor.IDENTITY`); the sweep blends that path
with constant velocity analytically (:func:`rtctl.anchor.anchor_positions` is that blend), so
the figures are exactly what ``rtctl anchor --gains`` files would give. This is an analysis on
windows you report: it says where a target lies, never which gain to ship (``rtctl anchor``
fits those on tuning data).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from benchmarks._machine import machine, save_json

GRID = tuple(round(g, 2) for g in np.linspace(0.0, 1.0, 11))


def two_paths(model: str, data: str, split: str | None) -> dict:
    """The t = 8 windows of ``split`` with both paths: ``windows``, the model's own most-likely
    path ``ml`` and constant velocity's ``cv`` ``(N, 12, 3)`` [m], their per-window ADE ``e_ml``,
    ``e_cv`` [m], the input regime ``regime (N,)`` read from the history ``history`` (the
    model's frame channels), the constant-input mask ``const`` and how the split was chosen."""
    from export.anchor_fit import most_likely
    from export.baselines import constant_velocity
    from export.evaluate import evaluation_set, protocol_windows, window_errors
    from export.windows import constant_input
    from rtctl.anchor import IDENTITY, regimes
    from rtctl.predictor import Predictor

    p = Predictor(model, anchor=IDENTITY)
    ts, which = evaluation_set(data, split)
    w = protocol_windows(ts, "t8")
    ml, cv = most_likely(p, w), constant_velocity(w)
    history = w.history[..., : p.frame_channels]
    return {
        "windows": w,
        "ml": ml,
        "cv": cv,
        "e_ml": window_errors(ml, w.future)[:, 0],
        "e_cv": window_errors(cv, w.future)[:, 0],
        "history": history,
        "regime": regimes(history),
        "const": constant_input(ts, w) if "user" in ts.extras else np.zeros(len(w), bool),
        "which": which,
    }


def sweep(model: str, data: str, split: str | None) -> dict:
    """The sweep's record (module docstring)."""
    from export.evaluate import window_errors
    from rtctl.anchor import REGIMES

    t = two_paths(model, data, split)
    w, ml, cv, reg, const, e_cv = (t[k] for k in ("windows", "ml", "cv", "regime", "const", "e_cv"))
    which = t["which"]

    def ratios(gains: np.ndarray) -> dict:
        g = gains[reg][:, None, None]
        e = window_errors(cv + g * (ml - cv), w.future)[:, 0]
        out = {"all": float(e.mean() / e_cv.mean())}
        if const.any():
            out["constant_input"] = float(e[const].mean() / e_cv[const].mean())
        return out

    curves = {}
    for name in ("all_known", *REGIMES[1:]):
        rows = []
        for g in GRID:
            gains = np.ones(len(REGIMES))
            if name == "all_known":
                gains[1:] = g
            else:
                gains[REGIMES.index(name)] = g
            rows.append({"gain": g, **ratios(gains)})
        curves[name] = rows
    e_ml = t["e_ml"]
    e_grid = np.stack([window_errors(cv + g * (ml - cv), w.future)[:, 0] for g in GRID])
    bounds = {}
    for name, e in (("gate", np.minimum(e_cv, e_ml)), ("best_gain", e_grid.min(axis=0))):
        bounds[name] = {"all": float(e.mean() / e_cv.mean())}
        if const.any():
            bounds[name]["constant_input"] = float(e[const].mean() / e_cv[const].mean())
    counts = {n: int((reg == k).sum()) for k, n in enumerate(REGIMES)}
    const_by = {n: int((const & (reg == k)).sum()) for k, n in enumerate(REGIMES)}
    return {
        "model": model,
        "data": f"{data} ({which})",
        "windows": len(w),
        "constant_input_windows": int(const.sum()),
        "windows_by_regime": counts,
        "constant_input_by_regime": const_by,
        "ade_mm": {
            "model": float(1000 * e_ml.mean()),
            "cv": float(1000 * e_cv.mean()),
        },
        "curves": curves,
        "hindsight_bounds": bounds,
    }


def ratio_line(name: str, r: dict[str, float]) -> str:
    """One printed line of ADE ratios to constant velocity, all / constant-input windows."""
    const = r.get("constant_input", float("nan"))
    return f"{name:15s} all {r['all']:.3f}, constant input {const:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="rt-operators", help="exported RT graph")
    ap.add_argument("--data", required=True, help="dataset (operator data, or a recording)")
    ap.add_argument("--split", help="as rtctl evaluate --split (default its default)")
    ap.add_argument(
        "--out", default="results/prediction/anchor_tradeoff.json", help="JSON to write"
    )
    argv = sys.argv[1:]
    args = ap.parse_args(argv)
    result = {
        "command": "python -m benchmarks.anchor_tradeoff " + " ".join(argv),
        "machine": machine(),
        **sweep(args.model, args.data, args.split),
    }
    save_json(result, args.out)
    for name, rows in result["curves"].items():
        cells = "  ".join(
            f"{r['gain']:.1f}: {r['all']:.3f}/{r.get('constant_input', float('nan')):.3f}"
            for r in rows
        )
        print(f"{name:9s} {cells}")
    for name, b in result["hindsight_bounds"].items():
        print(ratio_line(name, b))


if __name__ == "__main__":
    main()
