"""The accuracy study's report: the Markdown table beside the paper's, the sentences on what
differs and why, and the ADE/FDE bar chart."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from studies.accuracy.settings import AUTHORS_CHECKPOINT_MM, MAIN_PROTOCOL, PAPER_TABLE


def _fmt(v: dict[str, float] | None) -> str:
    return "—" if v is None else f"{v['ade_mm']:.2f} / {v['fde_mm']:.2f}"


def _times(ours: float, ref: float) -> str:
    """``"2.8x lower"`` / ``"1.3x higher"``: ``ours`` against ``ref``."""
    if ours <= 0 or ref <= 0:
        return "not comparable"
    return f"{ref / ours:.1f}x lower" if ours < ref else f"{ours / ref:.1f}x higher"


def discussion(result: dict[str, Any]) -> list[str]:
    """Sentences saying how ours differ from the paper's and why, phrased from the numbers."""
    ours = {row["id"]: row["ours"] for row in result["rows"]}
    t = {k: v["test"][MAIN_PROTOCOL] for k, v in ours.items()}
    diffs = [
        (abs(v["test"][MAIN_PROTOCOL]["ade_mm"] - v["reference"][MAIN_PROTOCOL]["ade_mm"]), v)
        for v in ours.values()
    ]
    gap = max(d for d, _ in diffs)
    same = all(d <= 0.15 * v["test"][MAIN_PROTOCOL]["ade_mm"] for d, v in diffs)
    rt = PAPER_TABLE["Robot Trajectron"]
    p_ml, p_best = rt["Most likely"], rt["Best-of-20"]
    p_lstm = PAPER_TABLE["Vanilla LSTM"]["Most likely"]
    a_ml, a_modes = AUTHORS_CHECKPOINT_MM["most_likely"], AUTHORS_CHECKPOINT_MM["best_of_25_modes"]
    K, K1 = result["models"]["rt_modes"]["K"], result["models"]["rt"]["K"]
    k_ml = result["evaluations"]["test"][MAIN_PROTOCOL]["models"]["rt_modes"]["most_likely"]
    ml, modes, cv = t["rt_most_likely"], t["rt_best_of_modes"], t["constant_velocity"]["ade_mm"]
    k_cmp = "worse" if k_ml["ade_mm"] > ml["ade_mm"] else "no worse"
    samples = t["rt_best_of_samples"]
    s_cmp = "as good as or better than" if samples["ade_mm"] <= modes["ade_mm"] else "worse than"
    weak = p_lstm[0] > t["zero_velocity"]["ade_mm"]
    return [
        (
            f"Our test split and the authors'-generator reference set agree to within {gap:.1f} "
            "mm ADE on every row, so the gap to the paper is not in our data generator; "
            if same
            else f"Our test split and the authors'-generator reference set differ by up to "
            f"{gap:.1f} mm ADE on a row, so part of the gap may be in the data; "
        )
        + "the authors' released "
        f"checkpoint scores {a_ml[0]}/{a_ml[1]} mm (most likely) and {a_modes[0]}/{a_modes[1]} "
        "mm (best of 25 modes) on trajectories of the reference run (close to the paper), while "
        "ours are trained with the spec's fixes (true log-det likelihood, LR floor, "
        "validation-split model selection).",
        f"Our RT most likely ({_fmt(ml)} mm) is {_times(ml['ade_mm'], p_ml[0])} in ADE than the "
        f"paper's ({p_ml[0]}/{p_ml[1]}), which is itself only {abs(cv - p_ml[0]):.1f} mm ADE "
        f"{'better' if p_ml[0] < cv else 'worse'} than constant velocity on our data "
        f"({cv:.2f} mm).",
        f"The paper's RT has K = 25 and its 'Best-of-20' is what the authors' code computes as "
        f"the best of all 25 modes: our K = {K} model gives {_fmt(modes)} mm there "
        f"({_times(modes['ade_mm'], p_best[0])} than the paper's {p_best[0]}), but its most "
        f"likely ({_fmt(k_ml)} mm) is {k_cmp} than the shipped K = {K1} model's, whose best of "
        f"{result['samples']} samples ({_fmt(samples)} mm) is {s_cmp} the K = {K} model's "
        f"best of {K} modes.",
        f"The paper's LSTM ({p_lstm[0]}/{p_lstm[1]} mm, ADE > FDE) is "
        f"{'worse' if weak else 'better'} than zero motion on our data "
        f"({_fmt(t['zero_velocity'])} mm){', the mark of a weak or buggy baseline' if weak else ''}"
        f"; ours gives {_fmt(t['lstm_most_likely'])} mm.",
    ]


