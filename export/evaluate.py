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

from pathlib import Path
from typing import Any

import numpy as np
import torch

from export import baselines, checkpoint
from export.losses import nll_positions
from export.windows import Windows, ade_fde, chunk_windows
from rtctl import data

PROTOCOLS = ("t8", "t3-7")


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
) -> dict[str, Any]:
    """ADE/FDE (and for RT the multi-modal metrics and NLL) of a model on windows ``w``.

    Deterministic predictors get an NLL too when their checkpoint holds the per-step Gaussian
    of their training residuals (``residual_cov``)."""
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    ml, modes, samples, nll = [], [], [], []
    for s in range(0, len(w), batch):
        h = torch.from_numpy(w.history[s : s + batch].astype(np.float32))
        if kind == "rt":
            ml.append(model.predict(h, mode="ml")["pos"][:, 0].double().numpy())
            modes.append(model.predict(h, mode="modes")["pos"].double().numpy())
            samples.append(
                model.predict(h, mode="samples", n_samples=n_samples, generator=gen)["pos"]
                .double()
                .numpy()
            )
            f = torch.from_numpy(w.future[s : s + batch].astype(np.float32))
            nll.append(nll_positions(model, h, f).double().numpy())
        else:
            ml.append(model(h)[1].double().numpy())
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
    path: str | Path, w: Windows, n_samples: int = 20, seed: int = 0, batch: int = 2048
) -> dict[str, Any]:
    """The RT metrics of an exported ``.onnx`` model, run by :class:`rtctl.Predictor` (the
    deploy path, no torch). Most likely, modes and NLL match the checkpoint's to rounding; the
    samples are drawn by numpy, so best-of-N agrees only statistically."""
    from rtctl.predictor import Predictor

    p = Predictor(path)
    rng = np.random.default_rng(seed)
    ml, modes, samples, nll = [], [], [], []
    for s in range(0, len(w), batch):
        enc = p.encode_states(w.history[s : s + batch])
        bp = p.decode(enc)
        ml.append(bp.most_likely.astype(np.float64))
        modes.append(bp.modes.astype(np.float64))
        samples.append(p.sample(enc, n_samples, rng))
        nll.append(mixture_nll(bp.mode_probs, bp.modes, bp.position_covs, w.future[s : s + batch]))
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
    """The test split of a dataset directory, or every trajectory of a single ``.npz``."""
    ts = data.load(path)
    if Path(path).is_dir():
        return ts.subset(data.split_indices(len(ts))["test"]), "test split"
    return ts, "all trajectories"


def evaluate(
    model_paths: list[str | Path], data_path: str | Path, n_samples: int = 20, seed: int = 0
) -> dict[str, Any]:
    """Evaluate checkpoints and the baselines on both protocols."""
    ts, which = evaluation_set(data_path)
    result: dict[str, Any] = {
        "data": str(data_path),
        "subset": which,
        "trajectories": len(ts),
        "protocols": {},
    }
    models = [
        (str(p), None, {"model": "rt-onnx"})
        if str(p).endswith(".onnx")
        else (str(p), *checkpoint.load(p))
        for p in model_paths
    ]
    for proto in PROTOCOLS:
        w = protocol_windows(ts, proto)
        entry: dict[str, Any] = {"windows": len(w), "baselines": baseline_metrics(w), "models": {}}
        for name, model, blob in models:
            metrics = (
                onnx_metrics(name, w, n_samples, seed)
                if model is None
                else predictor_metrics(
                    model, blob["model"], w, n_samples, seed, residual_cov=blob.get("residual_cov")
                )
            )
            entry["models"][name] = {"kind": blob["model"], **metrics}
        result["protocols"][proto] = entry
    return result


def markdown(result: dict[str, Any]) -> str:
    """A table per protocol: rows = predictors and modes, ADE/FDE [mm]."""
    lines = [
        f"Evaluation on {result['data']} "
        f"({result['subset']}, {result['trajectories']} trajectories)",
        "",
    ]
    for proto, e in result["protocols"].items():
        lines += [
            f"### protocol {proto} ({e['windows']} windows)",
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
