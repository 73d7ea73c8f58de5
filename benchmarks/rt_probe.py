"""Controller options that might explain or fix RT's shared-autonomy result, probed on
tuning operators (seeds disjoint from the study's reported 0-9).

    python -m benchmarks.rt_probe --seeds 2000 2010 --out results/prediction/rt_probe.json

Each variant runs through the lockstep HIL harness for operators ``range(*seeds)``, one round
each; reported: success, mean time and inputs per trial, mean path per round. Variants: RT as
shipped; ``history="pressing"`` (history samples only while a button is held, as the authors'
loop, which only iterates then); ``goal_fusion`` (the change-of-intent study's remedy: the
predictions' goal maps fused recursively, normalised) with forgetting 0.5 / 0.8 and gamma
0.6 / 1.0 (gamma 1.3 was tuned on the grid map's unnormalised scale); MaxEnt (state-updating)
as the reference.
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks._machine import machine, save_json

VARIANTS: dict[str, dict] = {
    "rt": {},
    "rt history=pressing": {"history": "pressing"},
    "rt fusion 0.5, gamma 0.6": {"goal_fusion": 0.5, "gamma": 0.6},
    "rt fusion 0.5, gamma 1.0": {"goal_fusion": 0.5, "gamma": 1.0},
    "rt fusion 0.8, gamma 0.6": {"goal_fusion": 0.8, "gamma": 0.6},
    "rt fusion 0.8, gamma 1.0": {"goal_fusion": 0.8, "gamma": 1.0},
    "maxent": {"mode": "maxent"},
}


def probe(name: str, seeds: range, model: str) -> dict:
    from dataclasses import replace

    from hil.run import RunConfig, run
    from rtctl.assist import AssistConfig

    opts = dict(VARIANTS[name])
    mode = opts.pop("mode", "rt")
    if "gamma" in opts:
        opts["assist"] = replace(AssistConfig(), gamma=opts.pop("gamma"))

    times, inputs, paths, ok = [], [], [], 0
    for seed in seeds:
        cfg = RunConfig(
            mode=mode, model=model if mode == "rt" else None, seed=seed, controller=opts
        )
        r = run(cfg).to_dict()
        good = [t for t in r["trials"] if t["success"]]
        ok += len(good)
        times.append(np.mean([t["time_s"] for t in good]))
        inputs.append(np.mean([t["inputs"] for t in good]))
        paths.append(sum(t["path_m"] for t in r["trials"]))
    return {
        "variant": name,
        "success": f"{ok}/{4 * len(seeds)}",
        "time_s": round(float(np.mean(times)), 3),
        "inputs": round(float(np.mean(inputs)), 2),
        "path_per_round_m": round(float(np.mean(paths)), 4),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs=2, default=[2000, 2010], metavar=("FIRST", "END"))
    ap.add_argument("--model", default="rt-traj100k")
    ap.add_argument("--out", default="results/prediction/rt_probe.json")
    args = ap.parse_args(argv)
    seeds = range(*args.seeds)
    from rtctl.progress import Progress

    bar = Progress(len(VARIANTS), desc="rt probe", unit="variant")
    rows = []
    for name in VARIANTS:
        rows.append(probe(name, seeds, args.model))
        bar.update()
    bar.close()
    for r in rows:
        print(r)
    save_json(
        {
            "benchmark": "rt_probe",
            "command": "python -m benchmarks.rt_probe " + " ".join(argv or []),
            "operator_seeds": [seeds.start, seeds.stop],
            "rows": rows,
            "machine": machine(),
        },
        args.out,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