def markdown(result: dict[str, Any]) -> str:
    """The study's Markdown: header, the t = 8 table beside the paper, other protocols, notes."""
    ds, md = result["datasets"], result["models"]
    lines = [
        "# Study: prediction accuracy (the paper's Table I)",
        "",
        f"Protocol t = 8 ({ds['test']['windows'][MAIN_PROTOCOL]} windows of "
        f"`{ds['test']['path']}`, {ds['test']['subset']}, {ds['test']['trajectories']} "
        f"trajectories; {ds['reference']['windows'][MAIN_PROTOCOL]} windows of "
        f"`{ds['reference']['path']}`, {ds['reference']['trajectories']} trajectories). "
        "ADE / FDE in mm. Models: "
        + ", ".join(
            f"{k} `{m['path']}`" + (f" (K = {m['K']})" if m["K"] else "") for k, m in md.items()
        )
        + f"; {result['samples']} samples, seed {result['seeds']['sampling']}.",
        "",
    ]
    lines += _table(result, MAIN_PROTOCOL, with_paper=True)
    lines += [
        "",
        "¹ The paper's \"Best-of-20\" column. The authors' code computes it by decoding all 25 "
        "latent modes (docs/sources.md#metrics), so it stands beside our best-of-modes row and "
        "beside our true best-of-samples row.",
        "",
    ]
    for proto in result["protocols"]:
        if proto != MAIN_PROTOCOL:
            lines += [f"Protocol {proto} (ours only):", "", *_table(result, proto, False), ""]
    lines += [" ".join(discussion(result))]
    return "\n".join(lines)


def _table(result: dict[str, Any], proto: str, with_paper: bool) -> list[str]:
    head = (
        "| row | paper | ours, test split | ours, reference |"
        if with_paper
        else ("| row | ours, test split | ours, reference |")
    )
    lines = [head, "|---" * (4 if with_paper else 3) + "|"]
    for row in result["rows"]:
        cells = [row["label"]]
        if with_paper:
            mark = " ¹" if row["paper"] and row["paper"]["column"] == "Best-of-20" else ""
            cells.append(_fmt(row["paper"]) + mark)
        cells += [_fmt(row["ours"]["test"][proto]), _fmt(row["ours"]["reference"][proto])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def figure(result: dict[str, Any], out: Path) -> Path:
    """Grouped bars of t = 8 ADE and FDE [mm] per row: ours on the test split and on the
    reference set, the paper's value as a black marker where it reports one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    labels = [r["label"] for r in rows]
    x = np.arange(len(rows))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=False)
    for ax, metric, title in zip(axes, ("ade_mm", "fde_mm"), ("ADE", "FDE"), strict=True):
        for j, (split, name) in enumerate(
            (("test", "ours, test split"), ("reference", "ours, ref."))
        ):
            vals = [r["ours"].get(split, {}).get("t8", {}).get(metric, np.nan) for r in rows]
            ax.bar(x + (j - 0.5) * 0.38, vals, 0.38, label=name)
        paper = [r["paper"][metric] if r["paper"] else np.nan for r in rows]
        ax.plot(x, paper, "k_", markersize=22, mew=2.5, label="paper (its data)")
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(f"{title} at t = 8 [mm]")
        ax.set_title(f"{title}, lower is better")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(out) / "study_accuracy.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
