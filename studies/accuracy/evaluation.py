"""Loading the accuracy study's models and sets, evaluating them with :mod:`export.evaluate`'s
own functions, and assembling the result's JSON."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export import checkpoint
from export import evaluate as ev
from export.windows import Windows
from rtctl import data, splits
from rtctl.data import sha256_file
from rtctl.errors import ConfigError, DataError, RtctlError
from rtctl.progress import Progress
from studies import _report
from studies.accuracy.settings import (
    DATASETS,
    MAIN_PROTOCOL,
    MODELS,
    QUICK_TRAJECTORIES,
    ROWS,
    Row,
    paper_block,
    paper_entry,
)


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


def _dataset_info(path: str, ts: data.TrajectorySet, which: str, ev_set: dict) -> dict[str, Any]:
    p = Path(path)
    ident = p / data.MANIFEST if p.is_dir() else p
    return {
        "path": str(path),
        "subset": which,
        "trajectories": len(ts),
        "windows": {proto: e["windows"] for proto, e in ev_set.items()},
        "sha256": sha256_file(ident),
        "sha256_of": ident.name,
    }


def _model_info(m: dict[str, Any], option: str) -> dict[str, Any]:
    record = m["blob"].get("record") or {}
    return {
        "path": str(m["path"]),
        "option": option,
        "kind": m["blob"]["model"],
        "K": int(m["model"].cfg.K) if m["blob"]["model"] == "rt" else None,
        "sha256": sha256_file(m["path"]),
        "train_seed": record.get("seed"),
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
        "split": splits.SPLIT_SEED,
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
