"""Real-time soak of the HIL loop: deadline misses and step latency over minutes.

    python -m benchmarks.hil_soak --minutes 10 --rate 250 --rates 500 1000 --variants freeze fifo

Runs ``hil.run`` in ``--realtime`` mode (monotonic-clock pacing, RT mode on the shipped model,
the virtual bus, a seeded operator) for ``--minutes`` at ``--rate``, then one minute at each of
``--rates``, once per process set-up variant (hil/run/pacing.py):

* ``freeze``: the default, the garbage collector frozen after set-up and at every trial;
* ``fifo``: the same under ``SCHED_FIFO`` priority 10 (needs root; reported when refused);
* ``nofreeze``: neither (the loop as it was before the freeze);
* ``processes``: the three nodes as separate processes on the machine-local bus
  (``hil.run --processes``; the robot process paces, with the default set-up);
* ``processes_fifo``: the same with the robot process under ``SCHED_FIFO`` priority 10, so the
  driver and operator processes cannot preempt it;
* ``empty``: no HIL at all, only the pacer waiting for the same deadlines (the default set-up):
  the misses this machine gives a loop that does nothing; ``empty_fifo``: the same under
  ``SCHED_FIFO`` priority 10, the floor of ``processes_fifo``.

``--blocks N`` interleaves the variants (A B A B ...) in N blocks per rate, summed per
variant, so that a floor and the run it bounds see the same stretch of the machine's load
(each variant over ``empty``, or ``empty_fifo`` for the FIFO ones).

Reported per run: cycles; late starts (hil/run/pacing.py: cycles that began more than a tenth of a
period after their deadline, whatever the cause; ``late_start_over``: the counts at other
tolerances; ``late_start_share_over_floor`` is what the target of 2x compares, and
``late_start_ratio_test`` whether the counts put it over or under 2x by more than chance) and
the older overrun count (``deadline_misses``: count, share, episodes, lateness in periods, worst;
``miss_share_over_floor``; ``skipped``: deadlines the pacer dropped after an overrun, unless
``--catch-up``); driver step latency p50/p99/max, frames sent/received/rejected, the
hypervisor's steal time over the run (``steal_ms``, /proc/stat: stalls of a whole vCPU that no
priority escapes); with node processes also where each node's cycles spend their time
(``robot_phases``: bus receive, physics, bus send; ``driver_phases``: bus receive, the
controller's step, bus send; p50/p99/max each and the ten worst cycles with their split and how
late the robot's loop woke for them, :class:`hil.nodes.latency.PhaseTimer`). ``--split worker``: the
driver's model work in a child process (rtctl/offload.py). ``--robot-cpu N``: the robot's
process on CPU N alone, the other nodes on the rest (``hil.run --robot-cpu``), and the floor's
empty loop on CPU N too. Run it on an idle machine.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

from benchmarks._machine import machine, save_json
from benchmarks.soak_compare import merge_blocks, ratios_of

VARIANTS = {
    "freeze": {"freeze_gc": True, "rt_priority": 0},
    "fifo": {"freeze_gc": True, "rt_priority": 10},
    "nofreeze": {"freeze_gc": False, "rt_priority": 0},
    "empty": {"rt_priority": 0},
    "empty_fifo": {"rt_priority": 10},
    "processes": {"rt_priority": 0},
    "processes_fifo": {"rt_priority": 10},
}


@dataclass(frozen=True)
class SoakOptions:
    """What every run of one soak shares: the shipped ``model``, the operator's ``seed``, the
    pacer's ``spin_us`` [us] and ``catch_up`` policy, the driver's ``split``, and
    ``robot_cpu`` (the robot's process pinned to that CPU, the other nodes to the rest; the
    floor's empty loop runs on the same CPU; None: no pinning)."""

    model: str = "rt-traj100k"
    seed: int = 0
    spin_us: float = 500.0
    split: str = "auto"
    catch_up: bool = False
    robot_cpu: int | None = None


def soak_empty(
    rate: float, seconds: float, spin_us: float, rt_priority: int = 0, catch_up: bool = False,
    cpu: int | None = None,
) -> dict:  # fmt: skip
    """The pacer alone: ``seconds`` of empty cycles at ``rate`` (``rt_priority`` > 0: under
    ``SCHED_FIFO``; ``catch_up``: the pacer's policy after an overrun, as the HIL's; ``cpu``:
    on that CPU only)."""
    import os
    import time

    from hil.run.pacing import Pacer
    from rtctl.realtime import prepare_realtime, release_realtime

    affinity = os.sched_getaffinity(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    setup = prepare_realtime(rt_priority)
    pacer = Pacer(rate, spin_us, skip_missed=not catch_up)
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < seconds:
            pacer.wait()
    finally:
        release_realtime(setup)
        os.sched_setaffinity(0, affinity)
    s = pacer.stats
    return {
        "variant": "empty" if rt_priority == 0 else "empty_fifo",
        "setup": setup,
        "rate_hz": rate,
        "seconds": seconds,
        "spin_us": spin_us,
        "catch_up": catch_up,
        "cpu": cpu,
        "cycles": s.cycles,
        "deadline_misses": s.misses,
        "miss_share": s.misses / max(s.cycles, 1),
        "episodes": s.episodes,
        "late_periods": list(s.late_periods),
        "worst_lateness_ms": s.worst_lateness_ms,
        **_late_starts(s.as_dict()),
    }


def _late_starts(stats: dict) -> dict:
    """The late-start fields of a pacer's ``as_dict()`` (hil/run/pacing.py)."""
    keys = ("late_tolerance", "late_starts", "late_start_share", "late_start_over", "skipped")
    return {k: stats[k] for k in keys} | {"worst_start_ms": stats["worst_start_ms"]}


def steal_ms() -> float | None:
    """CPU time the hypervisor took from this VM so far, over all CPUs [ms] (``/proc/stat``'s
    ``steal``; None where there is none)."""
    import os

    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return 1000.0 * int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def soak(rate: float, seconds: float, variant: str, o: SoakOptions) -> dict:
    """One run, with the hypervisor's steal time over it (``steal_ms``)."""
    s0 = steal_ms()
    r = _soak(rate, seconds, variant, o)
    s1 = steal_ms()
    r["steal_ms"] = None if s0 is None or s1 is None else round(s1 - s0, 1)
    return r


def _soak(rate: float, seconds: float, variant: str, o: SoakOptions) -> dict:
    opts = VARIANTS[variant]
    if variant.startswith("empty"):
        return soak_empty(rate, seconds, o.spin_us, opts["rt_priority"], o.catch_up, o.robot_cpu)
    from hil.run.config import RunConfig

    processes = variant.startswith("processes")
    cfg = RunConfig(
        mode="rt",
        model=o.model,
        rounds=10_000,
        seed=o.seed,
        rate_hz=rate,
        max_wall_s=seconds,
        spin_us=o.spin_us,
        catch_up=o.catch_up,
        rt_priority=opts["rt_priority"],
        robot_cpu=o.robot_cpu if processes else None,
        freeze_gc=opts.get("freeze_gc", True),
        realtime=True,
        interface="local" if processes else "virtual",
        controller={} if o.split == "auto" else {"split": o.split},
    )
    if processes:
        from hil.run.processes import run_processes

        res = run_processes(cfg).to_dict()
    else:
        from hil.run import run

        res = run(cfg).to_dict()
    rt = res["realtime"]
    return {
        "variant": variant,
        "setup": rt["setup"],
        "rate_hz": rate,
        "seconds": seconds,
        "spin_us": o.spin_us,
        "catch_up": o.catch_up,
        "cpu": cfg.robot_cpu,
        "cycles": res["cycles"],
        "trials": res["summary"]["trials"],
        "success": res["summary"]["success"],
        "deadline_misses": rt["deadline_misses"],
        "miss_share": rt["deadline_misses"] / max(res["cycles"], 1),
        "episodes": rt["episodes"],
        "late_periods": rt["late_periods"],
        "worst_lateness_ms": rt["worst_lateness_ms"],
        **_late_starts(rt),
        "step_latency_us": res["step_latency_us"],
        "frames": res["frames"],
        "robot_rejected": res["robot"]["rejected"],
        "late_commands": res["robot"].get("late_commands"),
        "driver_rejected": res["driver"]["rejected"],
        "split": o.split,
        **_phases(res),
    }


def _phases(res: dict) -> dict:
    """The node processes' cycle phases (hil.nodes.latency.PhaseTimer) and the driver's prediction
    worker, where the run had node processes."""
    nodes = res.get("nodes") or {}
    out = {f"{n}_phases": nodes[n]["cycle_phases"] for n in ("robot", "driver") if n in nodes}
    if "driver" in nodes:
        out["worker"] = nodes["driver"].get("worker")
    if "robot" in nodes and "trial_change_us" in nodes["robot"]:
        out["trial_change_us"] = nodes["robot"]["trial_change_us"]
    return out


def table(runs: list[dict]) -> str:
    """The README's markdown rows for ``runs``."""
    rows = []
    for r in runs:
        lat = r.get("step_latency_us") or {}
        step = (
            f"{lat['p50']:.0f} / {lat['p99']:,.0f} / {lat['max']:,.0f}" if lat.get("p50") else "–"
        )
        late = r.get("late_commands")
        rows.append(
            f"| {r['variant']} | {r['rate_hz']:.0f} Hz × {r['seconds'] / 60:g} min | "
            f"{r['cycles']:,} | {r['deadline_misses']:,} | {100 * r['miss_share']:.3f} % | "
            f"{r['episodes']} | {r['worst_lateness_ms']:.1f} ms | "
            f"{'–' if late is None else f'{late:,}'} | {step} |"
        )
    return "\n".join(rows)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=250.0)
    ap.add_argument("--rates", type=float, nargs="*", default=[500.0, 1000.0])
    ap.add_argument("--rate-seconds", type=float, default=60.0)
    ap.add_argument("--model", default="rt-traj100k")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spin-us", type=float, default=500.0, help="busy-wait before deadlines")
    ap.add_argument(
        "--catch-up",
        action="store_true",
        help="the pacer runs every passed deadline's cycle after an overrun (default: drops "
        "them, hil/run/pacing.py), in the floor as in the HIL",
    )
    ap.add_argument(
        "--robot-cpu",
        type=int,
        default=None,
        metavar="N",
        help="pin the HIL's robot process to CPU N and its other nodes to the rest "
        "(hil.run --robot-cpu); the floor's empty loop runs on CPU N too",
    )
    ap.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=["freeze", "fifo"])
    ap.add_argument(
        "--split",
        default="auto",
        choices=("auto", "coarse", "fine", "worker"),
        help="ControllerConfig.split of the driver (worker: the model in a child process)",
    )
    ap.add_argument(
        "--blocks",
        type=int,
        default=1,
        help="interleave the variants in this many blocks per rate (A B A B ...), so that each "
        "sees the same stretch of the machine's load; their blocks are summed",
    )
    ap.add_argument("--out", default="results/realtime/hil_soak.json")
    ap.add_argument(
        "--merge",
        action="store_true",
        help="add these runs to --out's runs (replacing same variant, rate and length)",
    )
    ap.add_argument(
        "--table", action="store_true", help="print --out's runs as markdown rows, run nothing"
    )
    ap.add_argument(
        "--remerge",
        action="store_true",
        help="re-merge --out's interleaved runs from their blocks with this version's "
        "merge_blocks (run nothing; the blocks are the measurement)",
    )
    return ap


