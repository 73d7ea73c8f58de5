"""Honest evaluation of trained predictors (specs/rt-model.md §4, fixes of §7.4).

Protocols, both deterministic: ``t8`` (every 20-frame chunk, present index 8) and ``t3-7``
(every chunk at each present index 3..7, enumerated, not sampled). Metrics in mm:

* most likely: argmax p(z|x), mean feedback (the paper's ML numbers);
* best-of-K modes: every latent class decoded with mean feedback, best one (with K = 25, what
  the authors' "best-of-20" really computed);
* best-of-20 samples: z ~ p(z|x) and Gaussian feedback noise, seeded;
* NLL: true negative log-likelihood [nats per step] of the future positions under the
  predicted position mixture;
* constant-velocity and zero-velocity baselines on the same windows.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export import baselines, checkpoint
from export.losses import nll_positions
from export.windows import Windows, ade_fde, chunk_windows
from rtctl import data
from rtctl.errors import DataError
from rtctl.progress import Progress, plural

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
        ws = [chunk_windows(ts, present=t) for t in range(3, 8)]
        return Windows(
            *(
                np.concatenate([getattr(w, f) for w in ws])
                for f in ("history", "n_history", "future", "traj")
            )
        )
    raise ValueError(f"protocol {protocol!r}; expected one of {PROTOCOLS}")


def _mm(pair: tuple[float, float]) -> dict[str, float]:
    return {"ade_mm": round(1000 * pair[0], 2), "fde_mm": round(1000 * pair[1], 2)}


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
    out: dict[str, Any] = {"most_likely": _mm(ade_fde(np.concatenate(ml), w.future))}
    if kind != "rt" and residual_cov is not None:
        cov = np.broadcast_to(np.asarray(residual_cov)[None, None], (len(w), 1, 12, 3, 3))
        nll_g = mixture_nll(np.ones((len(w), 1)), np.concatenate(ml)[:, None], cov, w.future)
        out["nll_nats_per_step"] = round(float(nll_g.mean()), 3)
    if kind == "rt":
        out[f"best_of_{model.cfg.K}_modes"] = _mm(ade_fde(np.concatenate(modes), w.future))
        out[f"best_of_{n_samples}_samples"] = _mm(ade_fde(np.concatenate(samples), w.future))
        out["nll_nats_per_step"] = round(float(np.concatenate(nll).mean()), 3)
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
    from rtctl.predictor import Predictor

    p = path if isinstance(path, Predictor) else Predictor(path)
    rng = np.random.default_rng(seed)
    ml, modes, samples, nll = [], [], [], []
    for s in range(0, len(w), batch):
        step = _passes(len(w.history[s : s + batch]), RT_PASSES - 1, on_progress)
        enc = p.encode_states(w.history[s : s + batch])
        bp = p.decode(enc)
        ml.append(bp.most_likely.astype(np.float64))
        modes.append(bp.modes.astype(np.float64))
        step()
        samples.append(p.sample(enc, n_samples, rng))
        step()
        nll.append(mixture_nll(bp.mode_probs, bp.modes, bp.position_covs, w.future[s : s + batch]))
        step()
    return {
        "most_likely": _mm(ade_fde(np.concatenate(ml), w.future)),
        f"best_of_{p.K}_modes": _mm(ade_fde(np.concatenate(modes), w.future)),
        f"best_of_{n_samples}_samples": _mm(ade_fde(np.concatenate(samples), w.future)),
        "nll_nats_per_step": round(float(np.concatenate(nll).mean()), 3),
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
    return {
        "constant_velocity": _mm(ade_fde(baselines.constant_velocity(w), w.future)),
        "zero_velocity": _mm(ade_fde(baselines.zero_velocity(w), w.future)),
    }


def evaluation_set(path: str | Path) -> tuple[data.TrajectorySet, str]:
    """The test split of a dataset directory, or every trajectory of a single ``.npz``.

    Raises:
        DataError: too few trajectories to evaluate on (3 for a directory's split, else 1).
    """
    ts = data.load(path)
    if Path(path).is_dir():
        data.require(ts, path, 3, "evaluation (on its test split)")
        return ts.subset(data.split_indices(len(ts))["test"]), "test split"
    return data.require(ts, path, 1, "evaluation"), "all trajectories"


def load_models(model_paths: list[str | Path]) -> list[tuple[str, Any, dict[str, Any]]]:
    """``(name, model, blob)`` of each ``.pt`` checkpoint or ``.onnx`` graph (a
    :class:`rtctl.Predictor`, blob ``{"model": "rt-onnx"}``); every file is checked first."""
    from rtctl.predictor import Predictor

    return [
        (str(p), Predictor(p), {"model": "rt-onnx"})
        if str(p).endswith(".onnx")
        else (str(p), *checkpoint.load(p))
        for p in model_paths
    ]


def evaluate(
    model_paths: list[str | Path],
    data_path: str | Path,
    n_samples: int = 20,
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate checkpoints and the baselines on both protocols (with a progress bar on
    stderr if ``progress``). The model files are checked before the data is read."""
    models = load_models(model_paths)
    ts, which = evaluation_set(data_path)
    windows = {proto: protocol_windows(ts, proto) for proto in PROTOCOLS}
    if not len(windows["t8"]):
        raise DataError(
            data_path,
            f"no trajectory of its {which} is long enough for one 20-frame window "
            "(2 s at 10 Hz); evaluation needs at least one",
        )
    result: dict[str, Any] = {
        "data": str(data_path),
        "subset": which,
        "trajectories": len(ts),
        "protocols": {},
    }
    total = len(models) * sum(len(w) for w in windows.values())
    bar = Progress(total, desc="evaluate", unit="window") if progress else None
    tick = bar.update if bar else None
    for proto, w in windows.items():
        entry: dict[str, Any] = {"windows": len(w), "baselines": baseline_metrics(w), "models": {}}
        for name, model, blob in models:
            metrics = (
                onnx_metrics(model, w, n_samples, seed, on_progress=tick)
                if blob["model"] == "rt-onnx"
                else predictor_metrics(
                    model,
                    blob["model"],
                    w,
                    n_samples,
                    seed,
                    residual_cov=blob.get("residual_cov"),
                    on_progress=tick,
                )
            )
            entry["models"][name] = {"kind": blob["model"], **metrics}
        result["protocols"][proto] = entry
    if bar:
        bar.close()
    return result


def markdown(result: dict[str, Any]) -> str:
    """A table per protocol: rows = predictors and modes, ADE/FDE [mm]."""
    lines = [
        f"Evaluation on {result['data']} "
        f"({result['subset']}, {plural(result['trajectories'], 'trajectory', 'trajectories')})",
        "",
    ]
    for proto, e in result["protocols"].items():
        lines += [
            f"### protocol {proto} ({plural(e['windows'], 'window')})",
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
    return "\n".join(lines)
