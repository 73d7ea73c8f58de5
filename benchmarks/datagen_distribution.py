"""Our generator's distribution next to the authors' (data/authors_generator_200.npz).

Prints both side by side and writes JSON:

    python benchmarks/datagen_distribution.py --data data/traj100k \
        --out results/data/datagen_distribution.json

Constant-velocity ADE/FDE uses the t = 8 protocol (docs/sources.md#protocol) on the first
``--n-cv`` trajectories of our fixed test split, and on all 200 reference trajectories.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks._machine import save_json
from export import baselines
from export.windows import ade_fde, chunk_windows
from rtctl import data, datastats, splits

DEFAULT_REF = Path(__file__).resolve().parents[1] / "data" / "authors_generator_200.npz"
# Figures the spec quotes for the authors' generator that a 200-trajectory file cannot give.
QUOTED = {
    "discard_rate": 0.14,
    "length_min_1500": 53,
    "length_median_1500": 96,
    "length_max_1500": 199,
}


def cv_metrics(ts: data.TrajectorySet) -> dict[str, float]:
    w = chunk_windows(ts, present=8)
    out = {"windows": len(w)}
    for name, fn in (
        ("constant_velocity", baselines.constant_velocity),
        ("zero_velocity", baselines.zero_velocity),
    ):
        a, f = ade_fde(fn(w), w.future)
        out[name] = {"ade_mm": round(1000 * a, 2), "fde_mm": round(1000 * f, 2)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", required=True, help="our dataset directory (rtctl generate)")
    ap.add_argument("--reference", default=str(DEFAULT_REF))
    ap.add_argument("--n-cv", type=int, default=1000, help="test trajectories for the CV check")
    ap.add_argument("--out", default="results/data/datagen_distribution.json")
    args = ap.parse_args()

    ours = data.load(args.data)
    manifest = data.read_manifest(args.data)
    ref = data.load(args.reference)
    so, sr = datastats.statistics(ours), datastats.statistics(ref)
    split = splits.split(ours)
    cv_ours = cv_metrics(ours.subset(split["test"][: args.n_cv]))
    cv_ref = cv_metrics(ref)

    rows = [
        ("trajectories", so["count"], sr["count"]),
        ("length min [ticks @20 Hz]", so["length"]["min"], sr["length"]["min"]),
        ("length median", so["length"]["median"], sr["length"]["median"]),
        ("length max", so["length"]["max"], sr["length"]["max"]),
        (
            "discard rate",
            round(manifest["discard_rate"], 4),
            f"{QUOTED['discard_rate']} (spec, n=1,500)",
        ),
        ("start x 5-95 % [m]", so["start_xyz"]["p5"][0], sr["start_xyz"]["p5"][0]),
        ("", so["start_xyz"]["p95"][0], sr["start_xyz"]["p95"][0]),
        ("start y 5-95 % [m]", so["start_xyz"]["p5"][1], sr["start_xyz"]["p5"][1]),
        ("", so["start_xyz"]["p95"][1], sr["start_xyz"]["p95"][1]),
        ("start z 5-95 % [m]", so["start_xyz"]["p5"][2], sr["start_xyz"]["p5"][2]),
        ("", so["start_xyz"]["p95"][2], sr["start_xyz"]["p95"][2]),
        ("end height 5 % [m]", so["end_height"]["p5"], sr["end_height"]["p5"]),
        ("end height median", so["end_height"]["p50"], sr["end_height"]["p50"]),
        ("end height 95 %", so["end_height"]["p95"], sr["end_height"]["p95"]),
        ("speed @10 Hz median [m/s]", so["speed_10hz"]["p50"], sr["speed_10hz"]["p50"]),
        ("speed @10 Hz 95 %", so["speed_10hz"]["p95"], sr["speed_10hz"]["p95"]),
        (
            "CV ADE t=8 [mm]",
            cv_ours["constant_velocity"]["ade_mm"],
            cv_ref["constant_velocity"]["ade_mm"],
        ),
        (
            "CV FDE t=8 [mm]",
            cv_ours["constant_velocity"]["fde_mm"],
            cv_ref["constant_velocity"]["fde_mm"],
        ),
        (
            "zero-vel ADE t=8 [mm]",
            cv_ours["zero_velocity"]["ade_mm"],
            cv_ref["zero_velocity"]["ade_mm"],
        ),
        (
            "zero-vel FDE t=8 [mm]",
            cv_ours["zero_velocity"]["fde_mm"],
            cv_ref["zero_velocity"]["fde_mm"],
        ),
    ]
    medians = {
        "length": (so["length"]["median"], sr["length"]["median"]),
        "end_height": (so["end_height"]["p50"], sr["end_height"]["p50"]),
        "speed_10hz": (so["speed_10hz"]["p50"], sr["speed_10hz"]["p50"]),
        "cv_ade": (cv_ours["constant_velocity"]["ade_mm"], cv_ref["constant_velocity"]["ade_mm"]),
    }
    rel = {k: round(abs(a - b) / abs(b), 4) for k, (a, b) in medians.items()}
    print(f"{'':28s} {'ours':>12s} {'authors':>24s}")
    for name, a, b in rows:
        print(f"{name:28s} {a!s:>12s} {b!s:>24s}")
    print("\nmedians, relative difference (target <= 10 %):")
    for k, r in rel.items():
        print(f"  {k:12s} {100 * r:5.1f} %  {'ok' if r <= 0.10 else 'OUTSIDE'}")
    result = {
        "command": "python benchmarks/datagen_distribution.py --data " + args.data,
        "ours": {
            "path": args.data,
            "statistics": so,
            "discard_rate": manifest["discard_rate"],
            "cv_test_trajectories": min(args.n_cv, len(split["test"])),
            "metrics_t8": cv_ours,
            "config": manifest["config"],
        },
        "reference": {
            "path": str(args.reference),
            "statistics": sr,
            "metrics_t8": cv_ref,
            "quoted": QUOTED,
        },
        "median_relative_difference": rel,
        "all_medians_within_10pct": all(r <= 0.10 for r in rel.values()),
    }
    save_json(result, args.out)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    np.seterr(all="raise")
    main()
