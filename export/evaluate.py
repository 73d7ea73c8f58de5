"""Honest evaluation of trained predictors (docs/sources.md#metrics, fixes of §7.4).

Protocols, both deterministic: ``t8`` (every 20-frame chunk, present index 8) and ``t3-7``
(every chunk at each present index 3..7, enumerated, not sampled). Metrics in mm:

* most likely: argmax p(z|x), mean feedback (the paper's ML numbers);
* best-of-K modes: every latent class decoded with mean feedback, best one (with K = 25, what
  the authors' "best-of-20" really computed);
* best-of-20 samples: z ~ p(z|x) and Gaussian feedback noise, seeded;
* NLL: true negative log-likelihood [nats per step] of the future positions under the
  predicted position mixture;
* constant-velocity and zero-velocity baselines on the same windows.

On operator data (``rtctl generate --source operators``) the same metrics are also given on
the windows whose recorded input is constant over the whole horizon
(:func:`export.windows.constant_input`), with each predictor's ratio to constant velocity,
and per operator style (``constant_input``, ``ratio_to_constant_velocity``, ``by_style``).
Every metric is a mean of per-window errors, so a subset's numbers come from the same pass.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export import baselines, checkpoint
from export.losses import nll_positions
from export.windows import (
    FRAME_DIM,
    Windows,
    chunk_windows,
    concat_windows,
    constant_input,
    window_goals,
)
from rtctl import data, datastats, splits, vocab
from rtctl.errors import DataError
from rtctl.models import is_graph
from rtctl.progress import Progress

PROTOCOLS = ("t8", "t3-7")
#: Passes over each batch of windows an RT model makes (most likely, modes, samples, NLL).
RT_PASSES = 4
#: Called with a number of windows just evaluated (a progress bar's ``update``).
OnProgress = Callable[[int], None]


def _passes(n: int, passes: int, on_progress: OnProgress | None) -> Callable[[], None]:
    """A function to call after each of ``passes`` passes over ``n`` windows: together the
    calls report the ``n`` windows to ``on_progress`` in nearly equal whole parts."""
    done = 0

    def step() -> None:
        nonlocal done
        if on_progress is not None:
            on_progress(n * (done + 1) // passes - n * done // passes)
        done += 1

    return step


def protocol_windows(ts: data.TrajectorySet, protocol: str) -> Windows:
    """Windows of ``protocol`` over every trajectory of ``ts``."""
    if protocol == "t8":
        return chunk_windows(ts, present=8)
    if protocol == "t3-7":
        return concat_windows([chunk_windows(ts, present=t) for t in range(3, 8)])
    raise ValueError(f"protocol {protocol!r}; expected one of {PROTOCOLS}")


def _mm(pair: tuple[float, float]) -> dict[str, float]:
    return {"ade_mm": round(1000 * pair[0], 2), "fde_mm": round(1000 * pair[1], 2)}


def window_errors(pred: np.ndarray, future: np.ndarray) -> np.ndarray:
    """``(B, 2)`` ADE and FDE [m] per window of :func:`~export.windows.ade_fde`'s predictions
    (best of S minimised separately for each); their column means are ``ade_fde``."""
    err = np.linalg.norm(pred - (future[:, None] if pred.ndim == 4 else future), axis=-1)
    if pred.ndim == 4:
        return np.stack((err.mean(-1).min(-1), err[..., -1].min(-1)), -1)
    return np.stack((err.mean(-1), err[:, -1]), -1)


def summarise(errors: dict[str, np.ndarray], idx: np.ndarray | None = None) -> dict[str, Any]:
    """Metrics from per-window errors (:func:`window_errors`, ``"nll_nats_per_step"``: per
    window NLL) over the windows ``idx`` (all by default), as the evaluation reports them."""
    out: dict[str, Any] = {}
    for key, e in errors.items():
        e = e if idx is None else e[idx]
        if key == "nll_nats_per_step":
            out[key] = round(float(e.mean()), 3)
        else:
            ade, fde = np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1])
            out[key] = _mm((float(ade.mean()), float(fde.mean())))
    return out


@torch.no_grad()
def predictor_metrics(
    model: torch.nn.Module,
    kind: str,
    w: Windows,
    n_samples: int = 20,
    seed: int = 0,
    batch: int = 2048,
    residual_cov: Any = None,
    on_progress: OnProgress | None = None,
) -> dict[str, Any]:
    """ADE/FDE (and for RT the multi-modal metrics and NLL) of a model on windows ``w``.

    Deterministic predictors get an NLL too when their checkpoint holds the per-step Gaussian
    of their training residuals (``residual_cov``). ``on_progress`` hears of the windows done."""
    return summarise(
        predictor_errors(model, kind, w, n_samples, seed, batch, residual_cov, on_progress)
    )


@torch.no_grad()
def predictor_errors(
    model: torch.nn.Module,
    kind: str,
    w: Windows,
    n_samples: int = 20,
    seed: int = 0,
    batch: int = 2048,
    residual_cov: Any = None,
    on_progress: OnProgress | None = None,
) -> dict[str, np.ndarray]:
    """:func:`predictor_metrics`' per-window errors (:func:`summarise` turns them into it)."""
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    ml, modes, samples, nll = [], [], [], []
    for s in range(0, len(w), batch):
        h = torch.from_numpy(w.history[s : s + batch].astype(np.float32))
        if kind == "rt":
            step = _passes(len(h), RT_PASSES, on_progress)
            ml.append(model.predict(h, mode="ml")["pos"][:, 0].double().numpy())
            step()
            modes.append(model.predict(h, mode="modes")["pos"].double().numpy())
            step()
            samples.append(
                model.predict(h, mode="samples", n_samples=n_samples, generator=gen)["pos"]
                .double()
                .numpy()
            )
            step()
            f = torch.from_numpy(w.future[s : s + batch].astype(np.float32))
            nll.append(nll_positions(model, h, f).double().numpy())
            step()
        else:
            ml.append(model(h)[1].double().numpy())
            _passes(len(h), 1, on_progress)()
    out = {"most_likely": window_errors(np.concatenate(ml), w.future)}
    if kind != "rt" and residual_cov is not None:
        cov = np.broadcast_to(np.asarray(residual_cov)[None, None], (len(w), 1, 12, 3, 3))
        nll_g = mixture_nll(np.ones((len(w), 1)), np.concatenate(ml)[:, None], cov, w.future)
        out["nll_nats_per_step"] = nll_g
    if kind == "rt":
        out[f"best_of_{model.cfg.K}_modes"] = window_errors(np.concatenate(modes), w.future)
        out[f"best_of_{n_samples}_samples"] = window_errors(np.concatenate(samples), w.future)
        out["nll_nats_per_step"] = np.concatenate(nll)
    return out


