"""The Markdown of an evaluation (:func:`export.evaluate.evaluate`'s result): a table per
protocol, what its windows are, and a verdict line per predictor (and per operator style)
against constant velocity."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rtctl.progress import plural

#: What each protocol's windows are, as the Markdown says it.
PROTOCOL_NOTES = {
    "t8": "every non-overlapping 2 s chunk of each trajectory at 10 Hz: 0.8 s of history (8 "
    "frames), then the 1.2 s predicted",
    "t3-7": "the same chunks with only 0.3-0.7 s of history (3-7 frames): a motion's start",
}


def _verdict(label: str, ratio: float) -> str:
    """One line: a predictor's most-likely ADE against constant velocity's."""
    if ratio < 1.0:
        return f"- {label}: {ratio:.3g}x constant velocity's ADE, better than physics here"
    return (
        f"- {label}: {ratio:.3g}x constant velocity's ADE, **worse than physics here**: "
        "constant velocity predicts this data better"
    )


def markdown(result: dict[str, Any]) -> str:
    """A table per protocol: rows = predictors and modes, ADE/FDE [mm]; what the protocol
    means; a verdict line per predictor (and, on operator data, per style) against constant
    velocity."""
    lines = [
        f"Evaluation on {result['data']} "
        f"({result['subset']}, {plural(result['trajectories'], 'trajectory', 'trajectories')})",
        "",
    ]
    for proto, e in result["protocols"].items():
        lines += [
            f"### protocol {proto} ({plural(e['windows'], 'window')})",
            "",
            f"Windows: {PROTOCOL_NOTES.get(proto, proto)}.",
            "",
            "| predictor | ADE [mm] | FDE [mm] | NLL |",
            "|---|---|---|---|",
        ]
        for name, m in e["models"].items():
            label = f"{m['kind']} `{Path(name).name}`"
            for key, v in m.items():
                if isinstance(v, dict):
                    nll = m.get("nll_nats_per_step", "") if key == "most_likely" else ""
                    lines.append(
                        f"| {label} {key.replace('_', ' ')} | {v['ade_mm']:.2f} "
                        f"| {v['fde_mm']:.2f} | {nll} |"
                    )
        for key, v in e["baselines"].items():
            lines.append(f"| {key.replace('_', ' ')} | {v['ade_mm']:.2f} | {v['fde_mm']:.2f} | |")
        lines.append("")
        cv = e["baselines"]["constant_velocity"]["ade_mm"]
        for name, m in e["models"].items():
            if cv > 0:
                ratio = m["most_likely"]["ade_mm"] / cv
                lines.append(_verdict(f"{m['kind']} `{Path(name).name}` most likely", ratio))
        lines.append("")
        if "constant_input" in e:
            lines += _operator_markdown(e)
    return "\n".join(lines)


def _ml_cell(section: dict, name: str) -> str:
    """``ADE / FDE (x CV)`` of a model's most likely prediction in a section, or ``-``."""
    if not section.get("windows"):
        return "-"
    m, r = section["models"][name]["most_likely"], section["ratio_to_constant_velocity"][name]
    return f"{m['ade_mm']:.2f} / {m['fde_mm']:.2f} ({r['ade']}x CV)"


def _operator_markdown(e: dict[str, Any]) -> list[str]:
    """Operator data's rows: most likely on all and constant-input windows, per style."""
    c = e["constant_input"]
    lines = [
        f"Most likely ADE / FDE [mm] and ADE ratio to constant velocity; constant input: "
        f"{plural(c['windows'], 'window')} of {e['windows']} with the input constant over the "
        "horizon",
        "",
        "| predictor | style | all windows | constant input |",
        "|---|---|---|---|",
    ]
    for name, m in e["models"].items():
        label = f"{m['kind']} `{Path(name).name}`"
        lines.append(f"| {label} | all | {_ml_cell(e, name)} | {_ml_cell(c, name)} |")
        for style, s in e["by_style"].items():
            cells = f"{_ml_cell(s, name)} | {_ml_cell(s['constant_input'], name)}"
            lines.append(f"| {label} | {style} ({s['windows']}) | {cells} |")
    lines.append("")
    for name, m in e["models"].items():
        label = f"{m['kind']} `{Path(name).name}`"
        worse = [
            f"{style} ({s['ratio_to_constant_velocity'][name]['ade']}x)"
            for style, s in e["by_style"].items()
            if s.get("windows") and s["ratio_to_constant_velocity"][name]["ade"] >= 1.0
        ]
        lines.append(
            f"- {label}, per style: worse than constant velocity on {', '.join(worse)}"
            if worse
            else f"- {label}, per style: better than constant velocity on every style"
        )
    lines.append("")
    return lines
