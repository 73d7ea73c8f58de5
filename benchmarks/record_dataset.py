"""Record a generated dataset's manifest figures (not its data) under results/.

    python benchmarks/record_dataset.py data/traj100k --out results/data/traj100k.json

Keeps the count, discard rate, wall time of the run that finished it, worker count, settings,
statistics and the summed per-phase worker time; drops the per-shard list.
"""

from __future__ import annotations

import argparse
import json

from benchmarks._machine import machine, save_json
from rtctl import data


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("path")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    m = data.read_manifest(args.path)
    if not m.get("complete"):
        raise SystemExit(f"{args.path}: dataset incomplete")
    shards = m["shards"]
    phases = {k: round(sum(s["phases_s"][k] for s in shards), 1) for k in shards[0]["phases_s"]}
    runs = m.get("runs", [])
    result = {
        "command": f"python benchmarks/record_dataset.py {args.path} --out {args.out}",
        "machine": machine(),
        "count": m["count"],
        "shards": len(shards),
        "attempts": m["attempts"],
        "discarded": m["discarded"],
        "discard_rate": m["discard_rate"],
        "wall_s_last_run": m["wall_s_last_run"],
        "workers_last_run": m["workers_last_run"],
        # a run that resumed made fewer than all; older manifests have no "runs" (one run)
        "trajectories_per_s_last_run": round(
            (runs[-1]["trajectories"] if runs else m["count"]) / m["wall_s_last_run"], 2
        ),
        "runs": runs,
        "worker_seconds_by_phase": phases,
        "config": m["config"],
        "statistics": m["statistics"],
    }
    save_json(result, args.out)
    print(
        json.dumps(
            {
                k: result[k]
                for k in ("count", "discard_rate", "wall_s_last_run", "trajectories_per_s_last_run")
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
