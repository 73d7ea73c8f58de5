"""Does the history rate explain RT's shared-autonomy result? A probe on tuning operators.

    python -m benchmarks.history_probe --seeds 2000 2010 --out results/history_probe.json

The authors' loop only iterates while a button is held, so its history has no standing-still
samples; ours samples every 0.1 s (``ControllerConfig.history="always"``). This runs RT mode
through the lockstep HIL harness for operators ``range(*seeds)`` (seeds disjoint from the
study's reported 0-9), one round each, with ``history="always"`` and ``"pressing"``, and
reports success, mean time and inputs per trial and mean path per round.
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks._machine import machine, save_json


def probe(history: str, seeds: range, model: str) -> dict:
    from hil.run import run

    times, inputs, paths, ok = [], [], [], 0
    for seed in seeds:
        r = run(
            mode="rt",
            model=model,
            rounds=1,
            seed=seed,
            controller={"history": history},
            progress=False,
        )
        good = [t for t in r["trials"] if t["success"]]
        ok += len(good)
        times.append(np.mean([t["time_s"] for t in good]))
        inputs.append(np.mean([t["inputs"] for t in good]))
        paths.append(sum(t["path_m"] for t in r["trials"]))
    return {
        "history": history,
        "success": f"{ok}/{4 * len(seeds)}",
        "time_s": round(float(np.mean(times)), 3),
        "inputs": round(float(np.mean(inputs)), 2),
        "path_per_round_m": round(float(np.mean(paths)), 4),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs=2, default=[2000, 2010], metavar=("FIRST", "END"))
    ap.add_argument("--model", default="models/rt-traj100k.onnx")
    ap.add_argument("--out", default="results/history_probe.json")
    args = ap.parse_args(argv)
    seeds = range(*args.seeds)
    rows = [probe(h, seeds, args.model) for h in ("always", "pressing")]
    for r in rows:
        print(r)
    save_json(
        {
            "benchmark": "history_probe",
            "command": "python -m benchmarks.history_probe " + " ".join(argv or []),
            "operator_seeds": [seeds.start, seeds.stop],
            "rows": rows,
            "machine": machine(),
        },
        args.out,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
