"""The belief study's Markdown and its figure (reliability diagram, log score per fifth)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from studies.belief.settings import LABELS, METHODS

#: Methods drawn in the figure.
FIGURE_METHODS = ("rt", "rt_fusion", "maxent", "filter_motion", "filter")


def _f(v: float, spec: str = ".3f") -> str:
    return format(v, spec)


def _table(overall: dict[str, Any], methods) -> list[str]:
    out = [
        "| belief | confidently wrong, first 40 % | argmax accuracy, first 40 % | log score "
        "per fifth (1..5) | log score | ECE |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        s = overall[m]
        parts = " / ".join(_f(v, ".2f") for v in s["log_score_parts"])
        out.append(
            f"| {LABELS[m]} | {100 * s['confidently_wrong_early']:.1f} % | "
            f"{_f(s['accuracy_early'])} | {parts} | {_f(s['log_score'])} | "
            f"{_f(s['reliability']['ece'])} |"
        )
    return out


def _targets(t: dict[str, Any]) -> list[str]:
    cw, acc, ls = (
        t["confidently_wrong_early"],
        t["accuracy_early_over_maxent"],
        t["log_score_over_maxent_per_fifth"],
    )
    yes = {True: "**met**", False: "**missed**"}
    return [
        f"- confidently wrong <= 5 %: {100 * cw['value']:.1f} % -> {yes[cw['met']]}"
        + ("" if cw["met"] else f" by {100 * cw['missed_by']:.1f} points"),
        f"- argmax accuracy >= MaxEnt's + 0.10: {acc['value']:+.3f} -> {yes[acc['met']]}"
        + ("" if acc["met"] else f" by {acc['missed_by']:.3f}"),
        "- log score better than MaxEnt's in every fifth: "
        + ", ".join(f"{d:+.2f}" for d in ls["value"])
        + f" -> {yes[ls['met']]}"
        + ("" if ls["met"] else f" (fifths {ls['fifths_missed']})"),
    ]


def markdown(r: dict[str, Any]) -> str:
    cal = r["calibration"]
    rec = r["recordings"]
    lines = [
        "# Goal beliefs on replayed trials (issue 15)",
        "",
        f"Command: `{r['provenance']['command']}` ({r['provenance']['wall_s']} s; record "
        f"{r['wall_s']['record']} s, replay {r['wall_s']['replay']} s, fit {r['wall_s']['fit']} s)."
        f" Model `{r['model']['path']}` (sha256 {r['model']['sha256'][:12]}).",
        "",
        f"Evaluation: {rec['evaluation']['measured']} trials with >= 3 cubes (of "
        f"{rec['evaluation']['trials']} recorded, {rec['evaluation']['failed']} failed ones "
        f"dropped), seeds {_seeds(rec['evaluation']['jobs'])}; tuning: {rec['tuning']['used']} "
        f"trials, seeds {_seeds(rec['tuning']['jobs'])} (disjoint). Identical inputs for every "
        "belief; RT's grid map is scored by its normalised scores.",
        "",
        "## Beliefs",
        "",
        *_table(r["overall"], [m for m in METHODS if m in r["overall"]]),
        "",
        "## Targets (the shipped filter, RT grid map + motion)",
        "",
        *_targets(r["targets"]),
        "",
        "Motion only (mode maxent + filter):",
        "",
        *_targets(r["targets_motion_only"]),
        "",
        "Bootstrap 95 % intervals over operators, vs MaxEnt:",
        "",
        "| belief | argmax accuracy first 40 % - MaxEnt | log score - MaxEnt |",
        "|---|---|---|",
    ]
    for m, v in r["vs_maxent"].items():
        a, b = v["accuracy_early_minus_maxent_ci95"], v["log_score_minus_maxent_ci95"]
        lines.append(f"| {m} | [{a[0]:+.3f}, {a[1]:+.3f}] | [{b[0]:+.3f}, {b[1]:+.3f}] |")
    lines += [
        "",
        "## Calibration (tuning trials only)",
        "",
        f"Objective: {cal['objective']}. RT + fusion's lambda: {cal['fusion_lambda']} "
        f"(log scores {cal['fusion_log_scores']}).",
        "",
        "| variant | alpha | beta | beta_xy | hazard | outlier | tuning log score |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, f in cal["variants"].items():
        p = f["params"]
        lines.append(
            f"| {name} | {p['alpha']:.4g} | {p['beta']:.4g} | {p['beta_xy']:.4g} | "
            f"{p['hazard']:.4g} | {p['outlier']:.4g} | {f['log_score']:.4f} |"
        )
    lines += [
        "",
        f"Shipped `BeliefFilterConfig()` defaults: {cal['shipped_defaults']} (equal to this "
        f"run's fit: {cal['shipped_equals_fit']}).",
        "",
        "## Per cell (scene/style): confidently wrong early, argmax accuracy early",
        "",
        "| cell | " + " | ".join(FIGURE_METHODS) + " |",
        "|---|" + "---|" * len(FIGURE_METHODS),
    ]
    for c, ms in r["per_cell"].items():
        cells = [
            f"{100 * ms[m]['confidently_wrong_early']:.0f} % / {ms[m]['accuracy_early']:.2f}"
            for m in FIGURE_METHODS
        ]
        lines.append(f"| {c} ({ms['filter']['trials']}) | " + " | ".join(cells) + " |")
    lines += ["", "![reliability](study_belief_reliability.png)"]
    return "\n".join(lines)


def _seeds(jobs: list[dict[str, Any]]) -> str:
    s = sorted({x for j in jobs for x in j["seeds"]})
    return f"{s[0]}-{s[-1]}" if s else "-"


def figure(r: dict[str, Any], path: Path) -> None:
    """Reliability diagram (p_max bins vs accuracy) and log score per fifth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    a.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for m in FIGURE_METHODS:
        rel = r["overall"][m]["reliability"]
        pts = [
            (c, y) for c, y, n in zip(rel["mean_pmax"], rel["accuracy"], rel["count"], strict=True)
            if n >= 20
        ]  # fmt: skip
        if pts:
            xs, ys = zip(*pts, strict=True)
            a.plot(xs, ys, marker="o", label=f"{m} (ECE {rel['ece']:.2f})")
        b.plot(range(1, 6), r["overall"][m]["log_score_parts"], marker="o", label=m)
    a.set(xlabel="predicted p_max (bin mean)", ylabel="observed argmax accuracy",
          title="Reliability, trials with >= 3 cubes", xlim=(0, 1), ylim=(0, 1))  # fmt: skip
    b.set(xlabel="fifth of the trial", ylabel="mean log p(true cube)", title="Log score")
    a.legend(fontsize=8)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
