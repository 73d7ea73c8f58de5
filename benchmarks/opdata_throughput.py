"""Operator-data generator throughput, and how close its kinematic harness is to the HIL.

    python -m benchmarks.opdata_throughput --out results/data/opdata_throughput.json

1. **Throughput**: ``datagen.operators.generate`` on ``--workers`` processes into a temporary
   directory, per assistance mode alone and for the default mix (every style, mode and family):
   trials/s, CPU-s per trial, and the projected wall time for 20,000 trials. Shards of
   ``--trials / workers`` (the generator's default is 100; a smaller shard pays the RT model's
   load more often, so the projection is a little pessimistic).
2. **Kinematic vs HIL**: for operator seeds ``0 .. --seeds - 1`` in teleop, one round of the
   paper's table by ``hil.run.run`` (lockstep, PyBullet + CAN, 250 Hz) and by
   ``hil.run.kinematic.run`` of the same ``RunConfig`` at 250 Hz and at the generator's 100 Hz.
   The first trial of a seed starts from the same state with the same operator draws: its time,
   inputs, path and outcome are compared trial for trial, with how many 0.1 s operator ticks
   pass before the two runs' inputs first differ and the largest grasp-point gap until then.
   Later trials diverge (the operator's noise draws follow what it sees), so over all trials the
   means are compared.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace

import numpy as np

from benchmarks._machine import machine, save_json
from datagen.operators import OperatorDataConfig, generate
from hil.run import kinematic
from hil.run.config import RunConfig
from rtctl import data, vocab

TARGET_TRIALS = 20_000


def throughput(trials: int, workers: int, modes: tuple[str, ...], rate_hz: float) -> dict:
    cfg = OperatorDataConfig(
        n=trials, seed=7, modes=modes, shard_size=max(1, trials // workers), rate_hz=rate_hz
    )
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        m = generate(cfg, d, workers=workers, progress=False)
        wall = time.perf_counter() - t0
        ts = data.load(d)
    cpu = sum(s["phases_s"]["cpu"] for s in m["shards"])
    return {
        "modes": list(modes),
        "trials": trials,
        "wall_s": round(wall, 2),
        "trials_per_s": round(trials / wall, 3),
        "cpu_s_per_trial": round(cpu / trials, 4),
        "sim_s_per_trial": round(float(ts.lengths.mean()) / 20, 2),
        "success_rate": m["statistics"]["operator"]["success_rate"],
        "projected_20k_min": round(TARGET_TRIALS / (trials / wall) / 60, 1),
        # on otherwise idle cores: the CPU cost per trial spread over the workers
        "projected_20k_min_idle": round(TARGET_TRIALS * cpu / trials / workers / 60, 1),
        "load_average_before_after": [round(load0, 2), round(os.getloadavg()[0], 2)],
    }


def _metrics(t) -> dict:
    return {
        "goal": t.goal,
        "grasped": t.grasped,
        "success": t.success,
        "time_s": round(t.time_s, 3),
        "inputs": t.inputs,
        "path_m": round(t.path_m, 4),
    }


def _agreement(a, b) -> dict:
    """Operator ticks until the two first trials' inputs differ, the grasp-point gap before."""
    n = min(len(a.buttons), len(b.buttons))
    same = next((k for k in range(n) if a.buttons[k] != b.buttons[k]), n)
    gap = np.linalg.norm(np.array(a.path[:same]) - np.array(b.path[:same]), axis=1)
    return {"ticks_same_input": same, "max_gap_mm_before": round(float(gap.max()) * 1e3, 2)}


def _means(trials) -> dict:
    ok = [t for t in trials if t.success]
    return {
        "trials": len(trials),
        "success_rate": round(len(ok) / len(trials), 3),
        "time_s": round(float(np.mean([t.time_s for t in ok])), 3),
        "inputs": round(float(np.mean([t.inputs for t in ok])), 2),
        "path_m": round(float(np.mean([t.path_m for t in ok])), 4),
        "path_over_straight": round(
            float(np.sum([t.path_m for t in ok]) / np.sum([t.straight_m for t in ok])), 3
        ),
    }


def compare(seeds: int, mode: str, rate_hz: float) -> dict:
    from hil.run import run as hil_run

    runs: dict[str, list] = {"hil_250hz": [], "kinematic_250hz": [], f"kinematic_{rate_hz:g}hz": []}
    cpu = dict.fromkeys(runs, 0.0)
    first = []
    for seed in range(seeds):
        cfg = RunConfig(mode=mode, seed=seed, rounds=1, record_paths=True)
        got = {}
        for name, fn in (
            ("hil_250hz", lambda c=cfg: hil_run(c).trials),
            ("kinematic_250hz", lambda c=cfg: kinematic.run(c)),
            (f"kinematic_{rate_hz:g}hz", lambda c=cfg: kinematic.run(replace(c, rate_hz=rate_hz))),
        ):
            t0 = time.process_time()
            got[name] = fn()
            cpu[name] += time.process_time() - t0
            runs[name] += got[name]
        h = got["hil_250hz"][0]
        row = {"seed": seed, "hil_250hz": _metrics(h)}
        for name in list(runs)[1:]:
            k = got[name][0]
            row[name] = _metrics(k) | _agreement(h, k)
            row[name]["d_time_s"] = round(k.time_s - h.time_s, 3)
            row[name]["d_path_m"] = round(k.path_m - h.path_m, 4)
        first.append(row)
    out: dict = {"mode": mode, "seeds": seeds, "first_trials": first}
    for name, trials in runs.items():
        out[name] = _means(trials) | {"cpu_s_per_trial": round(cpu[name] / len(trials), 3)}
    for name in list(runs)[1:]:
        d = [r[name] for r in first]
        out[f"first_trial_{name}_vs_hil"] = {
            "same_outcome": sum(r[name]["grasped"] == r["hil_250hz"]["grasped"] for r in first),
            "mean_abs_d_time_s": round(float(np.mean([abs(x["d_time_s"]) for x in d])), 3),
            "mean_abs_d_path_m": round(float(np.mean([abs(x["d_path_m"]) for x in d])), 4),
            "mean_ticks_same_input": round(float(np.mean([x["ticks_same_input"] for x in d])), 1),
            "max_gap_mm_before": max(x["max_gap_mm_before"] for x in d),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=160, help="trials per throughput run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rate", type=float, default=100.0, help="the generator's rate [Hz]")
    ap.add_argument("--seeds", type=int, default=6, help="operator seeds for the HIL comparison")
    ap.add_argument("--out", default="results/data/opdata_throughput.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    res: dict = {"machine": machine(), "rate_hz": args.rate, "workers": args.workers}
    res["throughput"] = {}
    for modes in (("teleop",), ("maxent",), ("rt",), vocab.ASSIST_MODES):
        name = "mix" if len(modes) > 1 else modes[0]
        r = throughput(args.trials, args.workers, modes, args.rate)
        res["throughput"][name] = r
        print(
            f"{name:7s} {r['trials_per_s']:.2f} trials/s ({r['cpu_s_per_trial']:.3f} CPU-s, "
            f"{r['sim_s_per_trial']:.1f} s simulated per trial) -> 20k in "
            f"{r['projected_20k_min']:.0f} min ({r['projected_20k_min_idle']:.0f} on idle cores)"
        )
    res["kinematic_vs_hil"] = compare(args.seeds, "teleop", args.rate)
    for k, v in res["kinematic_vs_hil"].items():
        if k.startswith(("hil_", "kinematic_", "first_trial_")):
            print(k, v)
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    save_json(res, args.out)
    print(f"wrote {args.out} ({res['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
