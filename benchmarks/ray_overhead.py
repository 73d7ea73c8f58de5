"""What generating through Ray (``rtctl generate --ray``) costs against the local process pool.

    python -m benchmarks.ray_overhead --out results/data/ray_overhead.json

The same MMC dataset (``--n`` trajectories in shards of ``--shard-size``, seed 0) is made on
the same 2 cores, in alternation, ``--rounds`` times each:

* ``pool``: :func:`datagen.reaching.run_shards` with ``workers=2`` (``--workers 2``);
* ``ray``: the same call with ``ray=`` a ``ray.cluster_utils.Cluster`` on this machine
  (every process on 127.0.0.1, no dashboard, no usage statistics): 1 node of 2 CPUs, then
  2 simulated nodes of 1 CPU each.

Both run twice: with the workers' BLAS threads as a user gets them (Ray sets
``OMP_NUM_THREADS=1`` in its workers; the pool's keep OpenBLAS's one thread a core) and with
one thread each in both. Wall time is the whole call (pool start or Ray connect included; the
cluster's own start, ``ray start`` on a real cluster, is reported apart). Every run's shards
are checked byte for byte against the first pool run's. ``overhead`` is pool trajectories/s
over Ray's (target <= 1.1). The shards themselves need not run at the same speed in the two
(on this machine, shared with other work, Ray's workers made theirs faster), so
``overhead_busy`` compares only what each loses outside shards: the share of the CPUs' wall
time spent inside a shard, pool over Ray.

``on_paper`` takes the measured per-shard compute time, shard bytes and the driver's
write+verify+manifest time per shard to the point where one driver stops keeping up: at
``cpus_at_driver_limit`` CPUs the cluster makes shards as fast as the driver takes them (disk
only, and with each shard's bytes also received over a 1 or 10 Gbit/s link first).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._machine import machine, save_json

GBIT = 1e9 / 8  # [B/s]


def _files(d: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(d.glob("shard-*.npz"))}


def _one(cfg, out: Path, ray: str | None) -> dict:
    from datagen.reaching import generate_shard, run_shards

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    m = run_shards(cfg, out, generate_shard, workers=2, progress=False, ray=ray)
    wall = time.perf_counter() - t0
    run = m["runs"][-1]
    rec = {
        "wall_s": round(wall, 3),
        "traj_per_s": round(cfg.n / wall, 2),
        "shard_compute_s_mean": round(float(np.mean([s["wall_s"] for s in m["shards"]])), 3),
        # the share of the 2 CPUs' wall time spent inside a shard (the rest: start, scheduling,
        # transfers, writes)
        "busy_share": round(sum(s["wall_s"] for s in m["shards"]) / (2 * wall), 4),
        "retried": len(run.get("ray", {}).get("retried", [])),
    }
    if ray is not None:
        r = run["ray"]
        shards = len(m["shards"])
        rec["connect_s"] = r["connect_s"]
        rec["driver_s_per_shard"] = {
            "write_verify": round(r["driver_write_verify_s"] / shards, 5),
            "manifest": round(r["driver_manifest_s"] / shards, 5),
        }
        rec["cpus_per_node"] = [node["cpus"] for node in r["nodes"]]
    return rec


def _layout(cfg, nodes: int, rounds: int, work: Path, reference: dict[str, bytes] | None) -> dict:
    """Start a cluster of ``nodes`` simulated nodes (2 CPUs in all), alternate pool and Ray
    runs ``rounds`` times each, stop it."""
    from ray.cluster_utils import Cluster

    cpus = 2 // nodes
    t0 = time.perf_counter()
    head = {"num_cpus": cpus, "node_ip_address": "127.0.0.1", "include_dashboard": False}
    c = Cluster(initialize_head=True, head_node_args=head)
    try:
        for _ in range(nodes - 1):
            c.add_node(num_cpus=cpus, node_ip_address="127.0.0.1")
        c.wait_for_nodes(timeout=60)
        start_s = time.perf_counter() - t0
        runs: dict[str, list[dict]] = {"pool": [], "ray": []}
        for _ in range(rounds):
            for name, ray in (("pool", None), ("ray", c.address)):
                out = work / f"{name}-{nodes}"
                runs[name].append(_one(cfg, out, ray))
                files = _files(out)
                reference = reference or files
                runs[name][-1]["identical_to_pool"] = files == reference
    finally:
        c.shutdown()
    pool = float(np.median([r["traj_per_s"] for r in runs["pool"]]))
    ray_ = float(np.median([r["traj_per_s"] for r in runs["ray"]]))
    connect = float(np.median([r["connect_s"] for r in runs["ray"]]))
    busy = {k: float(np.median([r["busy_share"] for r in runs[k]])) for k in runs}
    t_pool, t_ray = cfg.n / pool, cfg.n / ray_
    return {
        "nodes": nodes,
        "cpus_per_node": cpus,
        "cluster_start_s": round(start_s, 2),
        "pool_traj_per_s": round(pool, 2),
        "ray_traj_per_s": round(ray_, 2),
        "overhead": round(pool / ray_, 3),
        # the driver's connect is once per run, whatever its size
        "ray_connect_s": round(connect, 3),
        "overhead_without_connect": round((t_ray - connect) / t_pool, 3),
        # what each path loses outside shards, whatever the shards themselves cost
        "pool_busy_share": round(busy["pool"], 4),
        "ray_busy_share": round(busy["ray"], 4),
        "overhead_busy": round(busy["pool"] / busy["ray"], 3),
        # CPU-slot seconds Ray adds per shard: the wall difference (connect apart) over the shards
        "ray_cost_per_shard_s": round((t_ray - connect - t_pool) * 2 / cfg.n_shards, 3),
        "identical": all(r["identical_to_pool"] for rs in runs.values() for r in rs),
        "runs": runs,
    }


def manifest_rewrite_s(manifest: Path, shards: int, reps: int = 5) -> float:
    """The driver's manifest rewrite after each shard, for a manifest of ``shards`` records
    (copies of a measured run's; a million trajectories in shards of 500 is 2,000) [s]."""
    from datagen.shards import _write_json

    m = json.loads(manifest.read_text())
    m["shards"] = [dict(m["shards"][0], index=i) for i in range(shards)]
    with tempfile.TemporaryDirectory(prefix="ray-overhead-manifest-") as d:
        times = []
        for _ in range(reps):
            t = time.perf_counter()
            _write_json(Path(d) / "manifest.json", m)
            times.append(time.perf_counter() - t)
    return float(np.median(times))


def on_paper(cfg, layouts: list[dict], shard_bytes: float, manifest_2000_s: float) -> dict:
    """The driver's limit, from the measured per-shard figures: at this shard size, and at the
    default 500 trajectories a shard (compute, bytes and write time scaled by the trajectory
    count; the manifest rewrite measured at the 2,000 shards of a million trajectories)."""
    ray_runs = [r for lay in layouts for r in lay["runs"]["ray"]]
    compute = float(np.median([r["shard_compute_s_mean"] for r in ray_runs]))
    wv = float(np.median([r["driver_s_per_shard"]["write_verify"] for r in ray_runs]))
    man = float(np.median([r["driver_s_per_shard"]["manifest"] for r in ray_runs]))
    out = {
        "shard_size": cfg.shard_size,
        "shard_compute_s": round(compute, 3),
        "shard_bytes": int(shard_bytes),
        "driver_write_verify_s_per_shard": round(wv, 5),
        "driver_manifest_s_per_shard": round(man, 5),
        "driver_manifest_s_at_2000_shards": round(manifest_2000_s, 5),
        "driver_write_MB_per_s": round(shard_bytes / wv / 1e6, 1),
    }
    scale = 500 / cfg.shard_size
    limits = {}
    for name, link in (("disk", None), ("1GbE", GBIT), ("10GbE", 10 * GBIT)):
        for size, k, m_s in ((cfg.shard_size, 1.0, man), (500, scale, manifest_2000_s)):
            t_driver = wv * k + m_s + (shard_bytes * k / link if link else 0.0)
            limits[f"{name}_shard{size}"] = {
                "driver_shards_per_s": round(1 / t_driver, 1),
                "driver_traj_per_s": round(size / t_driver),
                "cpus_at_driver_limit": round(compute * k / t_driver),
            }
    out["limits"] = limits
    return out


def _print(label: str, block: dict) -> None:
    for lay in block["layouts"]:
        print(
            f"[{label}] {lay['nodes']} node(s) x {lay['cpus_per_node']} CPU: pool "
            f"{lay['pool_traj_per_s']} traj/s, Ray {lay['ray_traj_per_s']} traj/s, overhead "
            f"{lay['overhead']:.3f}x ({lay['overhead_without_connect']:.3f}x without the "
            f"{lay['ray_connect_s']} s connect), busy {lay['pool_busy_share']:.3f} vs "
            f"{lay['ray_busy_share']:.3f} = {lay['overhead_busy']:.3f}x, "
            f"{lay['ray_cost_per_shard_s']} s a shard; "
            f"identical: {lay['identical']}; cluster start {lay['cluster_start_s']} s"
        )
    p = block["on_paper"]
    lim = p["limits"]
    print(
        f"[{label}] per shard of {p['shard_size']}: compute {p['shard_compute_s']} s, "
        f"{p['shard_bytes'] / 1e3:.0f} kB, driver write+verify "
        f"{1e3 * p['driver_write_verify_s_per_shard']:.2f} ms + manifest "
        f"{1e3 * p['driver_manifest_s_per_shard']:.2f} ms ({p['driver_write_MB_per_s']} MB/s; "
        f"manifest at 2,000 shards {1e3 * p['driver_manifest_s_at_2000_shards']:.1f} ms); "
        f"the driver keeps up to {lim['disk_shard500']['cpus_at_driver_limit']} CPUs "
        f"(shards of 500, disk), {lim['1GbE_shard500']['cpus_at_driver_limit']} over 1 GbE, "
        f"{lim['10GbE_shard500']['cpus_at_driver_limit']} over 10 GbE"
    )


#: The workers' BLAS threads: as a user gets them (Ray sets OMP_NUM_THREADS=1 in its workers,
#: the pool's workers keep OpenBLAS's default of one a core), then one each in both.
SETTINGS = {"as_shipped": None, "one_blas_thread": "1"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=160, help="trajectories per run")
    ap.add_argument("--shard-size", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2, help="pool and Ray runs per layout")
    ap.add_argument("--out", default="results/data/ray_overhead.json")
    args = ap.parse_args(argv)
    # loopback only: the driver resolves 127.0.0.1 to itself (read when ray is first imported)
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    from datagen.reaching import GeneratorConfig

    cfg = GeneratorConfig(n=args.n, shard_size=args.shard_size, seed=0)
    blocks: dict[str, dict] = {}
    omp = os.environ.pop("OMP_NUM_THREADS", None)
    with tempfile.TemporaryDirectory(prefix="ray-overhead-") as d:
        work = Path(d)
        reference = None
        for label, threads in SETTINGS.items():
            if threads is not None:  # inherited by the pool's workers and the Ray nodes
                os.environ["OMP_NUM_THREADS"] = threads
            layouts = []
            for nodes in (1, 2):
                layouts.append(_layout(cfg, nodes, args.rounds, work, reference))
                reference = _files(work / "pool-1")
            shard_bytes = float(np.mean([len(b) for b in reference.values()]))
            manifest_2000 = manifest_rewrite_s(work / "pool-1" / "manifest.json", 2000)
            blocks[label] = {
                "omp_num_threads": threads,
                "layouts": layouts,
                "on_paper": on_paper(cfg, layouts, shard_bytes, manifest_2000),
            }
            os.environ.pop("OMP_NUM_THREADS", None)
    if omp is not None:
        os.environ["OMP_NUM_THREADS"] = omp
    result = {
        "machine": machine(),
        "command": "python -m benchmarks.ray_overhead "
        f"--n {args.n} --shard-size {args.shard_size} --rounds {args.rounds}",
        "config": {"n": cfg.n, "shard_size": cfg.shard_size, "seed": cfg.seed, "cpus": 2},
        **blocks,
    }
    save_json(result, args.out)
    for label, block in blocks.items():
        _print(label, block)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
