"""Prediction figures like the paper's Fig. 5 (matplotlib, Agg backend, PNG).

For a few evaluation windows, one column each: the past path, the true future, the RT model's
most-likely prediction, a set of its seeded samples, the 2-sigma ellipses of the most-likely
component's position covariance at 0.4 / 0.8 / 1.2 s and the constant-velocity baseline, in
the x-y plane (top view) and the x-z plane (side view), positions in mm; a third row gives each
method's position error against the prediction horizon [s]. The title names the model file and
the data set when the caller passes them (``rtctl evaluate --figure``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from export import baselines
from export.windows import Windows

MM = 1000.0  # mm per m
#: (label, colour, line style) of each method drawn, by key
METHODS = {
    "past": ("past (history, 10 Hz)", "k", ".-"),
    "future": ("true future", "g", ".-"),
    "ml": ("RT most likely", "b", ".-"),
    "samples": ("RT samples", "tab:orange", "-"),
    "sigma": ("RT most likely: 2σ at 0.4 / 0.8 / 1.2 s", "tab:blue", "-"),
    "cv": ("constant velocity (baseline)", "tab:red", "--"),
}


def _ellipse(mean: np.ndarray, cov: np.ndarray, n_sigma: float = 2.0) -> np.ndarray:
    vals, vecs = np.linalg.eigh(cov)
    t = np.linspace(0, 2 * np.pi, 48)
    circle = np.stack((np.cos(t), np.sin(t)))
    return (mean[:, None] + vecs @ (n_sigma * np.sqrt(np.maximum(vals, 0))[:, None] * circle)).T


def figure_title(
    model: torch.nn.Module, model_name: str | None, data_name: str | None, n_windows: int
) -> str:
    """The figure's title: the model file (or, unnamed, its kind) and its K, the data set."""
    cfg = model.cfg
    what = f"K = {cfg.K}" + (", absolute positions" if cfg.absolute_position else "")
    model_text = f"model {model_name}" if model_name else "RT model (file not given)"
    data_text = f"data {data_name}" if data_name else "data set not given"
    return (
        f"{model_text} (RT, {what}); {data_text}\n"
        f"{n_windows} evaluation windows (t = 8: 0.8 s history, 1.2 s future)"
    )


@torch.no_grad()
def draw_prediction_figure(
    model: torch.nn.Module,
    w: Windows,
    rows: list[int],
    n_samples: int = 20,
    seed: int = 0,
    model_name: str | None = None,
    data_name: str | None = None,
):
    """The figure (module docstring) of windows ``rows`` of ``w``, a matplotlib ``Figure``
    (Agg), not closed. ``model_name`` / ``data_name``: what the title calls them (e.g. the
    model file and the ``--data`` path)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = torch.from_numpy(w.history[rows].astype(np.float32))
    ml = model.predict(h, mode="ml")
    smp = model.predict(
        h, mode="samples", n_samples=n_samples, generator=torch.Generator().manual_seed(seed)
    )
    cv = baselines.constant_velocity(w.take(np.asarray(rows)))  # (B, 12, 3) [m]
    cfg = model.cfg
    Sv = (ml["L"] @ ml["L"].transpose(-1, -2))[:, 0].double().numpy()  # (B, T, 3, 3) units^2/s^2
    Sp = cfg.dt**2 * np.cumsum(Sv, 1) / cfg.scale**2  # m^2
    horizon_s = cfg.dt * np.arange(1, w.future.shape[1] + 1)
    fig, axes = plt.subplots(3, len(rows), figsize=(3.4 * len(rows), 9.6), squeeze=False)
    samples_label = f"{METHODS['samples'][0]} ({n_samples}, seed {seed})"
    for c, r in enumerate(rows):
        past = MM * w.history[r][~np.isnan(w.history[r, :, 0]), :3]
        fut = MM * w.future[r]
        pm = MM * ml["pos"][c, 0].numpy()
        ps = MM * smp["pos"][c].numpy()
        pc = MM * cv[c]
        for ax, (i, j), name in (
            (axes[0, c], (0, 1), "top view (x-y)"),
            (axes[1, c], (0, 2), "side view (x-z)"),
        ):
            for k, s in enumerate(ps):
                ax.plot(
                    s[:, i],
                    s[:, j],
                    color=METHODS["samples"][1],
                    alpha=0.25,
                    lw=0.8,
                    label=samples_label if k == 0 else None,
                )
            for k, t in enumerate((3, 7, 11)):
                if t >= len(pm):
                    continue
                e = MM * _ellipse(pm[t, [i, j]] / MM, Sp[c, t][np.ix_([i, j], [i, j])])
                ax.plot(
                    e[:, 0],
                    e[:, 1],
                    color=METHODS["sigma"][1],
                    alpha=0.5,
                    lw=0.8,
                    label=METHODS["sigma"][0] if k == 0 else None,
                )
            for key, xy in (("past", past), ("future", fut), ("ml", pm), ("cv", pc)):
                label, colour, ls = METHODS[key]
                ax.plot(xy[:, i], xy[:, j], ls, color=colour, lw=1.2, ms=3, label=label)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"window {r}, {name}", fontsize=8)
            ax.set_xlabel("x [mm]", fontsize=8)
            ax.set_ylabel(("y [mm]", "z [mm]")[j - 1], fontsize=8)
            ax.tick_params(labelsize=7)
        ax = axes[2, c]
        err_ml = np.linalg.norm(pm - fut, axis=-1)
        err_s = np.linalg.norm(ps - fut[None], axis=-1)  # (S, T)
        err_best = err_s[int(np.argmin(err_s.mean(1)))]  # the sample of least ADE
        err_cv = np.linalg.norm(pc - fut, axis=-1)
        ax.plot(horizon_s, err_ml, ".-", color=METHODS["ml"][1], label=METHODS["ml"][0])
        ax.plot(
            horizon_s,
            err_best,
            "-",
            color=METHODS["samples"][1],
            label=f"RT best of {n_samples} samples (least ADE)",
        )
        ax.plot(horizon_s, err_cv, "--", color=METHODS["cv"][1], label=METHODS["cv"][0])
        ax.set_title(f"window {r}, distance to the true future", fontsize=8)
        ax.set_xlabel("prediction horizon [s]", fontsize=8)
        ax.set_ylabel("position error [mm]", fontsize=8)
        ax.set_ylim(bottom=0)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=6, loc="best")
    axes[2, 0].legend(fontsize=6, loc="upper left")
    fig.suptitle(figure_title(model, model_name, data_name, len(rows)), fontsize=9)
    fig.tight_layout()
    return fig


def prediction_figure(
    model: torch.nn.Module,
    w: Windows,
    rows: list[int],
    out: str | Path,
    n_samples: int = 20,
    seed: int = 0,
    model_name: str | None = None,
    data_name: str | None = None,
) -> Path:
    """Draw windows ``rows`` of ``w`` (:func:`draw_prediction_figure`) and save a PNG to
    ``out``; returns the path."""
    import matplotlib.pyplot as plt

    fig = draw_prediction_figure(model, w, rows, n_samples, seed, model_name, data_name)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
