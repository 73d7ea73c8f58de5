"""``Controller.step()`` latency of this checkout against an earlier revision, in one run.

    python -m benchmarks.step_ab --base dcec94a --steps 30000 --repeats 2 \
        --out results/bench_step_ab.json

The machine's speed drifts between sessions (a shared VM), so a latency change is only
measured against a baseline run at the same time: the base revision is checked out into a
temporary git worktree (its own ``rtctl`` and shipped model) and ``benchmarks.bench_step``
runs there and here, alternating ``--repeats`` times. Reported per revision and step kind:
p50 / p99 / max [us] (the median over repeats), and the worst prediction-step p99.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks._machine import machine, save_json

KINDS = ("plain", "sample", "encode", "decode", "goals")


def bench(cwd: Path, steps: int, torch_steps: int, out: Path) -> dict:
    """One ``benchmarks.bench_step`` run with ``cwd`` first on the import path."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.bench_step",
            "--steps",
            str(steps),
            "--torch-steps",
            str(torch_steps),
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
    ap.add_argument("--out", default="results/bench_step_ab.json")
    args = ap.parse_args(argv)
    here = Path.cwd()
    base_rev = subprocess.run(
        ["git", "rev-parse", "--short", args.base], capture_output=True, text=True, check=True
    ).stdout.strip()
    runs: dict[str, list[dict]] = {"base": [], "head": []}
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "-q", "--detach", str(wt), base_rev], check=True)
        try:
            for i in range(args.repeats):
                for name, cwd in (("base", wt), ("head", here)):
                    print(f"repeat {i + 1}/{args.repeats}: {name}", flush=True)
                    out = Path(tmp) / f"{name}_{i}.json"
                    runs[name].append(bench(cwd, args.steps, args.torch_steps, out))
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
        "machine": machine(),
    }
    save_json(result, args.out)
    for name in ("base_us", "head_us"):
        t = result[name]
        cells = "  ".join(f"{k} {t[k]['p50_us']:.0f}/{t[k]['p99_us']:.0f}" for k in KINDS)
        print(f"{name[:4]}: {cells}  (p50/p99 us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
