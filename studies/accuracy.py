"""``rtctl study accuracy``: the paper's Table I (prediction accuracy in Traj100k) beside ours.

Rows, all at the paper's protocol t = 8 (every 20-frame 10 Hz chunk, present index 8, 12 future
frames = 1.2 s), ADE/FDE in mm:

* RT most likely (the shipped model, ``--rt``);
* RT best-of-K modes (the paper-configuration K = 25 model, ``--rt-modes``): every latent class
  decoded with mean feedback, the best one kept; this is what the authors' code reports as
  "Best-of-20" (specs/rt-model.md §4);
* RT best-of-N samples (``--rt``): z ~ p(z|x) and Gaussian feedback noise, seeded;
* the residual LSTM (``--lstm``), most likely (it is deterministic);
* constant velocity and zero velocity.

Each is evaluated on the 10 % test split of ``--data`` and on every trajectory of
``--reference`` (made by the authors' generator). The metrics come from
:mod:`export.evaluate` unchanged, so the numbers equal those of ``rtctl evaluate`` for the same
models, data, samples and seed. Writes ``OUT/study_accuracy.json`` and
``OUT/study_accuracy.md`` via :mod:`studies._report`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export import checkpoint
from export import evaluate as ev
from export.windows import Windows
from rtctl import data
from rtctl.errors import ConfigError, DataError, RtctlError
from rtctl.progress import Progress
from studies import _report

#: Where the paper's numbers come from.
PAPER_SOURCE = (
    "robot-trajectron.tex, Table I 'The performance comparison in Traj100k' (tab:simulation)"
)

#: Table I as printed, ADE/FDE [mm]: method -> column -> (ADE, FDE), or None where it says "-".
PAPER_TABLE: dict[str, dict[str, tuple[float, float] | None]] = {
    "Vanilla LSTM": {"Best-of-20": None, "Most likely": (136.95, 115.47)},
    "Robot Trajectron": {"Best-of-20": (17.82, 26.97), "Most likely": (30.58, 49.94)},
}

#: The authors' released RT checkpoint on trajectories of the reference run, t = 8, ADE/FDE
#: [mm] (../shared/reference/README.md): evidence that the paper's figures are what their
#: training reaches on this task.
AUTHORS_CHECKPOINT_MM = {"most_likely": (33.7, 62.1), "best_of_25_modes": (22.1, 39.5)}

#: The paper's protocol; ``--protocols`` may add the t in {3..7} one.
MAIN_PROTOCOL = "t8"

#: ``--quick``: evaluate only this many trajectories of each set, protocol t = 8 only.
QUICK_TRAJECTORIES = 60

#: The two evaluation sets: key -> (option, attribute of the parsed arguments).
DATASETS = {"test": ("--data", "data"), "reference": ("--reference", "reference")}

#: The three models: key -> (option, required kind).
MODELS = {"rt": ("--rt", "rt"), "rt_modes": ("--rt-modes", "rt"), "lstm": ("--lstm", "lstm")}


@dataclass(frozen=True)
class Row:
    """One line of the table.

    Attributes:
        id: key in the JSON.
        label: text in the table; ``{K}`` and ``{N}`` are filled in.
        source: ``"rt"``, ``"rt_modes"``, ``"lstm"`` (a key of :data:`MODELS`) or
            ``"baselines"``.
        metric: key of the evaluator's metrics: ``most_likely``, ``best_of_modes`` (for
            ``best_of_{K}_modes``), ``best_of_samples`` (``best_of_{N}_samples``) or a baseline.
        paper: ``(method, column)`` of :data:`PAPER_TABLE` printed beside it, or None.
    """

    id: str
    label: str
    source: str
    metric: str
    paper: tuple[str, str] | None


ROWS = (
    Row(
        "rt_most_likely", "RT most likely", "rt", "most_likely", ("Robot Trajectron", "Most likely")
    ),
    Row(
        "rt_best_of_modes",
        "RT best-of-{K} modes",
        "rt_modes",
        "best_of_modes",
        ("Robot Trajectron", "Best-of-20"),
    ),
    Row(
        "rt_best_of_samples",
        "RT best-of-{N} samples",
        "rt",
        "best_of_samples",
        ("Robot Trajectron", "Best-of-20"),
    ),
    Row(
        "lstm_most_likely", "residual LSTM", "lstm", "most_likely", ("Vanilla LSTM", "Most likely")
    ),
    Row("constant_velocity", "constant velocity", "baselines", "constant_velocity", None),
    Row("zero_velocity", "zero velocity", "baselines", "zero_velocity", None),
)


def build_parser() -> argparse.ArgumentParser:
    """The study's options (``rtctl study accuracy --help``)."""
    p = argparse.ArgumentParser(
        prog="rtctl study accuracy",
        description=(
            "Reproduce the paper's Table I: ADE/FDE [mm] at protocol t = 8 of RT (most likely, "
            "best of the K = 25 model's modes, best of N samples), the residual LSTM, constant "
            "velocity and zero velocity, on our test split and on the authors'-generator "
            "reference set, the paper's numbers beside ours. Writes OUT/study_accuracy.json and "
            "OUT/study_accuracy.md."
        ),
    )
    p.add_argument(
        "--data",
        default="data/traj100k",
        help="our dataset directory (its fixed 10 %% test split is used) or a .npz file (all "
        "of it is used); default data/traj100k",
    )
    p.add_argument(
        "--reference",
        default="../shared/reference/authors_generator_200.npz",
        help="reference .npz from the authors' generator, used whole "
        "(default ../shared/reference/authors_generator_200.npz)",
    )
    p.add_argument(
        "--rt",
        default="models/rt-traj100k.pt",
        help="shipped RT checkpoint for the most-likely and best-of-N-samples rows "
        "(default models/rt-traj100k.pt, K = 1)",
    )
    p.add_argument(
        "--rt-modes",
        default="models/rt-traj100k-run1",
        help="RT checkpoint with K > 1 latent modes for the best-of-K-modes row, or a training "
        "run directory holding model.pt (default models/rt-traj100k-run1, the paper's K = 25)",
    )
    p.add_argument(
        "--lstm",
        default="models/lstm-traj100k.pt",
        help="residual-LSTM checkpoint (default models/lstm-traj100k.pt)",
    )
    p.add_argument(
        "--samples", type=_positive_int, default=20, help="N of best-of-N samples (default 20)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the RT samples (default 0)")
    p.add_argument(
        "--protocols",
        nargs="+",
        choices=ev.PROTOCOLS,
        default=[MAIN_PROTOCOL],
        help="evaluation protocols (default t8, the paper's; adding t3-7 costs about 5x more)",
    )
    p.add_argument("--out", default="results", help="output directory (default results)")
    p.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads (default 1)")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"small run for tests: the first {QUICK_TRAJECTORIES} trajectories of each set, "
        "protocol t8 only",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table on stdout")
    return p


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return v


