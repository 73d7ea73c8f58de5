"""Prediction latency of the deploy path: onnxruntime vs PyTorch eager, one thread.

    python -m benchmarks.predictor_latency --calls 10000 \
        --out results/latency/predictor_latency.json

Each call is what a controller does on a model tick: features from the last 10 positions,
encode, decode (the most likely mode only, or all K modes) over the graph's decode steps, and
the table-plane goal probabilities of 4 objects (rtctl.goals, numpy; ``--goal-method``). The
histories are seeded reaches toward the paper's cubes. PyTorch eager runs the same model, the
same steps and the same goal code on the same inputs. The runtimes alternate in blocks of
``--block`` calls (machine noise hits both alike; each block runs warm, as a library call in a
tight loop: the in-situ, cache-cold figures are in benchmarks/bench_step.py). Two models: the
shipped K = 1 one (``--onnx``/``--checkpoint``; "all modes" = its one mode) and the paper's
K = 25 configuration (``--onnx-k25``/``--checkpoint-k25``), whose all-modes call decodes 25.
Reported: p50 / p99 / max [ms] per variant, and the p50 ratios.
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
    ap.add_argument("--onnx", default="rt-traj100k")
    ap.add_argument("--checkpoint", default="models/rt-traj100k/model.pt")
    ap.add_argument("--onnx-k25", default="models/rt-traj100k-run1/model.onnx")
    ap.add_argument("--checkpoint-k25", default="models/rt-traj100k-run1/model.pt")
    ap.add_argument("--goal-method", choices=("analytic", "grid"), default="analytic")
    ap.add_argument("--block", type=int, default=50, help="calls per runtime in a row")
    ap.add_argument("--calls", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/latency/predictor_latency.json")
    args = ap.parse_args(argv)
    from rtctl.goals import GoalConfig

    gcfg = GoalConfig(method=args.goal_method)
    hs = histories(args.calls, args.seed)
    res, parts = measure(args.onnx, args.checkpoint, ("ml", "all"), hs, gcfg, args.block)
    res25, _ = measure(args.onnx_k25, args.checkpoint_k25, ("ml", "all"), hs, gcfg, args.block)
    latency = {**res, **{f"k25_{k}": v for k, v in res25.items()}}
    speed = {
        name: round(
            latency[f"{p}torch_eager_{m}"]["p50_ms"] / latency[f"{p}onnxruntime_{m}"]["p50_ms"], 2
        )
        for p, tag in (("", "k1"), ("k25_", "k25"))
        for m in ("ml", "all")
        for name in (f"{tag}_{m}",)
    }
    result = {
        "benchmark": "predictor_latency",
        "command": "python -m benchmarks.predictor_latency " + " ".join(argv or []),
        "models": {"k1": args.onnx, "k25": args.onnx_k25},
        "calls": args.calls,
        "block": args.block,
        "goal_method": args.goal_method,
        "objects": len(CUBES),
        "threads": 1,
        "latency": latency,
        "onnxruntime_ml_parts_k1": parts,
        "speedup_p50": speed,
        "targets": {"ml_goals_p99_ms": 0.3, "all_modes_p99_ms": 1.0, "speedup": 5.0},
        "machine": machine(),
    }
    save_json(result, args.out)
    for k, v in latency.items():
        print(f"{k:26s} p50 {v['p50_ms']:.3f}  p99 {v['p99_ms']:.3f}  max {v['max_ms']:.3f} ms")
    for k, v in parts.items():
        print(f"  onnxruntime k1 {k:10s} p50 {v['p50_ms']:.3f}  p99 {v['p99_ms']:.3f} ms")
    print(f"speed-up (p50) {speed}  -> {args.out}")
    return 0


def measure(onnx_path, ckpt_path, modes, hs, gcfg, block) -> tuple[dict, dict]:
    """Latency of ``ort_call``/``torch_call`` for each of ``modes`` over histories ``hs``."""
    import torch

    from export import checkpoint
    from export.model import standardise
    from rtctl.features import history_states
    from rtctl.goals import goals_from_prediction, infer_goals
    from rtctl.predictor import Predictor
    from rtctl.progress import Progress

    torch.set_num_threads(1)
    pred = Predictor(onnx_path)
    model, _ = checkpoint.load(ckpt_path)
    steps, K = pred.decode_steps, pred.K
    eye = torch.eye(K)

    def ort_call(h: np.ndarray, m: str):
        out = pred.decode(pred.encode(h), m)[0]
        return goals_from_prediction(out, CUBES, gcfg)

    @torch.no_grad()
    def torch_call(h: np.ndarray, m: str):
        x = torch.from_numpy(history_states(h)[None]).float()
        x_st, mask, present, p0 = standardise(x, model.cfg)
        hx = model.encode(x_st, mask)
        prob = torch.softmax(model.prior_logits(hx), -1)
        z = eye[prob.argmax(-1)][:, None] if m == "ml" else eye[None]
        o = model.decode(hx, z, present, None, horizon=steps)
        pos = model.positions(o["a"], p0)[0].numpy()
        L = o["L"][0] / model.cfg.scale
        cov = (model.cfg.dt**2 * torch.cumsum(L @ L.transpose(-1, -2), 1)).numpy()
        w = prob[0].numpy()[[int(prob.argmax())]] if m == "ml" else prob[0].numpy()
        return infer_goals(p0[0].numpy() / model.cfg.scale, w, pos, cov, CUBES, gcfg)

    # the two paths agree (so the timing compares the same work)
    for i in range(5):
        a, b = ort_call(hs[i], "all"), torch_call(hs[i], "all")
        assert np.allclose(a.probs, b.probs, atol=1e-4, rtol=1e-3), (a.probs, b.probs)
    for _ in range(100):  # warm-up
        for m in modes:
            ort_call(hs[0], m), torch_call(hs[0], m)
    calls = {"onnxruntime": ort_call, "torch_eager": torch_call}
    times: dict[str, list[float]] = {f"{r}_{m}": [] for r in calls for m in modes}
    bar = Progress(len(hs), desc=f"latency K={K}", unit="call")
    pc = time.perf_counter
    for i0 in range(0, len(hs), block):
        for m in modes:
            for r, f in calls.items():
                ts = times[f"{r}_{m}"]
                for h in hs[i0 : i0 + block]:
                    t = pc()
                    f(h, m)
                    ts.append(pc() - t)
        bar.update(min(block, len(hs) - i0))
    bar.close()
    # the pieces of the onnxruntime most-likely call, for the record
    parts: dict[str, list[float]] = {"encode": [], "decode_ml": [], "goals_ml": []}
    for h in hs[:2000]:
        t0 = pc()
        enc = pred.encode(h)
        t1 = pc()
        out = pred.decode(enc, "ml")[0]
        t2 = pc()
        goals_from_prediction(out, CUBES, gcfg)
        t3 = pc()
        parts["encode"].append(t1 - t0)
        parts["decode_ml"].append(t2 - t1)
        parts["goals_ml"].append(t3 - t2)
    return {k: stats(v) for k, v in times.items()}, {k: stats(v) for k, v in parts.items()}


if __name__ == "__main__":
    raise SystemExit(main())
