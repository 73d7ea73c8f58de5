"""The shared-autonomy study's report: Markdown (Table II beside the paper's, tests, goal,
calibration, tuning, discussion), the bar chart, and the files under ``--out``."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from studies.shared_autonomy.settings import (
    GOAL_REDUCTION_PCT,
    METRIC_LABEL,
    METRICS,
    NAME,
    PAPER,
    PAPER_ROW,
    PAPER_STRAIGHT_M,
)


def _fmt(ms: dict | tuple, nd: int) -> str:
    m, s = (ms["mean"], ms["sd"]) if isinstance(ms, dict) else ms
    return f"{m:.{nd}f} ± {s:.{nd}f}"


_ND = {"time_s": 2, "inputs": 1, "path_m": 3}


def _p(x: float | None) -> str:
    return "n/a" if x is None else (f"{x:.4f}" if x >= 1e-4 else f"{x:.1e}")


def markdown(result: dict) -> str:
    """The study's Markdown report (table beside the paper's, tests, calibration, goal)."""
    s, cfg = result["summary"], result["config"]
    lines = [
        "# Shared-autonomy study (Table II) with simulated operators",
        "",
        f"Command: `{result['provenance']['command']}`; wall time "
        f"{result['provenance']['wall_s']:.0f} s. {cfg['operators']} simulated operators × "
        f"{cfg['rounds']} round(s) × 4 trials per method (lockstep HIL, PyBullet Panda, virtual "
        f"CAN bus); model `{cfg['model']}` (sha256 `{result['model']['sha256'][:12]}…`).",
        "",
        "Ours: mean ± sd across operators of per-operator means. Success (the intended cube "
        "grasped) first; time and inputs per successful trial, path per round (the mean "
        "successful trial x 4); time with penalty counts a failure as the 40 s time-out. Inputs "
        "are 0.1 s operator ticks with a button held. Paper: Table II (10 people, real FR3); its "
        "MaxEnt IOC row ran the released (frozen-state) code, so it stands beside maxent-frozen.",
        "",
        "| method | success | time [s] | paper | inputs | paper | path/round [m] | paper | "
        "time w/ penalty [s] | path/straight | presses |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in result["methods"]:
        row = [m, f"{100 * s[m]['success_rate']['mean']:.0f} %"]
        for k in METRICS:
            row.append(_fmt(s[m][k], _ND[k]))
            pr = PAPER_ROW.get(m)
            row.append(_fmt(PAPER[pr][k], _ND[k]) if pr else "–")
        row += [
            f"{s[m]['time_penalised_s']['mean']:.2f}",
            f"{s[m]['path_over_straight']['mean']:.3f}",
            f"{s[m]['presses']['mean']:.1f}",
        ]
        lines.append("| " + " | ".join(row) + " |")
    rel, prel = result["relative_change_vs_teleop_pct"], result["paper_relative_change_pct"]
    lines += [
        "",
        "RT vs teleop [%] (negative = reduction): "
        + ", ".join(f"{k} {rel['rt'][k]:+.1f} (paper {prel[k]:+.1f})" for k in METRICS)
        + ".",
        "",
        "## Paired tests, RT vs each baseline (across operators)",
        "",
        "Exact two-sided sign-flip permutation test on the per-operator differences (all 2^n sign "
        "patterns) and paired t test (t from numpy, p from scipy.stats.t).",
        "",
        "| RT vs | metric | mean diff | t | p (t) | p (sign flip) |",
        "|---|---|---|---|---|---|",
    ]
    for rt, tests in result["tests"].items():
        for base, per in tests.items():
            for k in METRICS:
                x = per[k]
                t = "n/a" if x["t"] is None else f"{x['t']:+.2f}"
                lines.append(
                    f"| {rt} vs {base} | {k} | {x['mean_diff']:+.{_ND[k]}f} | {t} | {_p(x['p'])} "
                    f"| {_p(x['p_sign_flip'])} |"
                )
    lines += ["", "## Goal", ""]
    lines.append(
        f"RT reduces time, inputs and path vs teleop by ≥ {GOAL_REDUCTION_PCT:g} % each and beats "
        "both MaxEnt variants (means) on all three:"
    )
    lines.append("")
    for rt, goal in result["goal"].items():
        for k in METRICS:
            g = goal[k]
            lines.append(
                f"- {rt}, {k}: **{'met' if g['met'] else 'not met'}** (reduction "
                f"{g['reduction_pct']:.1f} %; below maxent-frozen: {g['below_maxent-frozen']}; "
                f"below maxent: {g['below_maxent']})"
            )
    lines += ["", "## Operator calibration", ""] + calibration_lines(result["calibration"])
    lines += ["", "## RT settings searched (tuning operators only)", ""]
    lines += tuning_lines(result["rt_tuning"])
    lines += ["", "## What differs and why", ""] + discussion(result)
    return "\n".join(lines)


def calibration_lines(cal: dict) -> list[str]:
    """The calibration paragraph of the report."""
    b, a = cal["before"], cal["after"]
    out = [
        f"Target: teleop path / straight ≈ {cal['target_ratio']} (the paper's "
        f"{PAPER['teleop']['path_m'][0]} m per round over the {PAPER_STRAIGHT_M} m straight-line "
        f"sum). Measured in teleop on {len(cal['seeds'])} calibration operators (seeds "
        f"{cal['seeds'][0]}..{cal['seeds'][-1]}, {cal['rounds']} round(s) each, disjoint from "
        "the reported seeds):",
        "",
        f"- before (`OperatorConfig.draw_uncalibrated`): {b['pooled']:.3f} pooled, "
        f"{_fmt(b, 3)} across operators;",
        f"- after (`OperatorConfig.draw`): {a['pooled']:.3f} pooled, {_fmt(a, 3)} across "
        "operators;",
        f"- on the reported operators' teleop runs: {cal['reported_teleop']['pooled']:.3f}.",
        "",
        "Changes:",
        "",
    ]
    return out + [f"- {c}" for c in cal["changes"]]


def tuning_lines(log: dict) -> list[str]:
    """The RT tuning search as a table plus its findings."""
    out = [
        f"Operators {log['seeds'][0]}..{log['seeds'][-1]} ({log['rounds']} round each), "
        "disjoint from the reported and calibration ones; mean over operators.",
        "",
        "| setting | time [s] | inputs | path/round [m] | success |",
        "|---|---|---|---|---|",
    ]
    rows = [(k, v) for k, v in log["baselines"].items()] + [
        (f"rt: {k}", v) for k, v in log["rt"].items()
    ]
    for name, (t, i, p, ok) in rows:
        out.append(f"| {name} | {t:.2f} | {i:.1f} | {p:.3f} | {100 * ok:.0f} % |")
    return out + [""] + [f"- {f}" for f in log["findings"]]


def discussion(result: dict) -> list[str]:
    """2-4 sentences on what differs from the paper and why, phrased from the numbers."""
    s = result["summary"]
    tel = s["teleop"]
    per_input = tel["path_m"]["mean"] / 4 / tel["inputs"]["mean"]
    paper_per_input = PAPER["teleop"]["path_m"][0] / 4 / PAPER["teleop"]["inputs"][0]
    rel = result["relative_change_vs_teleop_pct"]["rt"]
    prel = result["paper_relative_change_pct"]
    fro, upd = s["maxent-frozen"]["path_m"]["mean"], s["maxent"]["path_m"]["mean"]
    out = [
        f"Absolute inputs are not comparable: ours count 0.1 s ticks ({per_input * 1000:.1f} mm "
        f"of path per input in teleop) while the paper's loop ran at ≈6.8 Hz "
        f"({paper_per_input * 1000:.1f} mm per input), and our simulated operator idles less "
        f"(teleop {tel['time_s']['mean']:.2f} s per trial vs the paper's "
        f"{PAPER['teleop']['time_s'][0]} s), so compare relative changes.",
        f"RT changes time / inputs / path by {rel['time_s']:+.1f} / {rel['inputs']:+.1f} / "
        f"{rel['path_m']:+.1f} % against teleop (paper {prel['time_s']:+.1f} / "
        f"{prel['inputs']:+.1f} / {prel['path_m']:+.1f} %, i.e. the paper itself misses 20 % on "
        "inputs and path).",
        _rt_vs_maxent(result),
        f"MaxEnt as released (frozen state, {fro:.3f} m per round) and state-updating "
        f"({upd:.3f} m) differ by {100 * (fro / upd - 1):+.1f} %: the frozen belief stays near "
        "uniform, and a near-uniform pull toward the cube cluster already helps here.",
    ]
    return out


def _rt_vs_maxent(result: dict) -> str:
    """One sentence: RT against the two MaxEnt variants (path), with the sign-flip p-values."""
    s, tests = result["summary"], result["tests"]["rt"]
    rt = s["rt"]["path_m"]["mean"]
    parts = []
    for b in ("maxent-frozen", "maxent"):
        d = 100.0 * (rt / s[b]["path_m"]["mean"] - 1.0)
        parts.append(f"{d:+.1f} % against {b} (p = {_p(tests[b]['path_m']['p_sign_flip'])})")
    return (
        f"RT's path per round is {' and '.join(parts)}; MaxEnt's help has a fixed strength (the "
        "command is bisected with a pull toward the belief-weighted cubes, mostly down from "
        "home, like every straight line to a cube), while RT's goal field follows a belief that "
        "is often wrong early, and strengthening it grasps wrong cubes (see the tuning table)."
    )


def figure(result: dict, path: Path) -> None:
    """Table II as bars: 3 panels, our mean ± sd per method, the paper's values as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, methods = result["summary"], result["methods"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    x = np.arange(len(methods))
    colors = plt.get_cmap("tab10")(np.arange(len(methods)))
    for ax, k in zip(axes, METRICS, strict=True):
        ax.bar(
            x,
            [s[m][k]["mean"] for m in methods],
            yerr=[s[m][k]["sd"] for m in methods],
            color=colors,
            capsize=4,
            label="ours (sim)",
        )
        for i, m in enumerate(methods):
            pr = PAPER_ROW.get(m)
            if pr:
                mu, sd = PAPER[pr][k]
                ax.errorbar(
                    i,
                    mu,
                    yerr=sd,
                    fmt="D",
                    color="k",
                    capsize=3,
                    ms=5,
                    label="paper (real)" if i == 0 else None,
                )
        ax.set_xticks(x, methods, rotation=20)
        ax.set_title(METRIC_LABEL[k])
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        f"Shared autonomy, {result['config']['operators']} simulated operators × "
        f"{result['config']['rounds']} rounds (mean ± sd across operators)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(out_dir: str, result: dict) -> None:
    """JSON, Markdown and PNG under ``out_dir``; prints where they went and the goal verdict."""
    from studies import _report

    md = markdown(result)
    j, m = _report.write(out_dir, NAME, result, md)
    png = Path(out_dir) / f"study_{NAME}.png"
    figure(result, png)
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("| method"))
    table = lines[i : lines.index("", i)]  # the main table, up to the blank line after it
    sys.stdout.write("\n".join(table) + "\n")
    verdict = ", ".join(
        f"{k} {'met' if result['goal']['rt'][k]['met'] else 'not met'}" for k in METRICS
    )
    sys.stdout.write(f"wrote {j}, {m}, {png}; goal (rt): {verdict}\n")