def resolve_model_path(path: str | Path, option: str) -> Path:
    """The checkpoint file behind ``path``: the file itself, or ``model.pt`` of a run directory.

    Raises:
        ConfigError: nothing there, in one line naming the path and ``option``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "model.pt"
    if not p.is_file():
        raise ConfigError(f"{p}: no such model file (given by {option})")
    return p


def load_models(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Load the three checkpoints of ``args``; key -> ``{"path", "model", "blob"}``.

    Raises:
        ConfigError: a missing or foreign file, a wrong model kind, or a ``--rt-modes`` model
            with a single mode; the message names the option.
    """
    out = {}
    for key, (option, kind) in MODELS.items():
        path = resolve_model_path(getattr(args, key), option)
        try:
            model, blob = checkpoint.load(path)
        except RtctlError as exc:
            raise ConfigError(f"{exc} (given by {option})") from exc
        if blob["model"] != kind:
            raise ConfigError(f"{path}: a {blob['model']!r} model; {option} expects {kind!r}")
        if key == "rt_modes" and model.cfg.K < 2:
            raise ConfigError(
                f"{path}: K = {model.cfg.K}, a single latent mode; {option} needs a model with "
                "K > 1 (the paper's is K = 25)"
            )
        out[key] = {"path": path, "model": model, "blob": blob}
    return out