def onnx_metrics(
    path: Any,
    w: Windows,
    n_samples: int = 20,
    seed: int = 0,
    batch: int = 2048,
    on_progress: OnProgress | None = None,
) -> dict[str, Any]:
    """The RT metrics of an exported ``.onnx`` model (a path, or a :class:`rtctl.Predictor`
    already made of one), run by :class:`rtctl.Predictor` (the deploy path, no torch). Most
    likely, modes and NLL match the checkpoint's to rounding; the samples are drawn by numpy,
    so best-of-N agrees only statistically."""
    return summarise(onnx_errors(path, w, n_samples, seed, batch, on_progress))


def onnx_errors(
    path: Any,
    w: Windows,
    n_samples: int = 20,
    seed: int = 0,
    batch: int = 2048,
    on_progress: OnProgress | None = None,
) -> dict[str, np.ndarray]:
    """:func:`onnx_metrics`' per-window errors."""
    from rtctl.predictor import Predictor

    p = path if isinstance(path, Predictor) else Predictor(path)
    rng = np.random.default_rng(seed)
    ml, modes, samples, nll = [], [], [], []
    for s in range(0, len(w), batch):
        step = _passes(len(w.history[s : s + batch]), RT_PASSES - 1, on_progress)
        h = w.history[s : s + batch]
        enc = p.encode_states(h, window_goals(h) if h.shape[-1] == FRAME_DIM else None)
        bp = p.decode(enc)
        ml.append(bp.most_likely.astype(np.float64))
        modes.append(bp.modes.astype(np.float64))
        step()
        samples.append(p.sample(enc, n_samples, rng))
        step()
        nll.append(mixture_nll(bp.mode_probs, bp.modes, bp.position_covs, w.future[s : s + batch]))
        step()
    return {
        "most_likely": window_errors(np.concatenate(ml), w.future),
        f"best_of_{p.K}_modes": window_errors(np.concatenate(modes), w.future),
        f"best_of_{n_samples}_samples": window_errors(np.concatenate(samples), w.future),
        "nll_nats_per_step": np.concatenate(nll),
    }


