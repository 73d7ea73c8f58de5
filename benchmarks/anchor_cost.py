"""What the physics anchor costs per prediction: the model's own path, the regime gains, the gate.

    python -m benchmarks.anchor_cost --calls 6000 --out results/latency/anchor_cost.json

One prediction is what the controller's belief asks of the graph on a model tick: encode a
history with its input frames, decode the most likely mode, anchor the path
(:meth:`rtctl.Predictor.predict`). Three predictors of the same file run it: ``model`` (the
anchor off, :data:`rtctl.anchor.IDENTITY`), ``regime`` (the regime gains alone, what the
controller's law follows by default) and ``gate`` (the learned gate, what a plain
``Predictor`` and ``rtctl evaluate`` run). The histories are seeded six-button reaches: a press
held, turned or released within the history, at the controller's 0.1 s model step. The three
alternate in blocks of ``--block`` calls, so the machine's drift hits all alike. Reported per
variant: p50 / p99 / max [us], and each p50's excess over the model's own path and its ratio
to it, measured in the same run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._machine import loadavg, machine, save_json

#: The length of a history [frames]: the model's 8 and the two its derivatives need.
FRAMES = 10


def histories(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` seeded position histories ``(n, FRAMES, 3)`` [m] and their input frames
    ``(n, FRAMES, 4)``: a six-button press that may change once, 0.1 s apart, at 0.1 m/s."""
    from rtctl.features import input_frame

    rng = np.random.default_rng(seed)
    pos = np.empty((n, FRAMES, 3))
    inputs = np.empty((n, FRAMES, 4))
    for i in range(n):
        first, second = rng.integers(-1, 2, size=(2, 3))
        turn = int(rng.integers(1, FRAMES + 1))  # FRAMES: the press is held throughout
        cmds = np.where(np.arange(FRAMES)[:, None] < turn, first, second)
        steps = 0.01 * cmds / np.maximum(np.linalg.norm(cmds, axis=1, keepdims=True), 1.0)
        pos[i] = np.array([0.45, 0.0, 0.35]) + rng.normal(0, 0.05, 3) + np.cumsum(steps, 0)
        inputs[i] = [input_frame(c, 0.1, buttons=True) for c in cmds]
    return pos, inputs


def stats(ts: list[float]) -> dict[str, float]:
    a = np.asarray(ts) * 1e6
    p50, p99 = np.percentile(a, [50, 99])
    return {"p50_us": round(float(p50), 1), "p99_us": round(float(p99), 1),
            "max_us": round(float(a.max()), 1)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", default="rt-operators", help="a graph whose anchor has a gate")
    ap.add_argument("--calls", type=int, default=6000, help="predictions per variant")
    ap.add_argument("--block", type=int, default=50, help="calls per variant in a row")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/latency/anchor_cost.json")
    args = ap.parse_args(argv)
    from rtctl.anchor import IDENTITY
    from rtctl.predictor import Predictor
    from rtctl.progress import Progress

    gated = Predictor(args.model)
    if gated.anchor.gate is None:
        ap.error(f"--model {args.model}: its anchor has no gate (rtctl anchor --gate)")
    variants = {
        "model": Predictor(args.model, anchor=IDENTITY),
        "regime": Predictor(args.model, gate=False),
        "gate": gated,
    }
    pos, inputs = histories(args.calls, args.seed)
    goals = np.zeros((0, 3))
    for p in variants.values():  # warm-up
        for i in range(min(100, args.calls)):
            p.predict(pos[i], inputs[i], goals)
    times: dict[str, list[float]] = {k: [] for k in variants}
    load = [loadavg()]
    pc = time.perf_counter
    bar = Progress(args.calls, desc="anchor cost", unit="call")
    for i0 in range(0, args.calls, args.block):
        for name, p in variants.items():
            ts = times[name]
            for i in range(i0, min(i0 + args.block, args.calls)):
                t = pc()
                p.predict(pos[i], inputs[i], goals)
                ts.append(pc() - t)
        bar.update(min(args.block, args.calls - i0))
    bar.close()
    load.append(loadavg())
    latency = {k: stats(v) for k, v in times.items()}
    base = latency["model"]["p50_us"]
    result = {
        "benchmark": "anchor_cost",
        "command": "python -m benchmarks.anchor_cost " + " ".join(argv or []),
        "model": args.model,
        "calls": args.calls,
        "block": args.block,
        "seed": args.seed,
        "latency": latency,
        "p50_excess_us": {k: round(v["p50_us"] - base, 1) for k, v in latency.items()},
        "p50_ratio": {k: round(v["p50_us"] / base, 3) for k, v in latency.items()},
        "loadavg": load,
        "machine": machine(),
    }
    save_json(result, args.out)
    for k, v in latency.items():
        print(f"{k:7s} p50 {v['p50_us']:8.1f}  p99 {v['p99_us']:8.1f}  max {v['max_us']:8.1f} us"
              f"  ({result['p50_ratio'][k]:.3f}x the model's own)")  # fmt: skip
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
