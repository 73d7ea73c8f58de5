"""The change-of-intent study's report: ``study_intent.md`` (the table, the paper's claims
beside ours, the reading, the beyond-the-paper goal) and ``study_intent.png``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studies.intent.reading import reading
from studies.intent.settings import ALL_MAXENT, ESTIMATORS


def figure(result: dict, out: Path) -> Path:
    """``study_intent.png``: accuracy vs eps per estimator (95% trajectory bootstrap bars) and
    the adaptability per estimator, like the paper's Fig. 8(b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eps = result["epsilons_m"]
    colours = {"rt": "tab:red", "rt_fused": "tab:purple", "maxent": "tab:blue"}
    colours["rt_filter"] = "tab:orange"
    colours |= {"maxent_frozen": "tab:cyan", "maxent_buttons": "tab:green"}
    colours["maxent_frozen_buttons"] = "tab:olive"
    n_est = len(ESTIMATORS)
    fig, (a, b) = plt.subplots(
        1, 2, figsize=(10.5, 4.2), gridspec_kw={"width_ratios": [3, 1.8]}, sharey=True
    )
    for i, name in enumerate(ESTIMATORS):
        r = result["estimators"][name]
        m = np.array([x["mean"] for x in r["robustness"]])
        lo = m - np.array([x["ci95_traj"][0] for x in r["robustness"]])
        hi = np.array([x["ci95_traj"][1] for x in r["robustness"]]) - m
        x = 1000 * np.array(eps) + (i - (n_est - 1) / 2) * 0.2
        a.errorbar(
            x,
            m,
            yerr=[lo, hi],
            marker="o",
            capsize=3,
            color=colours[name],
            label=r["label"],
            linestyle="--" if name.endswith("_buttons") else "-",
        )
        ada = r["adaptability"]
        b.bar(
            i,
            ada["mean"],
            yerr=[[ada["mean"] - ada["ci95_traj"][0]], [ada["ci95_traj"][1] - ada["mean"]]],
            color=colours[name],
            capsize=3,
            hatch="//" if name.endswith("_buttons") else None,
        )
    a.set_xlabel("position noise eps [mm] (U(-eps, eps) per axis)")
    a.set_ylabel("accuracy (argmax = intended goal)")
    a.set_title("Acc(eps): robustness zone (before the switch)")
    a.set_ylim(0, 1)
    a.grid(alpha=0.3)
    a.legend(fontsize=6, loc="lower left")
    ticks = [
        "RT",
        "RT+\nfus.",
        "RT+\nfilter",
        "ME\npos.",
        "ME fr.\npos.",
        "ME\nbtn.",
        "ME fr.\nbtn.",
    ]
    b.set_xticks(range(n_est), ticks, fontsize=7)
    b.set_title("Ada: after the switch")
    b.grid(alpha=0.3, axis="y")
    fig.suptitle(
        f"Change of intent, {result['n_trajectories']} simulated trajectories "
        f"(bars: 95% bootstrap over trajectories)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


#: Short names of the MaxEnt variants in the claims table's header.
SHORT_NAMES = {
    "maxent": "state-updating, pos.",
    "maxent_frozen": "as released, pos.",
    "maxent_buttons": "state-updating, btn.",
    "maxent_frozen_buttons": "as released, btn.",
}


def _fmt(x: dict) -> str:
    return f"{x['mean']:.3f} ± {x['sd_noise']:.3f}" if "sd_noise" in x else f"{x['mean']:.3f}"


def markdown(result: dict) -> str:
    """``study_intent.md``: the table, the paper's claims beside ours and a short reading."""
    lines = [
        *accuracy_table(result),
        "",
        *notes(result),
        "",
        *claims_table(result),
        "",
        "(In brackets: RT − MaxEnt, pooled accuracy.)",
        "",
        "## Reading",
        "",
        reading(result),
        "",
        *goal_table(result),
    ]
    return "\n".join(lines)


def accuracy_table(result: dict) -> list[str]:
    """The title, what is measured, and Acc(eps) / Ada per estimator."""
    eps = result["epsilons_m"]
    est = result["estimators"]
    head = "| estimator | " + " | ".join(f"Acc({1000 * e:g} mm)" for e in eps) + " | Ada |"
    lines = [
        "# Change-of-intent study (paper Fig. 8(b))",
        "",
        f"{result['n_trajectories']} simulated six-button teleop trajectories (HIL, seeds "
        f"{result['seeds']['recording'][0]}-{result['seeds']['recording'][-1]}), each switching "
        f"from goal A to goal B; {result['n_noise_seeds']} noise draws per eps. Accuracy = "
        "share of ticks whose strict argmax is the intended goal, pooled over trajectories; "
        "mean ± sd over the noise draws (95% bootstrap intervals over trajectories in the JSON "
        "and the figure). " + result["protocol"]["tie_rule"],
        "",
        head,
        "|" + "---|" * (len(eps) + 2),
    ]
    for name in ESTIMATORS:
        r = est[name]
        cells = [_fmt(x) for x in r["robustness"]] + [f"{r['adaptability']['mean']:.3f}"]
        lines.append(f"| {r['label']} | " + " | ".join(cells) + " |")
    return lines


def notes(result: dict) -> list[str]:
    """The two paragraphs under the table: MaxEnt's inputs, and how the fusion was tuned."""
    lam = result["remedy"]["lambda"]
    st = result["recording_stats"]
    return [
        "MaxEnt 'pos.' (the spec's protocol, §3.3): u_t = 0.1·unit(x_{t+1} − x_t) m/s from the "
        "same noisy positions RT sees (×1.3 inside the predictor's update), updated on every "
        "tick with a non-zero displacement, none on the last tick (no successor); 'btn.': fed "
        f"the operator's recorded buttons instead. Before the switch the grasp point moves "
        f"{st['step_mm_median']:.1f} mm per tick (median); a button is held on "
        f"{100 * st['share_button_held']:.0f}% of the ticks and the noise-free displacement is "
        f"non-zero on {100 * st['share_moving']:.0f}% (the robot still coasts after a release).",
        "",
        f"RT + recursive fusion: forgetting factor λ = {lam:g} chosen on "
        f"{result['remedy']['selected_on']['n_trajectories']} recordings from seeds "
        f"{result['seeds']['tuning_recording'][0]}-{result['seeds']['tuning_recording'][-1]} "
        "(disjoint from the reported ones), by a criterion of RT + fusion alone (no MaxEnt in "
        "it, so not re-tuned for MaxEnt's input).",
    ]


def claims_table(result: dict) -> list[str]:
    """The paper's claims beside ours, one column per MaxEnt variant (the judged ones first)."""
    mi = result["maxent_input"]
    judged = mi["estimators"]
    order = judged + [m for m in ALL_MAXENT if m not in judged]
    lines = [
        "## The paper's claims beside ours",
        "",
        "Ours: a side wins when the paired 95% bootstrap interval (over trajectories) of "
        "RT − MaxEnt excludes 0 at every eps of the row. " + mi["note"] + " A claim holds "
        "when it holds against both judged variants (marked *).",
        "",
        "| zone | paper | "
        + " | ".join(f"vs MaxEnt {SHORT_NAMES[m]}" + (" *" if m in judged else "") for m in order)
        + " | holds |",
        "|---|---|" + "---|" * len(order) + "---|",
    ]
    for cl in result["claims"]:
        zone = (
            "Ada"
            if cl["zone"] == "adaptability"
            else "Acc(" + ", ".join(f"{1000 * e:g}" for e in cl["epsilons_m"]) + " mm)"
        )
        cells = [
            f"{cl[f'ours_vs_{m}']} (" + ", ".join(f"{d:+.3f}" for d in cl[f"rt_minus_{m}"]) + ")"
            for m in order
        ]
        lines.append(
            f"| {zone} | {cl['paper']} | "
            + " | ".join(cells)
            + f" | {'yes' if cl['agrees'] else 'no'} |"
        )
    return lines


def _cell(r: dict) -> str:
    return f"{r['diff']:+.3f} [{r['ci95'][0]:+.3f}, {r['ci95'][1]:+.3f}]"


def _yn(x: dict) -> str:
    return "yes" if x["met"] else "no"


def goal_table(result: dict) -> list[str]:
    """The beyond-the-paper goal: RT (and RT + fusion) minus the better MaxEnt per eps, against
    the judged input's MaxEnt and, beside, the other input's."""
    mi = result["maxent_input"]
    g = result["beyond_paper_goal"]
    other_key = next(k for k in g if k.startswith("vs_"))
    og = g[other_key]
    other_name = other_key[3:].replace("_fed", "")
    lines = [
        "## Beyond the paper: RT at least as accurate as MaxEnt at every eps",
        "",
        f"RT − the better MaxEnt variant [95% CI], MaxEnt fed '{mi['judged_against']}' (judged) "
        f"and, beside, fed '{other_name}'.",
        "",
        f"| eps [mm] | RT ({mi['judged_against']}) | RT+fusion ({mi['judged_against']}) | "
        f"RT ({other_name}) | RT+fusion ({other_name}) |",
        "|---|---|---|---|---|",
    ]
    rows = zip(
        g["rt"]["robustness"],
        g["rt_fused"]["robustness"],
        og["rt"]["robustness"],
        og["rt_fused"]["robustness"],
        strict=True,
    )
    for a, b, c, d in rows:
        lines.append(
            f"| {1000 * a['epsilon_m']:g} | {_cell(a)} | {_cell(b)} | {_cell(c)} | {_cell(d)} |"
        )
    lines.append(
        f"| Ada | {_cell(g['rt']['adaptability'])} | {_cell(g['rt_fused']['adaptability'])} | "
        f"{_cell(og['rt']['adaptability'])} | {_cell(og['rt_fused']['adaptability'])} |"
    )
    lines += [
        "",
        f"Met (against '{mi['judged_against']}'-fed MaxEnt) by plain RT: {_yn(g['rt'])}; by "
        f"RT + fusion: {_yn(g['rt_fused'])}. Against '{other_name}'-fed MaxEnt: plain RT "
        f"{_yn(og['rt'])}, RT + fusion {_yn(og['rt_fused'])}.",
    ]
    return lines
