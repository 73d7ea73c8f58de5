"""Generator throughput and where the time goes.

    python benchmarks/datagen_throughput.py --n 2000 --workers 2 \
        --out results/data/datagen_throughput.json

1. Runs ``datagen.reaching.generate`` for ``--n`` trajectories on ``--workers`` processes into a
   temporary directory: trajectories/s, simulated ticks/s, the projected time for 100,000, and
   the per-phase split each worker measured (physics = PyBullet steps, qp = MMC kinematics +
   QP, record = reading the pose and joints, reset = respawning cubes and the arm).
2. Micro-benchmarks on one core, on states taken from those trajectories: one physics tick
   (5 steps), the MMC tick per QP backend, and its kinematics part alone (median and p90 [us]).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np

from benchmarks._machine import machine, save_json
from datagen.reaching import GeneratorConfig, generate
from hil.world.mmc import MMC, SOLVERS, MMCConfig
from hil.world.panda import PandaWorld
from rtctl import data
from rtctl.kinematics import PandaKinematics, Pose, manipulability_gradient


def _timeit(fn, items, repeat: int = 1) -> dict[str, float]:
    times = []
    for _ in range(repeat):
        for it in items:
            t = time.perf_counter_ns()
            fn(it)
            times.append(time.perf_counter_ns() - t)
    a = np.array(times) / 1e3
    return {
        "median_us": round(float(np.median(a)), 2),
        "p90_us": round(float(np.percentile(a, 90)), 2),
    }


def micro(ts: data.TrajectorySet, n_states: int = 3000) -> dict:
    kin = PandaKinematics()
    q = ts.extras["joint_pos"].astype(np.float64)
    rows = np.linspace(0, q.shape[0] - 1, min(n_states, q.shape[0])).astype(int)
    traj_of_row = np.searchsorted(ts.offsets, rows, side="right") - 1
    targets = [
        Pose(
            ts.extras["reach_point"][i].astype(np.float64),
            kin.ee_pose(q[ts.offsets[i + 1] - 1]).rotation,  # final orientation ~ the target's
        )
        for i in traj_of_row
    ]
    items = list(zip(q[rows], targets, strict=True))
    out: dict = {"states": len(items)}
    out["kinematics_jacobians"] = _timeit(lambda it: kin.jacobians(it[0]), items)
    J = [kin.jacobians(it[0])[1] for it in items]
    out["manipulability_gradient"] = _timeit(manipulability_gradient, J)
    # backends interleaved in rounds after a warm-up pass each, so none pays for going first
    mmcs = {s: MMC(kin, MMCConfig(solver=s)) for s in SOLVERS}
    for m in mmcs.values():
        for it in items[:200]:
            m.solve(*it)
    times: dict[str, list[float]] = {s: [] for s in SOLVERS}
    for _ in range(3):
        for s, m in mmcs.items():
            for it in items:
                t = time.perf_counter_ns()
                m.solve(*it)
                times[s].append((time.perf_counter_ns() - t) / 1e3)
    out["mmc_tick"] = {
        s: {
            "median_us": round(float(np.median(v)), 2),
            "p90_us": round(float(np.percentile(v, 90)), 2),
        }
        for s, v in times.items()
    }
    with PandaWorld() as world:
        world.spawn_objects(np.random.default_rng(0))
        world.reset_arm(q[rows[0]])
        rng = np.random.default_rng(1)
        cmds = [rng.uniform(-0.2, 0.2, 7) for _ in range(500)]
        out["physics_tick_5_steps"] = _timeit(world.command_tick, cmds)
        t = time.perf_counter()
        for _ in range(5):
            world.spawn_objects(rng)
        out["spawn_and_settle_ms"] = round((time.perf_counter() - t) / 5 * 1e3, 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--shard-size", type=int, default=250)
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--out", default="results/data/datagen_throughput.json")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        cfg = GeneratorConfig(n=args.n, seed=args.seed, shard_size=args.shard_size)
        t0 = time.perf_counter()
        m = generate(cfg, tmp, workers=args.workers, progress=True)
        wall = time.perf_counter() - t0
        ts = data.load(tmp)
        mic = micro(ts)
    shards = m["shards"]
    phases = {k: sum(s["phases_s"][k] for s in shards) for k in shards[0]["phases_s"]}
    worker_s = sum(s["wall_s"] for s in shards)
    phases["other"] = worker_s - sum(phases.values())
    sim_ticks = sum(s["simulated_ticks"] for s in shards)
    result = {
        "command": f"python benchmarks/datagen_throughput.py --n {args.n} --workers {args.workers}",
        "machine": machine(),
        "n": args.n,
        "workers": args.workers,
        "wall_s": round(wall, 2),
        "trajectories_per_s": round(args.n / wall, 2),
        "simulated_ticks_per_s": round(sim_ticks / wall, 1),
        "projected_100k_min": round(100_000 / (args.n / wall) / 60, 1),
        "target_trajectories_per_s": 28,
        "discard_rate": m["discard_rate"],
        "worker_time_split": {k: round(v / worker_s, 4) for k, v in phases.items()},
        "per_simulated_tick_us": {k: round(v / sim_ticks * 1e6, 1) for k, v in phases.items()},
        "micro": mic,
    }
    save_json(result, args.out)
    print(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "trajectories_per_s",
                    "projected_100k_min",
                    "worker_time_split",
                    "per_simulated_tick_us",
                )
            },
            indent=1,
        )
    )
    print(
        "MMC tick by backend [us, median]:", {k: v["median_us"] for k, v in mic["mmc_tick"].items()}
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