def mixture_nll(probs, means, covs, future) -> np.ndarray:
    """``-mean_t log sum_k p_k N(y_t; mu_kt, Sigma_kt)`` per window ``(B,)`` [nats/step];
    ``probs (B, K)``, ``means (B, K, T, 3)`` [m], ``covs (B, K, T, 3, 3)`` [m^2],
    ``future (B, T, 3)`` [m]."""
    L = np.linalg.cholesky(covs.astype(np.float64))
    d = (future[:, None] - means).astype(np.float64)[..., None]
    u = np.linalg.solve(L, d)[..., 0]
    logdet = np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)
    lp = -0.5 * (u**2).sum(-1) - logdet - 1.5 * np.log(2 * np.pi)
    a = np.log(probs.astype(np.float64) + 1e-30)[:, :, None] + lp
    m = a.max(1, keepdims=True)
    mix = (m + np.log(np.exp(a - m).sum(1, keepdims=True)))[:, 0]
    return -mix.mean(-1)


def baseline_metrics(w: Windows) -> dict[str, Any]:
    """The non-learned floors on the same windows."""
    return summarise(baseline_errors(w))


def baseline_errors(w: Windows) -> dict[str, np.ndarray]:
    """:func:`baseline_metrics`' per-window errors."""
    return {
        "constant_velocity": window_errors(baselines.constant_velocity(w), w.future),
        "zero_velocity": window_errors(baselines.zero_velocity(w), w.future),
    }


#: ``--split`` name -> the key of :func:`rtctl.splits.split` it takes.
SPLIT_KEYS = {"test": "test", "test_seen": "test_seen", "heldout": "test_heldout", "val": "val"}


def evaluation_set(path: str | Path, split: str | None = None) -> tuple[data.TrajectorySet, str]:
    """The trajectories to evaluate on and how they were chosen: ``split`` of the set's fixed
    split (:func:`rtctl.splits.split`; ``"heldout"`` is operator data's held-out styles and
    family; ``"all"``: every trajectory). By default operator data's held-out part, a
    directory's test split, or every trajectory of a single MMC ``.npz``.

    Raises:
        DataError: too few trajectories to split (3) or evaluate on (1), or a split the set
            does not have (``test_seen``, ``heldout``: operator data only).
    """
    ts = data.load(path)
    operators = "style" in ts.extras
    if split == "all" or (split is None and not operators and not Path(path).is_dir()):
        return data.require(ts, path, 1, "evaluation"), "all trajectories"
    split = split or ("heldout" if operators else "test")
    data.require(ts, path, 3, f"evaluation (on its {split} split)")
    parts = splits.split(ts)
    if SPLIT_KEYS[split] not in parts:
        raise DataError(path, f"has no {split!r} split (MMC data: test or val); try --split test")
    which = f"{split} split" + (" (held-out styles and family)" if split == "heldout" else "")
    return ts.subset(parts[SPLIT_KEYS[split]]), which


def _section(errors: dict[str, dict], base: dict, kinds: dict, idx: np.ndarray | None) -> dict:
    """Windows, baselines and models over the windows ``idx``, and each model's most-likely
    ADE/FDE as a ratio to constant velocity's (``ratio_to_constant_velocity``)."""
    n = len(base["constant_velocity"]) if idx is None else len(idx)
    if n == 0:
        return {"windows": 0}
    b = summarise(base, idx)
    models = {name: {"kind": kinds[name], **summarise(e, idx)} for name, e in errors.items()}
    cv = b["constant_velocity"]
    ratio = {
        name: {
            k: round(m["most_likely"][f"{k}_mm"] / cv[f"{k}_mm"], 3) if cv[f"{k}_mm"] else None
            for k in ("ade", "fde")
        }
        for name, m in models.items()
    }
    return {"windows": n, "baselines": b, "models": models, "ratio_to_constant_velocity": ratio}


def operator_sections(
    ts: data.TrajectorySet, w: Windows, errors: dict[str, dict], base: dict, kinds: dict
) -> dict[str, Any]:
    """Operator data's extra keys of a protocol: ``constant_input`` (the windows whose input
    is constant over the horizon), ``ratio_to_constant_velocity`` (all windows) and
    ``by_style`` (each style's windows, with its constant-input ones)."""
    const = constant_input(ts, w)
    out: dict[str, Any] = {
        "ratio_to_constant_velocity": _section(errors, base, kinds, None)[
            "ratio_to_constant_velocity"
        ],
        "constant_input": _section(errors, base, kinds, np.flatnonzero(const)),
        "by_style": {},
    }
    style = ts.extras["style"][w.traj]
    for code in np.unique(style):
        name = vocab.OPERATOR_STYLES[code] if 0 <= code < len(vocab.OPERATOR_STYLES) else str(code)
        entry = _section(errors, base, kinds, np.flatnonzero(style == code))
        entry["constant_input"] = _section(
            errors, base, kinds, np.flatnonzero(const & (style == code))
        )
        out["by_style"][name] = entry
    return out