def _print_runs(runs: list[dict]) -> None:
    """One line of late starts and one of overruns per run."""
    for r in runs:
        print(
            f"{r['variant']:14s} {r['rate_hz']:6.0f} Hz: {r['late_starts']} late starts "
            f"({100 * r['late_start_share']:.3f} %, worst {r['worst_start_ms']:.2f} ms late)"
        )
        if r["variant"].startswith("empty"):
            print(
                f"{r['variant']:10s} {r['rate_hz']:6.0f} Hz {r['seconds']:5.0f} s: "
                f"{r['cycles']} cycles, {r['deadline_misses']} overruns "
                f"({100 * r['miss_share']:.3f} %, {r['episodes']} episodes), "
                f"worst {r['worst_lateness_ms']:.2f} ms late"
            )
            continue
        print(
            f"{r['variant']:8s} {r['rate_hz']:6.0f} Hz {r['seconds']:5.0f} s: {r['cycles']} "
            f"cycles, {r['deadline_misses']} overruns ({100 * r['miss_share']:.3f} %, "
            f"{r['episodes']} episodes), worst "
            f"{r['worst_lateness_ms']:.2f} ms late; step p50/p99/max "
            f"{r['step_latency_us']['p50']:.0f}/{r['step_latency_us']['p99']:.0f}/"
            f"{r['step_latency_us']['max']:.0f} us; rejected {r['robot_rejected']}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.blocks < 1:
        ap.error(f"--blocks {args.blocks}: expected >= 1")
    if args.remerge:
        import json
        from pathlib import Path

        res = json.loads(Path(args.out).read_text())
        res["runs"] = [merge_blocks(r["blocks"]) if "blocks" in r else r for r in res["runs"]]
        res |= ratios_of(res["runs"])
        res["remerged_by"] = "python -m benchmarks.hil_soak --remerge --out " + args.out
        save_json(res, args.out)
        print(f"-> {args.out}")
        return 0
    if args.table:
        import json
        from pathlib import Path

        print(table(json.loads(Path(args.out).read_text())["runs"]))
        return 0
    o = SoakOptions(args.model, args.seed, args.spin_us, args.split, args.catch_up, args.robot_cpu)
    runs = []
    if args.blocks == 1:
        for v in args.variants:
            runs.append(soak(args.rate, 60 * args.minutes, v, o))
            for r in args.rates:
                runs.append(soak(r, args.rate_seconds, v, o))
            print(f"{v}: done", flush=True)
    else:
        for rate, seconds in [(args.rate, 60 * args.minutes)] + [
            (r, args.rate_seconds) for r in args.rates
        ]:
            blocks: dict[str, list[dict]] = {v: [] for v in args.variants}
            for b in range(args.blocks):
                for v in args.variants:
                    blocks[v].append(soak(rate, seconds / args.blocks, v, o))
                print(f"{rate:g} Hz: block {b + 1}/{args.blocks} done", flush=True)
            runs += [merge_blocks(blocks[v]) for v in args.variants]
    _print_runs(runs)
    cmd = "python -m benchmarks.hil_soak " + " ".join(argv if argv is not None else sys.argv[1:])
    for r in runs:
        r["command"] = cmd
    if args.merge:
        import json
        from pathlib import Path

        if Path(args.out).exists():
            old = json.loads(Path(args.out).read_text())
            new = {(r["variant"], r["rate_hz"], r["seconds"]) for r in runs}
            keep = [r for r in old["runs"] if (r["variant"], r["rate_hz"], r["seconds"]) not in new]
            runs = keep + runs
    ratios = ratios_of(runs)
    for k, v in ratios["late_start_share_over_floor"].items():
        t = ratios["late_start_ratio_test"].get(k, {})
        print(
            f"late starts over the same-run floor, {k}: {v} (target <= 2; by chance if 2: "
            f"P(as many or more) {t.get('p_over')}, P(as few or fewer) {t.get('p_under')})"
        )
    for k, v in ratios["miss_share_over_floor"].items():
        print(f"overruns over the same-run floor, {k}: {v}")
    result = {
        "benchmark": "hil_soak",
        "command": cmd,
        **ratios,
        "target_over_floor": 2.0,
        "target_measure": "late_start_share_over_floor",
        "runs": runs,
        "machine": machine(),
    }
    save_json(result, args.out)
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