def load_set(path: str | Path, option: str, quick: bool) -> tuple[data.TrajectorySet, str]:
    """The evaluation trajectories of ``path`` (a directory's test split, or a whole ``.npz``)
    and how they were chosen; with ``quick`` only the first :data:`QUICK_TRAJECTORIES`.

    Raises:
        DataError: missing or unreadable, naming the path and ``option``.
    """
    if not Path(path).exists():
        raise DataError(path, f"no such dataset directory or .npz file (given by {option})")
    try:
        ts, which = ev.evaluation_set(path)
    except DataError as exc:
        raise DataError(exc.path, f"{exc.problem} (given by {option})") from exc
    if quick and len(ts) > QUICK_TRAJECTORIES:
        ts = ts.subset(np.arange(QUICK_TRAJECTORIES))
        which += f", first {QUICK_TRAJECTORIES} (--quick)"
    return ts, which


def decodes(m: dict[str, Any], n_samples: int) -> int:
    """Trajectories one window costs ``m`` in :func:`export.evaluate.predictor_metrics`: the
    progress bar's unit (RT: most likely + K modes + N samples + the NLL's K; others: 1)."""
    return 1 + 2 * int(m["model"].cfg.K) + n_samples if m["blob"]["model"] == "rt" else 1


def evaluate_windows(
    windows: dict[str, Windows],
    models: dict[str, dict[str, Any]],
    n_samples: int,
    seed: int,
    progress: Progress | None,
) -> dict[str, Any]:
    """Every model and baseline on each protocol's windows, by :mod:`export.evaluate`'s own
    functions.

    Args:
        windows: protocol -> its windows of one evaluation set.
        models: as :func:`load_models` returns them.

    Returns ``{protocol: {"windows": int, "baselines": {...}, "models": {key: metrics}}}``,
    metrics as :func:`export.evaluate.predictor_metrics` gives them (ADE/FDE in mm)."""
    out: dict[str, Any] = {}
    for proto, w in windows.items():
        entry: dict[str, Any] = {"windows": len(w), "baselines": ev.baseline_metrics(w)}
        entry["models"] = {}
        for key, m in models.items():
            entry["models"][key] = ev.predictor_metrics(
                m["model"],
                m["blob"]["model"],
                w,
                n_samples,
                seed,
                residual_cov=m["blob"].get("residual_cov"),
            )
            if progress is not None:
                progress.update(len(w) * decodes(m, n_samples), extra=f"{proto} {key}")
        out[proto] = entry
    return out


def metric_key(row: Row, K: int, n_samples: int) -> str:
    """The evaluator's key for ``row``'s metric (``best_of_25_modes``, ``best_of_20_samples``)."""
    if row.metric == "best_of_modes":
        return f"best_of_{K}_modes"
    if row.metric == "best_of_samples":
        return f"best_of_{n_samples}_samples"
    return row.metric


def paper_entry(row: Row) -> dict[str, Any] | None:
    """The paper's numbers printed beside ``row`` (with the column they come from), or None."""
    if row.paper is None or PAPER_TABLE[row.paper[0]][row.paper[1]] is None:
        return None
    ade, fde = PAPER_TABLE[row.paper[0]][row.paper[1]]
    return {"method": row.paper[0], "column": row.paper[1], "ade_mm": ade, "fde_mm": fde}


def build_rows(evals: dict[str, dict[str, Any]], K: int, n_samples: int) -> list[dict[str, Any]]:
    """The table's rows: id, label, the paper's numbers and ours per set and protocol [mm]."""
    rows = []
    for row in ROWS:
        key = metric_key(row, K, n_samples)
        ours = {
            name: {
                proto: dict(
                    e["baselines"][key]
                    if row.source == "baselines"
                    else e["models"][row.source][key]
                )
                for proto, e in per_proto.items()
            }
            for name, per_proto in evals.items()
        }
        rows.append(
            {
                "id": row.id,
                "label": row.label.format(K=K, N=n_samples),
                "model": row.source if row.source != "baselines" else None,
                "metric": key,
                "paper": paper_entry(row),
                "ours": ours,
            }
        )
    return rows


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
        "latent modes (specs/rt-model.md §4), so it stands beside our best-of-modes row and "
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


def _dataset_info(path: str, ts: data.TrajectorySet, which: str, ev_set: dict) -> dict[str, Any]:
    p = Path(path)
    ident = p / data.MANIFEST if p.is_dir() else p
    return {
        "path": str(path),
        "subset": which,
        "trajectories": len(ts),
        "windows": {proto: e["windows"] for proto, e in ev_set.items()},
        "sha256": _report.sha256(ident),
        "sha256_of": ident.name,
    }


