"""``Controller.step()`` latency of this checkout against an earlier revision, in one run.

    python -m benchmarks.step_ab --base dcec94a --steps 30000 --repeats 2 \
        --out results/latency/bench_step_ab.json

The machine's speed drifts between sessions (a shared VM), so a latency change is only
measured against a baseline run at the same time: the base revision is checked out into a
temporary git worktree (its own ``rtctl`` and shipped model) and ``benchmarks.bench_step``
runs there and here, alternating ``--repeats`` times. Reported per revision and step kind:
p50 / p99 / max [us] (the median over repeats), the worst prediction-step p99, the plain step's
p50 ratio (this checkout over the base), and beside them the same run's fixed-work floor
(:func:`benchmarks.latency_floor.fixed_work`, back to back and paced at 250 Hz, once per
repeat).

``--exact`` also compares the two revisions' outputs: :mod:`benchmarks.step_trace` (this
checkout's script, the same seeded inputs) runs against each revision's ``rtctl`` and every
step's output digest must match; the result lists, per controller set-up, how many of the
``--exact-steps`` steps differ (0 = bit-identical) and the first that does.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks._machine import loadavg, machine, save_json
from rtctl.models import resolve_model

KINDS = ("plain", "sample", "encode", "decode", "goals")
HERE = Path(__file__).resolve().parent


def trace(root: Path, steps: int, rates: list[float], out: Path) -> dict:
    """Per-step output digests of the ``rtctl`` under ``root`` (benchmarks/step_trace.py)."""
    import os

    env = dict(os.environ, PYTHONPATH=str(root))
    model = resolve_model("rt-traj100k").resolve()
    subprocess.run(
        [sys.executable, str(HERE / "step_trace.py"), "--model", str(model), "--steps",
         str(steps), "--rates", *map(str, rates), "--out", str(out)],
        cwd=root,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    return json.loads(out.read_text())["traces"]


def compare(base: dict, head: dict) -> dict:
    """Per traced set-up: steps whose digests differ, and the first."""
    res = {}
    for k in sorted(set(base) & set(head)):
        diff = [i for i, (a, b) in enumerate(zip(base[k], head[k], strict=True)) if a != b]
        res[k] = {"steps": len(base[k]), "differ": len(diff), "first": diff[0] if diff else None}
    return res


def farm(root: Path, tmp: Path) -> Path:
    """A directory whose packages are ``root``'s (``rtctl`` and what it ships with) but whose
    ``benchmarks`` is this checkout's, so both revisions run the same benchmark code."""
    d = tmp / "farm"
    d.mkdir()
    for name in ("rtctl", "studies", "export", "hil", "models"):
        (d / name).symlink_to(root / name)
    (d / "benchmarks").symlink_to(HERE)
    return d


def bench(cwd: Path, steps: int, torch_steps: int, out: Path) -> dict:
    """One ``benchmarks.bench_step`` run (250 Hz) with ``cwd`` first on the import path."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.bench_step",
            "--steps",
            str(steps),
            "--torch-steps",
            str(torch_steps),
            "--floor-reps",
            "0",
            "--out",
            str(out),
        ],
        cwd=cwd,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return json.loads(out.read_text())["onnxruntime"]


def median_table(runs: list[dict]) -> dict:
    """Per kind, the median over runs of p50 / p99 / max."""
    table = {}
    for k in KINDS:
        rows = [r[k] for r in runs if k in r]
        table[k] = {
            f: round(float(np.median([r[f] for r in rows])), 1)
            for f in ("p50_us", "p99_us", "max_us")
        }
    table["worst_prediction_step_p99_us"] = max(
        table[k]["p99_us"] for k in ("encode", "decode", "goals")
    )
    return table


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--steps", type=int, default=30_000)
    ap.add_argument("--torch-steps", type=int, default=2_000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="results/latency/bench_step_ab.json")
    ap.add_argument("--exact", action="store_true", help="also compare outputs byte for byte")
    ap.add_argument("--exact-steps", type=int, default=20_000)
    ap.add_argument("--exact-rates", type=float, nargs="+", default=[250.0, 1000.0])
    ap.add_argument("--floor-reps", type=int, default=5_000)
    args = ap.parse_args(argv)
    from benchmarks.latency_floor import fixed_work

    here = Path.cwd()
    base_rev = subprocess.run(
        ["git", "rev-parse", "--short", args.base], capture_output=True, text=True, check=True
    ).stdout.strip()
    load_start = loadavg()
    runs: dict[str, list[dict]] = {"base": [], "head": []}
    floors: list[dict] = []
    exact = None
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "-q", "--detach", str(wt), base_rev], check=True)
        base_cwd = farm(wt, Path(tmp))
        try:
            for i in range(args.repeats):
                for name, cwd in (("base", base_cwd), ("head", here)):
                    print(f"repeat {i + 1}/{args.repeats}: {name}", flush=True)
                    out = Path(tmp) / f"{name}_{i}.json"
                    runs[name].append(bench(cwd, args.steps, args.torch_steps, out))
                if args.floor_reps:
                    floors.append(
                        {
                            "back_to_back": fixed_work(80, args.floor_reps, None),
                            "paced_250hz": fixed_work(80, args.floor_reps, 250.0),
                        }
                    )
            if args.exact:
                print("exact: tracing both revisions", flush=True)
                tb = trace(wt, args.exact_steps, args.exact_rates, Path(tmp) / "tb.json")
                th = trace(here, args.exact_steps, args.exact_rates, Path(tmp) / "th.json")
                exact = compare(tb, th)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(wt)], check=False)
    result = {
        "benchmark": "step_ab",
        "command": "python -m benchmarks.step_ab " + " ".join(argv or sys.argv[1:]),
        "base": base_rev,
        "steps": args.steps,
        "repeats": args.repeats,
        "rate_hz": 250,
        "base_us": median_table(runs["base"]),
        "head_us": median_table(runs["head"]),
        "runs": runs,
        "fixed_work_floor": {
            k: {
                f: round(float(np.median([r[k][f] for r in floors])), 1)
                for f in ("p50_us", "p99_us", "max_us")
            }
            for k in (floors[0] if floors else {})
        },
        "fixed_work_floor_runs": floors,
        "exact": exact,
        "machine": machine(),
    }
    result["load_average"] = {"start": load_start, "end": loadavg()}
    result["plain_p50_head_over_base"] = round(
        result["head_us"]["plain"]["p50_us"] / result["base_us"]["plain"]["p50_us"], 3
    )
    save_json(result, args.out)
    print(f"plain p50 head / base: {result['plain_p50_head_over_base']}")
    print(f"fixed-work floor: {result['fixed_work_floor']}")
    if exact is not None:
        print(f"exact: {exact}")
    for name in ("base_us", "head_us"):
        t = result[name]
        cells = "  ".join(f"{k} {t[k]['p50_us']:.0f}/{t[k]['p99_us']:.0f}" for k in KINDS)
        print(f"{name[:4]}: {cells}  (p50/p99 us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
