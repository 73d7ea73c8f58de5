"""Training throughput per model kind: samples per second on this machine's 2 cores.

    python -m benchmarks.train_throughput --data data/traj100k \
        --out results/prediction/train_throughput.json

Times ``--iterations`` optimiser steps (after 5 warm-up steps) of each kind with the settings of
the shipped runs (batch 256, 2 torch threads), on windows drawn exactly as training draws them.
Also copies the wall time to the best epoch from each shipped model's record (``--records``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks._machine import machine, save_json


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", default="data/traj100k")
    ap.add_argument("--iterations", type=int, default=60)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--set", action="append", default=[], help="rt overrides, as for rtctl train --set"
    )
    ap.add_argument(
        "--records",
        nargs="*",
        default=[
            "models/rt-traj100k/record.json",
            "models/lstm-traj100k/record.json",
            "models/mlp-traj100k/record.json",
        ],
    )
    ap.add_argument("--out", default="results/prediction/train_throughput.json")
    args = ap.parse_args(argv)

    import torch

    from export.dataset import sample_windows, sequence_bank
    from export.train import TrainConfig, _build, apply_overrides, batch_loss
    from rtctl import data, splits

    torch.set_num_threads(args.threads)
    ts = data.load(args.data)
    bank = sequence_bank(ts.subset(splits.split(ts)["train"]))
    w = sample_windows(bank, np.random.default_rng(0))
    H = torch.from_numpy(w.history.astype(np.float32))
    F = torch.from_numpy(w.future.astype(np.float32))
    res = {}
    for kind in ("rt", "lstm", "mlp"):
        cfg = apply_overrides(TrainConfig(model=kind, threads=args.threads), args.set)
        torch.manual_seed(0)
        model = _build(cfg)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        B = cfg.batch_size
        times = []
        for i in range(args.iterations + 5):
            idx = slice((i * B) % (len(w) - B), (i * B) % (len(w) - B) + B)
            t = time.perf_counter()
            loss, _ = batch_loss(model, kind, H[idx], F[idx], i + 1, cfg)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_value_(model.parameters(), 1.0)
            opt.step()
            if i >= 5:
                times.append(time.perf_counter() - t)
        med = float(np.median(times))
        res[kind] = {
            "iterations": args.iterations,
            "batch": B,
            "median_s_per_iteration": round(med, 5),
            "samples_per_s": round(B / med, 1),
            "epoch_s": round(len(bank) / B * med, 1),
            "parameters": sum(p.numel() for p in model.parameters()),
        }
        print(
            f"{kind:5s} {B / med:9.0f} samples/s  ({med * 1e3:.1f} ms/it, "
            f"epoch ~{res[kind]['epoch_s']:.0f} s)"
        )
    shipped = {}
    for r in args.records:
        p = Path(r)
        if p.is_file():
            rec = json.loads(p.read_text())
            best = rec.get("best") or {}
            shipped[p.name] = {
                "command": rec.get("command"),
                "wall_s_total": rec.get("wall_s"),
                "best_epoch": best.get("epoch"),
                "wall_s_to_best": best.get("wall_s"),
                "status": rec.get("status"),
            }
    result = {
        "benchmark": "train_throughput",
        "command": "python -m benchmarks.train_throughput " + " ".join(argv or []),
        "train_sequences": len(bank),
        "threads": args.threads,
        "rt_overrides": args.set,
        "kinds": res,
        "shipped_runs": shipped,
        "machine": machine(),
    }
    save_json(result, args.out)
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
