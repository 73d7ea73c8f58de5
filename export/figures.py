"""Prediction figures like the paper's Fig. 5 (matplotlib, Agg backend, PNG).

For a few evaluation windows: the past path, the true future, the most-likely prediction, a
set of seeded samples and the 2-sigma ellipses of the most-likely component's position
covariance, in the x-y plane (top view) and the x-z plane (side view).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from export.windows import Windows


def _ellipse(mean: np.ndarray, cov: np.ndarray, n_sigma: float = 2.0) -> np.ndarray:
    vals, vecs = np.linalg.eigh(cov)
    t = np.linspace(0, 2 * np.pi, 48)
    circle = np.stack((np.cos(t), np.sin(t)))
    return (mean[:, None] + vecs @ (n_sigma * np.sqrt(np.maximum(vals, 0))[:, None] * circle)).T


@torch.no_grad()
def prediction_figure(
    model: torch.nn.Module,
    w: Windows,
    rows: list[int],
    out: str | Path,
    n_samples: int = 20,
    seed: int = 0,
) -> Path:
    """Draw windows ``rows`` of ``w`` and save a PNG to ``out``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = torch.from_numpy(w.history[rows].astype(np.float32))
    ml = model.predict(h, mode="ml")
    smp = model.predict(
        h, mode="samples", n_samples=n_samples, generator=torch.Generator().manual_seed(seed)
    )
    cfg = model.cfg
    Sv = (ml["L"] @ ml["L"].transpose(-1, -2))[:, 0].double().numpy()  # (B, T, 3, 3) units^2/s^2
    Sp = cfg.dt**2 * np.cumsum(Sv, 1) / cfg.scale**2  # m^2
    fig, axes = plt.subplots(2, len(rows), figsize=(3.2 * len(rows), 6.4), squeeze=False)
    for c, r in enumerate(rows):
        past = w.history[r][~np.isnan(w.history[r, :, 0]), :3]
        fut = w.future[r]
        pm = ml["pos"][c, 0].numpy()
        ps = smp["pos"][c].numpy()
        for ax, (i, j), name in (
            (axes[0, c], (0, 1), "top (x-y)"),
            (axes[1, c], (0, 2), "side (x-z)"),
        ):
            for s in ps:
                ax.plot(s[:, i], s[:, j], color="tab:orange", alpha=0.25, lw=0.8)
            for t in (3, 7, 11):
                e = _ellipse(pm[t, [i, j]], Sp[c, t][np.ix_([i, j], [i, j])])
                ax.plot(e[:, 0], e[:, 1], color="tab:blue", alpha=0.5, lw=0.8)
            ax.plot(past[:, i], past[:, j], "k.-", lw=1.2, label="past")
            ax.plot(fut[:, i], fut[:, j], "g.-", lw=1.2, label="true future")
            ax.plot(pm[:, i], pm[:, j], "b.-", lw=1.2, label="most likely")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"window {r}, {name}", fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0, 0].plot([], [], color="tab:orange", label=f"{n_samples} samples")
    axes[0, 0].plot([], [], color="tab:blue", label="2σ at 0.4/0.8/1.2 s")
    axes[0, 0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
