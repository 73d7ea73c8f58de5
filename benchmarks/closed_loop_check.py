"""A small closed-loop check of candidate RT models and beliefs on the paper's table.

    python -m benchmarks.closed_loop_check --model rt-traj100k --model M2.onnx \
        --seeds 0-4 --out results/latency/closed_loop_check.json

Each variant (teleop; MaxEnt; RT with each model, with its own grid belief and with the
calibrated filter belief and the confidence goal weight, ``ControllerConfig(belief="filter")``
+ ``AssistConfig(w_g_rule="confidence")``) runs one lockstep HIL round per seed of the
six-button operator on the paper's four cubes. Reports success, mean time, inputs and path per
variant, paired over the same seeds. A quick look, not the benchmark: the shared-autonomy
benchmark (``rtctl study shared-autonomy --benchmark``) decides.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict

import numpy as np

from benchmarks._machine import machine, save_json


def _seeds(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b) + 1)) if b else [int(a)]


def one(job: tuple[str, str, str | None, bool, int]) -> dict:
    from hil.run import run
    from hil.run.config import RunConfig
    from rtctl.assist import AssistConfig

    name, mode, model, filt, seed = job
    ctl = {"belief": "filter", "assist": AssistConfig(w_g_rule="confidence")} if filt else {}
    cfg = RunConfig(mode=mode, model=model, seed=seed, controller=ctl)
    trials = [asdict(t) for t in run(cfg).trials]
    return {"variant": name, "seed": seed, "trials": trials}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", action="append", required=True, help="an exported RT model")
    ap.add_argument("--seeds", default="0-4", help="operator seeds, e.g. 0-4")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="results/latency/closed_loop_check.json")
    args = ap.parse_args(argv)
    variants = [("teleop", "teleop", None, False), ("maxent", "maxent", None, False)]
    for m in args.model:
        variants += [(f"rt {m}", "rt", m, False), (f"rt+filter {m}", "rt", m, True)]
    jobs = [(*v, s) for v in variants for s in _seeds(args.seeds)]
    t0 = time.monotonic()
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(pool.map(one, jobs))
    rows = {}
    for name, *_ in variants:
        ts = [t for r in runs if r["variant"] == name for t in r["trials"]]
        ok = [t for t in ts if t["success"]]
        rows[name] = {
            "trials": len(ts),
            "success": len(ok),
            "time_s": round(float(np.mean([t["time_s"] for t in ok])), 3) if ok else None,
            "inputs": round(float(np.mean([t["inputs"] for t in ok])), 2) if ok else None,
            "path_m": round(float(np.mean([t["path_m"] for t in ok])), 4) if ok else None,
            "time_with_penalty_s": round(
                float(np.mean([t["time_s"] if t["success"] else 40.0 for t in ts])), 3
            ),
        }
    save_json(
        {"machine": machine(), "seeds": args.seeds, "wall_s": round(time.monotonic() - t0, 1),
         "variants": rows, "runs": runs},
        args.out,
    )  # fmt: skip
    for name, r in rows.items():
        print(
            f"{name:<60} {r['success']}/{r['trials']} ok  time {r['time_s']} s  inputs "
            f"{r['inputs']}  path {r['path_m']} m  (penalised {r['time_with_penalty_s']} s)"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