def _model_info(m: dict[str, Any], option: str) -> dict[str, Any]:
    record = m["blob"].get("record") or {}
    return {
        "path": str(m["path"]),
        "option": option,
        "kind": m["blob"]["model"],
        "K": int(m["model"].cfg.K) if m["blob"]["model"] == "rt" else None,
        "sha256": _report.sha256(m["path"]),
        "train_seed": record.get("seed"),
    }


def paper_block() -> dict[str, Any]:
    """The paper's Table I for the JSON, as printed (``None`` where it prints "-") [mm]."""

    def mm(v: tuple[float, float] | None) -> dict[str, float] | None:
        return None if v is None else {"ade_mm": v[0], "fde_mm": v[1]}

    return {
        "source": PAPER_SOURCE,
        "protocol": "t = 8 (authors' main.py evaluation; mm = units x 1000/15)",
        "table": {m: {c: mm(v) for c, v in cols.items()} for m, cols in PAPER_TABLE.items()},
        "authors_checkpoint_on_reference_run_mm": {
            k: mm(v) for k, v in AUTHORS_CHECKPOINT_MM.items()
        },
    }


def run(args: argparse.Namespace, argv: list[str], t0: float) -> dict[str, Any]:
    """Load, evaluate and assemble the study's JSON document."""
    torch.set_num_threads(args.threads)
    protocols = (
        [MAIN_PROTOCOL] if args.quick else list(dict.fromkeys([MAIN_PROTOCOL, *args.protocols]))
    )
    models = load_models(args)
    sets = {
        name: (getattr(args, attr), *load_set(getattr(args, attr), option, args.quick))
        for name, (option, attr) in DATASETS.items()
    }
    windows = {
        name: {proto: ev.protocol_windows(ts, proto) for proto in protocols}
        for name, (_, ts, _) in sets.items()
    }
    total = sum(len(w) for per in windows.values() for w in per.values()) * sum(
        decodes(m, args.samples) for m in models.values()
    )
    progress = None if args.quiet else Progress(total, desc="accuracy", unit="decodes")
    evals = {
        name: evaluate_windows(per, models, args.samples, args.seed, progress)
        for name, per in windows.items()
    }
    if progress is not None:
        progress.close()
    K = int(models["rt_modes"]["model"].cfg.K)
    seeds = {
        "sampling": args.seed,
        "split": data.SPLIT_SEED,
        "training": {k: (m["blob"].get("record") or {}).get("seed") for k, m in models.items()},
    }
    return {
        "study": "accuracy",
        "units": "mm",
        "protocols": protocols,
        "samples": args.samples,
        "quick": bool(args.quick),
        "paper": paper_block(),
        "rows": build_rows(evals, K, args.samples),
        "datasets": {
            name: _dataset_info(path, ts, which, evals[name])
            for name, (path, ts, which) in sets.items()
        },
        "models": {k: _model_info(m, MODELS[k][0]) for k, m in models.items()},
        "evaluations": evals,
        "seeds": seeds,
        "provenance": _report.provenance("accuracy", argv, time.monotonic() - t0, seeds=seeds),
    }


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


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns 0, or 1 if a row holds a non-finite number. Bad options and
    missing files raise :class:`rtctl.errors.RtctlError` (the CLI prints it in one line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    t0 = time.monotonic()
    result = run(args, argv, t0)
    md = markdown(result)
    j, m = _report.write(args.out, "accuracy", result, md)
    png = figure(result, Path(args.out))
    if not args.quiet:
        sys.stdout.write(
            f"{md}\n\nwrote {j}, {m} and {png} in {result['provenance']['wall_s']} s\n"
        )
    bad = [row["id"] for row in result["rows"] if not _finite(row)]
    if bad:
        sys.stderr.write(f"rtctl study accuracy: non-finite ADE/FDE in rows {bad}\n")
    return 1 if bad else 0


def _finite(row: dict[str, Any]) -> bool:
    return all(
        math.isfinite(v["ade_mm"]) and math.isfinite(v["fde_mm"])
        for per_proto in row["ours"].values()
        for v in per_proto.values()
    )
