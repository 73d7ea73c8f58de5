"""The shared-autonomy benchmark's Markdown tables and captured-share heat map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from studies.shared_autonomy.bench_analysis import BASELINES
from studies.shared_autonomy.settings import PAPER

NAME = "shared_autonomy_benchmark"


def _f(x: float | None, nd: int = 2, pct: bool = False) -> str:
    if x is None:
        return "–"
    return f"{100 * x:.0f} %" if pct else f"{x:.{nd}f}"


def _ci(d: dict | None) -> str:
    if not d or d.get("diff") is None:
        return "–"
    lo, hi = d["ci95"]
    return f"{d['diff']:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def _p(x: float | None) -> str:
    return "–" if x is None else (f"{x:.3f}" if x >= 0.001 else "<0.001")


def _uniform(r: dict) -> str:
    for k, v in r.items():
        if k.startswith("time_vs_") and k.endswith("-uniform"):
            p = r.get("p_vs_" + k[len("time_vs_") :])
            return f"{_ci(v)} (p {_p(p)})" if v and v.get("diff") is not None else "–"
    return "–"


def method_table(rows: dict[str, dict[str, Any]]) -> list[str]:
    """One Markdown table of ``rows`` (method -> row of :mod:`bench_analysis`); a collisions
    column where the rows have one (a table with obstacles)."""
    hits = any(r.get("collisions") is not None for r in rows.values())
    head = (
        "| method | success | " + ("collisions | " if hits else "")
        + "time [s] | time w/ penalty [s] | inputs | path/round [m] | "
        "captured time | captured path | Δ time vs maxent [s, 95 %] | p vs maxent | "
        "p vs maxent-frozen | Δ time vs its law's uniform bound [s, 95 %] | trials |"
    )  # fmt: skip
    out = [head, "|" + "---|" * (13 + hits)]
    for m, r in rows.items():
        col = f"{_f(r.get('collisions'), pct=True)} | " if hits else ""
        out.append(
            f"| {m} | {_f(r['success'], pct=True)} | {col}{_f(r['time_s'])} | "
            f"{_f(r['time_penalised_s'])} | {_f(r['inputs'], 1)} | {_f(r['path_m'], 3)} | "
            f"{_f(r['captured_time'], pct=True)} | {_f(r['captured_path'], pct=True)} | "
            f"{_ci(r.get('time_vs_maxent'))} | {_p(r.get('p_vs_maxent'))} | "
            f"{_p(r.get('p_vs_maxent-frozen'))} | {_uniform(r)} | {r['n_trials']} |"
        )
    return out


def gap_table(result: dict) -> list[str]:
    """Per cell: what a perfect belief is worth under each law (uniform - oracle) and the
    captured time share of the learned and hand-made beliefs."""
    head = (
        "| cell | RT law: uniform − oracle [s] | (share of oracle gain) | MaxEnt law: uniform − "
        "oracle [s] | (share) | rt captured | rt-paper captured | maxent captured |"
    )
    out = [head, "|" + "---|" * 8]
    for c, gaps in result["belief_gap"].items():
        rows = result["cells"][c]
        rt, mx = gaps.get("rt", {}), gaps.get("maxent", {})

        def cap(m: str, rows: dict = rows) -> str:
            return _f(rows[m]["captured_time"], pct=True) if m in rows else "–"

        out.append(
            f"| {c} | {_f(rt.get('time_s'))} | {_f(rt.get('share_of_oracle_gain'), pct=True)} | "
            f"{_f(mx.get('time_s'))} | {_f(mx.get('share_of_oracle_gain'), pct=True)} | "
            f"{cap('rt')} | {cap('rt-paper')} | {cap('maxent')} |"
        )
    return out


def _interval(d: dict | None, nd: int = 2, scale: float = 1.0, unit: str = "") -> str:
    """``diff [lo, hi]`` of a ``{"diff", "ci95"}`` (``diff`` alone without an interval)."""
    if not d or d.get("diff") is None:
        return "–"

    def f(v: float) -> str:
        return f"{scale * v:+.{nd}f}"

    if not d.get("ci95"):
        return f(d["diff"]) + unit
    lo, hi = d["ci95"]
    return f"{f(d['diff'])}{unit} [{f(lo)}, {f(hi)}]"


def contribution_table(result: dict, row: str = "rt", key: str = "model_contribution") -> list[str]:
    """What the learned model adds: ``rt`` minus each no-model bound, overall and per cell
    (``model_contribution`` of :mod:`bench_analysis`); with ``row="rt-oracle"`` and
    ``key="ceiling"`` the most any model could add. Empty where none was run."""
    overall = result["overall"].get(row, {}).get(key) or {}
    if not overall:
        return []
    head = f"| cell | {row} − | Δ time [s, 95 %] | p (time) | Δ path [m, 95 %] | Δ success [95 %] |"
    out = [head, "|" + "---|" * 6]
    rows = [("overall", overall)] + [
        (c, rows.get(row, {}).get(key) or {}) for c, rows in result["cells"].items()
    ]
    for cell, contrib in rows:
        for bound, d in contrib.items():
            p = d["time_s"].get("p")
            out.append(
                f"| {cell} | {bound} | {_interval(d['time_s'])} | "
                f"{_p(p) if p is not None else '–'} | {_interval(d['path_m'], 3)} | "
                f"{_interval(d['success'], 0, 100.0, ' pp')} |"
            )
    return out


def markdown(result: dict) -> str:
    """The benchmark's report: settings, the overall table, where beliefs matter, per cell."""
    s = result["settings"]
    pv = result["provenance"]
    lines = [
        "# Shared-autonomy benchmark",
        "",
        f"Command: `{pv['command']}` ({pv['wall_s']:.0f} s wall, "
        f"{s.get('runs_wall_s_sum', 0):.0f} s summed over the runs; "
        f"git {pv['machine']['git_commit']}); "
        f"model `{s['model']}` sha256 `{s['model_sha256'][:16]}…`.",
        f"{len(result['cells'])} cells (scene × operator style), {s['operators']} operator(s) "
        f"(seeds {s['seeds'][0]}–{s['seeds'][-1]}) × {s['rounds']} round(s) per cell and method; "
        f"{engine_text(s)} at 250 Hz; a trial fails after {s['max_trial_s']:.0f} s.",
        "Captured share = (teleop − method) / (teleop − oracle of the method's law); time, inputs "
        "and path over successful trials (studies/shared_autonomy/bench_analysis.py).",
    ]
    if s.get("precision_cell_s") is not None:
        lines.append(
            f"Precision: the median 95 % interval of one cell's rt − maxent time is "
            f"±{s['precision_cell_s']:.2f} s; overall (over all cells) it is given per row."
        )
    lines += ["", "## Overall (every cell weighted equally)", "", *method_table(result["overall"])]
    contrib = contribution_table(result)
    if contrib:
        lines += [
            "",
            "## What the learned model adds",
            "",
            "rt minus its no-model bounds: rt-cv (the shipped law and belief, the learned "
            "trajectory replaced by constant velocity) and rt-nomodel (no model: the "
            "motion-only filter, a constant-velocity path). Negative time or path, positive "
            "success: the model helps. Overall over (cell, operator) units (path per round), "
            "per cell over trials (path per trial).",
            "",
            *contrib,
        ]
    ceiling = contribution_table(result, "rt-oracle", "ceiling")
    if ceiling:
        lines += [
            "",
            "## The most any model could add",
            "",
            "rt-oracle (the cube reached for, certain; the learned path) minus a no-model "
            "bound is what rt minus that bound would be if the model made the belief perfect: "
            "the ceiling of the model's contribution under this law. Minus rt-oracle-cv (the "
            "same oracle, a constant-velocity path) it is what the learned path adds once the "
            "goal is known.",
            "",
            *ceiling,
        ]
    lines += [
        "",
        "The paper's Table II (10 people, one 4-cube table, time per trial): teleop "
        f"{PAPER['teleop']['time_s'][0]} s, MaxEnt {PAPER['maxent']['time_s'][0]} s, RT "
        f"{PAPER['rt']['time_s'][0]} s; it reports no bounds.",
        "",
        "## Where beliefs matter",
        "",
        *gap_table(result),
        "",
        "## Per cell",
    ]
    for c, rows in result["cells"].items():
        lines += ["", f"### {c}", "", *method_table(rows)]
    return "\n".join(lines) + "\n"


