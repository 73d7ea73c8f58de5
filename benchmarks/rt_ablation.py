"""Table of RT training ablations: validation figures from each run's record, and the t = 8
metrics on a reference set (most likely, best of K modes, best of 20 samples, mixture mean).

    python -m benchmarks.rt_ablation runs/abl/* \
        --data data/authors_generator_200.npz --out results/prediction/rt_ablation.json

Each run directory holds the ``record.json`` (with its exact ``rtctl train`` command) and the
``model.pt`` of a short run; the table says how many epochs each had, so runs of different
lengths are not mistaken for a controlled comparison.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from benchmarks._machine import machine, save_json


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--data", default="data/authors_generator_200.npz")
    ap.add_argument("--out", default="results/prediction/rt_ablation.json")
    args = ap.parse_args(argv)

    import torch

    from export import checkpoint
    from export.evaluate import evaluation_set, protocol_windows
    from export.windows import ade_fde

    torch.set_num_threads(2)
    ts, _ = evaluation_set(args.data)
    w = protocol_windows(ts, "t8")
    h = torch.from_numpy(w.history.astype(np.float32))

    def mm(x):
        a, f = ade_fde(x, w.future)
        return [round(1000 * a, 2), round(1000 * f, 2)]

    rows = []
    for run in sorted(args.runs):
        d = Path(run)
        if not (d / "model.pt").is_file():
            continue
        rec = json.loads((d / "record.json").read_text())
        model, blob = checkpoint.load(d / "model.pt")
        row = {
            "run": d.name,
            "command": rec["command"],
            "model": blob["model"],
            "epochs": len(rec["epochs"]),
            "val_t8_ml": rec["best"]["val_t8_ml"],
        }
        with torch.no_grad():
            if blob["model"] == "rt":
                o = model.predict(h, mode="modes")
                pos, p = o["pos"].double().numpy(), o["prob"].double().numpy()
                gen = torch.Generator().manual_seed(0)
                s = model.predict(h, mode="samples", generator=gen)["pos"].double().numpy()
                row |= {
                    "K": model.cfg.K,
                    "most_likely": mm(pos[np.arange(len(p)), p.argmax(1)]),
                    "best_of_K_modes": mm(pos),
                    "best_of_20_samples": mm(s),
                    "mixture_mean": mm((p[:, :, None, None] * pos).sum(1)),
                    "median_p_max": round(float(np.median(p.max(1))), 3),
                }
            else:
                row["most_likely"] = mm(model(h)[1].double().numpy())
        rows.append(row)
        print(
            f"{d.name:24s} epochs {row['epochs']:2d}  val {row['val_t8_ml']}  "
            f"ref ML {row['most_likely']}"
        )
    result = {
        "benchmark": "rt_ablation",
        "command": "python -m benchmarks.rt_ablation " + " ".join(argv or []),
        "data": args.data,
        "windows": len(w),
        "runs": rows,
        "machine": machine(),
    }
    save_json(result, args.out)
    lines = [
        f"RT ablations, t = 8 on {args.data} ({len(w)} windows); ADE / FDE [mm]",
        "",
        "| run | K | epochs | val ML | ML | best of K modes | best of 20 samples | mixture mean "
        "| median p_max |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def cell(r: dict, k: str) -> str:
        return " / ".join(f"{v:.2f}" for v in r[k]) if k in r else "–"

    for r in rows:
        v = r["val_t8_ml"]
        lines.append(
            f"| {r['run']} | {r.get('K', '–')} | {r['epochs']} | {v['ade_mm']:.2f} / "
            f"{v['fde_mm']:.2f} | {cell(r, 'most_likely')} | {cell(r, 'best_of_K_modes')} | "
            f"{cell(r, 'best_of_20_samples')} | {cell(r, 'mixture_mean')} | "
            f"{r.get('median_p_max', '–')} |"
        )
    Path(args.out).with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
