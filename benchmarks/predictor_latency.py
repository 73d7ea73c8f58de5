"""Prediction latency of the deploy path: onnxruntime vs PyTorch eager, one thread.

    python -m benchmarks.predictor_latency --onnx models/rt-traj100k.onnx \
        --checkpoint models/rt-traj100k.pt --calls 10000 --out results/predictor_latency.json

Each call is what a controller does on a model tick: features from the last 10 positions,
encode, decode (the most likely mode only, or all K modes) over the graph's decode steps, and
the table-plane goal probabilities of 4 objects (rtctl.goals, numpy). The histories are seeded
reaches toward the paper's cubes. PyTorch eager runs the same model, the same steps and the same
goal code on the same inputs, interleaved call by call with onnxruntime so that machine noise
hits both alike. Reported: p50 / p99 / max [ms] per variant, and the p50 ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._machine import machine, save_json

CUBES = np.array(
    [[0.603, 0.037, 0.03], [0.587, -0.128, 0.03], [0.45, 0.15, 0.03], [0.5, -0.3, 0.03]]
)


def histories(n: int, seed: int) -> np.ndarray:
    """``n`` 10-position reach histories (n, 10, 3) [m] at 0.1 s spacing."""
    rng = np.random.default_rng(seed)
    start = rng.uniform((0.25, -0.25, 0.35), (0.45, 0.25, 0.65), (n, 3))
    goal = CUBES[rng.integers(0, 4, n)] + [0, 0, 0.08]
    frac = rng.uniform(0.05, 0.6, n)[:, None, None]
    s = np.linspace(0, 1, 10)[None, :, None] * frac
    h = start[:, None] + s * (goal - start)[:, None]
    return h + rng.normal(0, 0.002, h.shape)


def stats(ts: list[float]) -> dict[str, float]:
    a = np.asarray(ts) * 1e3
    return {
        "p50_ms": round(float(np.percentile(a, 50)), 4),
        "p99_ms": round(float(np.percentile(a, 99)), 4),
        "max_ms": round(float(a.max()), 4),
        "mean_ms": round(float(a.mean()), 4),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--onnx", default="models/rt-traj100k.onnx")
    ap.add_argument("--checkpoint", default="models/rt-traj100k.pt")
    ap.add_argument("--calls", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/predictor_latency.json")
    args = ap.parse_args(argv)

    import torch

    from export import checkpoint
    from export.model import standardise
    from rtctl.features import history_states
    from rtctl.goals import GoalConfig, goals_from_prediction, infer_goals
    from rtctl.predictor import Predictor
    from rtctl.progress import Progress

    torch.set_num_threads(1)
    pred = Predictor(args.onnx)
    model, _ = checkpoint.load(args.checkpoint)
    cfg = GoalConfig(dt=pred.dt)
    steps, K = pred.decode_steps, pred.K
    eye = torch.eye(K)

    def ort_call(h: np.ndarray, modes: str):
        out = pred.decode(pred.encode(h), modes)[0]
        return goals_from_prediction(out, CUBES, cfg)

    @torch.no_grad()
    def torch_call(h: np.ndarray, modes: str):
        x = torch.from_numpy(history_states(h)[None]).float()
        x_st, mask, present, p0 = standardise(x, model.cfg)
        hx = model.encode(x_st, mask)
        prob = torch.softmax(model.prior_logits(hx), -1)
        z = eye[prob.argmax(-1)][:, None] if modes == "ml" else eye[None]
        o = model.decode(hx, z, present, None, horizon=steps)
        pos = model.positions(o["a"], p0)[0].numpy()
        L = o["L"][0] / model.cfg.scale
        cov = (model.cfg.dt**2 * torch.cumsum(L @ L.transpose(-1, -2), 1)).numpy()
        w = prob[0].numpy()[[int(prob.argmax())]] if modes == "ml" else prob[0].numpy()
        return infer_goals(p0[0].numpy() / model.cfg.scale, w, pos, cov, CUBES, cfg)

    hs = histories(args.calls, args.seed)
    # the two paths agree (so the timing compares the same work)
    for i in range(5):
        a, b = ort_call(hs[i], "all"), torch_call(hs[i], "all")
        assert np.allclose(a.probs, b.probs, atol=1e-4), (a.probs, b.probs)
    for _ in range(200):  # warm-up
        ort_call(hs[0], "ml"), torch_call(hs[0], "ml")
    times: dict[str, list[float]] = {
        f"{rt}_{m}": [] for rt in ("onnxruntime", "torch_eager") for m in ("ml", "all")
    }
    bar = Progress(args.calls, desc="latency", unit="call")
    pc = time.perf_counter
    for i in range(args.calls):
        h = hs[i]
        for m in ("ml", "all"):
            t = pc()
            ort_call(h, m)
            times[f"onnxruntime_{m}"].append(pc() - t)
            t = pc()
            torch_call(h, m)
            times[f"torch_eager_{m}"].append(pc() - t)
        bar.update()
    bar.close()
    # the pieces of the onnxruntime most-likely call, for the record
    parts: dict[str, list[float]] = {"encode": [], "decode_ml": [], "goals_ml": []}
    for i in range(min(args.calls, 2000)):
        t0 = pc()
        enc = pred.encode(hs[i])
        t1 = pc()
        out = pred.decode(enc, "ml")[0]
        t2 = pc()
        goals_from_prediction(out, CUBES, cfg)
        t3 = pc()
        parts["encode"].append(t1 - t0)
        parts["decode_ml"].append(t2 - t1)
        parts["goals_ml"].append(t3 - t2)
    res = {k: stats(v) for k, v in times.items()}
    result = {
        "benchmark": "predictor_latency",
        "command": "python -m benchmarks.predictor_latency " + " ".join(argv or []),
        "model": args.onnx,
        "calls": args.calls,
        "decode_steps": steps,
        "K": K,
        "objects": len(CUBES),
        "threads": 1,
        "latency": res,
        "onnxruntime_ml_parts": {k: stats(v) for k, v in parts.items()},
        "speedup_p50": {
            m: round(res[f"torch_eager_{m}"]["p50_ms"] / res[f"onnxruntime_{m}"]["p50_ms"], 2)
            for m in ("ml", "all")
        },
        "targets": {"ml_goals_p99_ms": 0.3, "all_modes_p99_ms": 1.0, "speedup": 5.0},
        "machine": machine(),
    }
    save_json(result, args.out)
    for k, v in res.items():
        print(f"{k:22s} p50 {v['p50_ms']:.3f}  p99 {v['p99_ms']:.3f}  max {v['max_ms']:.3f} ms")
    print(f"speed-up (p50) {result['speedup_p50']}  -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
