"""A figure like the paper's Fig. 7 for one HIL round: the grasp-point path seen from above and
from the side, the four blend weights and the goal belief over time, per trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def round_figure(traces: list[dict], cubes: np.ndarray, rate_hz: float, mode: str, out) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(traces)
    fig, ax = plt.subplots(3, n, figsize=(3.6 * n, 8.4), squeeze=False)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    for j, tr in enumerate(traces):
        x = tr["x"]
        t = np.arange(len(x)) / rate_hz
        a = ax[0, j]
        a.plot(x[:, 1], x[:, 0], "k-", lw=1.2)
        for i, c in enumerate(cubes):
            a.add_patch(plt.Circle((c[1], c[0]), 0.07, fill=False, ls=":", color=colours[i]))
            a.plot(c[1], c[0], "s", color=colours[i], ms=7 if i == tr["goal"] else 4)
        a.set_aspect("equal")
        a.invert_xaxis()
        a.set_title(f"trial {j + 1}: cube {tr['goal']}")
        a.set_xlabel("y [m]")
        if j == 0:
            a.set_ylabel("x [m]")
        w = tr["weights"]
        a = ax[1, j]
        for k, (name, ls) in enumerate(
            (("w_g", "-"), ("w_g'", "--"), ("w_tr", "-"), ("w_tr'", "--"))
        ):
            a.plot(t, w[:, k], ls, color="tab:purple" if k < 2 else "tab:brown", label=name)
        a.set_ylim(0, 1.3)
        if j == 0:
            a.set_ylabel("weight")
            a.legend(fontsize=7, ncol=2)
        a = ax[2, j]
        p = tr["probs"]
        for i in range(p.shape[1]):
            a.plot(t, p[:, i], color=colours[i], lw=2 if i == tr["goal"] else 1)
        a.set_xlabel("t [s]")
        if j == 0:
            a.set_ylabel("goal belief")
    fig.suptitle(f"hil.run, mode {mode}: path (top), blend weights, goal belief")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