def load_models(model_paths: list[str | Path]) -> list[tuple[str, Any, dict[str, Any]]]:
    """``(name, model, blob)`` of each ``.pt`` checkpoint or ``.onnx`` graph (a
    :class:`rtctl.Predictor`, blob ``{"model": "rt-onnx"}``; a shipped model's name is its
    graph, :mod:`rtctl.models`); every file is checked first."""
    from rtctl.predictor import Predictor

    return [
        (str(p), Predictor(p), {"model": "rt-onnx"})
        if is_graph(p)
        else (str(p), *checkpoint.load(p))
        for p in model_paths
    ]


def _errors(models, w: Windows, n_samples: int, seed: int, tick) -> dict[str, dict]:
    """Per-window errors of every model on ``w``."""
    return {
        name: onnx_errors(model, w, n_samples, seed, on_progress=tick)
        if blob["model"] == "rt-onnx"
        else predictor_errors(
            model,
            blob["model"],
            w,
            n_samples,
            seed,
            residual_cov=blob.get("residual_cov"),
            on_progress=tick,
        )
        for name, model, blob in models
    }


def evaluation_sets(
    paths: list[str | Path], split: str | None = None
) -> tuple[data.TrajectorySet, str]:
    """:func:`evaluation_set` of each of ``paths``, joined (each set split by its own fixed
    split first); one path: that set as it is. Sets of other rates are refused."""
    parts = [evaluation_set(p, split) for p in paths]
    if len(parts) == 1:
        return parts[0]
    rates = {str(p): ts.frequency_hz for p, (ts, _) in zip(paths, parts, strict=True)}
    if len(set(rates.values())) > 1:
        raise DataError(" + ".join(rates), f"are recorded at different rates {rates}")
    which = "; ".join(f"{p}: {w}" for p, (_, w) in zip(paths, parts, strict=True))
    return data.concatenate([ts for ts, _ in parts]), which


def evaluate(
    model_paths: list[str | Path],
    data_path: str | Path | list[str | Path],
    n_samples: int = 20,
    seed: int = 0,
    progress: bool = False,
    split: str | None = None,
) -> dict[str, Any]:
    """Evaluate checkpoints and the baselines on both protocols (with a progress bar on
    stderr if ``progress``) on ``split`` of the set (:func:`evaluation_set`), or of each of
    several sets, joined (:func:`evaluation_sets`). The model files are checked before the
    data is read."""
    models = load_models(model_paths)
    paths = [data_path] if isinstance(data_path, str | Path) else list(data_path)
    ts, which = evaluation_sets(paths, split)
    data_path = " + ".join(str(p) for p in paths)
    windows = {proto: protocol_windows(ts, proto) for proto in PROTOCOLS}
    if not len(windows["t8"]):
        raise DataError(
            data_path,
            f"no trajectory of its {which} is long enough for one 20-frame window "
            "(2 s at 10 Hz); evaluation needs at least one",
        )
    operators = "style" in ts.extras and "user" in ts.extras
    result: dict[str, Any] = {
        "data": str(data_path),
        "subset": which,
        "trajectories": len(ts),
        "protocols": {},
    }
    if operators:
        result["operator_styles"] = datastats.operator_statistics(ts).get("style", {})
    total = len(models) * sum(len(w) for w in windows.values())
    bar = Progress(total, desc="evaluate", unit="window") if progress else None
    tick = bar.update if bar else None
    kinds = {name: blob["model"] for name, _, blob in models}
    for proto, w in windows.items():
        errors = _errors(models, w, n_samples, seed, tick)
        base = baseline_errors(w)
        entry: dict[str, Any] = {
            "windows": len(w),
            "baselines": summarise(base),
            "models": {n: {"kind": kinds[n], **summarise(e)} for n, e in errors.items()},
        }
        if operators:
            entry |= operator_sections(ts, w, errors, base, kinds)
        result["protocols"][proto] = entry
    if bar:
        bar.close()
    return result