def heatmap(result: dict, path: Path) -> None:
    """PNG: captured time share, methods (rows, teleop left out) x cells (columns), with the
    overall column last."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cells = list(result["cells"])
    methods = [m for m in result["overall"] if m != "teleop"]
    cols = [*cells, "overall"]
    val = np.full((len(methods), len(cols)), np.nan)
    for j, c in enumerate(cols):
        rows = result["overall"] if c == "overall" else result["cells"][c]
        for i, m in enumerate(methods):
            v = rows.get(m, {}).get("captured_time")
            if v is not None:
                val[i, j] = v
    fig, ax = plt.subplots(figsize=(max(7.0, 0.55 * len(cols) + 2.5), 0.45 * len(methods) + 2.2))
    im = ax.imshow(np.clip(val, -1.0, 1.5), cmap="RdYlGn", vmin=-1.0, vmax=1.5, aspect="auto")
    for i in range(len(methods)):
        for j in range(len(cols)):
            if np.isfinite(val[i, j]):
                ax.text(j, i, f"{val[i, j]:.2f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(methods)), methods, fontsize=8)
    ax.axvline(len(cells) - 0.5, color="k", lw=1)
    ax.set_title(
        "captured share of the oracle's time gain\n"
        "(teleop − method) / (teleop − oracle of its law)",
        fontsize=9,
    )
    fig.colorbar(im, ax=ax, fraction=0.03)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def engine_text(settings: dict) -> str:
    """What ran the trials, in words: the lockstep HIL (the Panda), or the kinematic runner on
    ``settings["robot"]``."""
    if settings.get("engine", "lockstep") == "lockstep":
        return "lockstep HIL"
    return f"kinematic runner (robot {settings.get('robot', 'panda')}: no physics, no bus)"


def write_bench(out_dir: str, result: dict) -> list[Path]:
    """``<out>/study_shared_autonomy_benchmark.{json,md,png}``; returns the paths."""
    from studies import _report

    paths = list(_report.write(out_dir, NAME, result, markdown(result)))
    png = Path(out_dir) / f"study_{NAME}.png"
    heatmap(result, png)
    return [*paths, png]


__all__ = ["BASELINES", "NAME", "heatmap", "markdown", "write_bench"]
