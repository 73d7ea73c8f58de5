"""The filter's arithmetic over many recorded trials at once, and its calibration.

:func:`filter_probs` re-runs :class:`rtctl.belief_filter.FilterBelief`'s update (hazard
prediction and motion pooling on pressed ticks, the RT map's pooling where a prediction took
effect on a pressed tick) on every trial of a :class:`Batch` in parallel: the same formulas
(tested equal to the class driven through the controller's steps), on padded arrays, so one
parameter set costs milliseconds. :func:`fit` maximises the mean log score of the true goal
over the ticks of the tuning trials (Nelder-Mead on transformed parameters from the best point
of a small grid).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studies.belief.evidence import Evidence
from studies.belief.settings import LOG_FLOOR

#: Fitted parameters, and their transforms to an unbounded search space.
PARAMS = ("alpha", "beta", "beta_xy", "hazard", "outlier", "repeat")


@dataclass
class Batch:
    """Trials padded to ``(N, T, G)``: ``live`` marks real ticks, ``goal_mask`` real goals."""

    live: np.ndarray
    goal_mask: np.ndarray
    n_goals: np.ndarray
    truth: np.ndarray
    active: np.ndarray
    held: np.ndarray
    effect: np.ndarray
    cos3: np.ndarray
    cosxy: np.ndarray
    maps: dict[str, np.ndarray]


def batch(evs: list[Evidence]) -> Batch:
    """Pad the trials' evidence into one :class:`Batch`."""
    N = len(evs)
    T = max(len(e.truth) for e in evs)
    G = max(e.G for e in evs)
    live = np.zeros((N, T), bool)
    gm = np.zeros((N, G), bool)
    truth = np.zeros((N, T), int)
    active = np.zeros((N, T), bool)
    held = np.zeros((N, T), bool)
    effect = np.zeros((N, T), bool)
    arr = {k: np.zeros((N, T, G)) for k in ("cos3", "cosxy", "grid", "analytic", "learned")}
    for i, e in enumerate(evs):
        n, g = len(e.truth), e.G
        live[i, :n], gm[i, :g] = True, True
        truth[i, :n], active[i, :n], effect[i, :n] = e.truth, e.active, e.effect
        held[i, :n] = e.held
        for k in arr:
            arr[k][i, :n, :g] = getattr(e, k)
    return Batch(
        live, gm, gm.sum(1), truth, active, held, effect, arr["cos3"], arr["cosxy"],
        {"grid": arr["grid"], "analytic": arr["analytic"], "learned": arr["learned"]},
    )  # fmt: skip


def _pool(b: np.ndarray, ll: np.ndarray, gm: np.ndarray) -> np.ndarray:
    w = b * np.exp(ll - np.where(gm, ll, -np.inf).max(axis=1, keepdims=True)) * gm
    s = w.sum(axis=1, keepdims=True)
    return np.where(s > 0, w / np.where(s > 0, s, 1.0), b)


def filter_probs(bt: Batch, p: dict[str, float], map_name: str | None = "grid") -> np.ndarray:
    """The filter's belief after each tick, ``(N, T, G)`` (zero on padded goals and ticks held
    at the last value), for parameters ``p`` (:data:`PARAMS`) and the RT map ``map_name``
    (``None``: motion only)."""
    N, T, G = bt.cos3.shape
    gm = bt.goal_mask
    ng = bt.n_goals[:, None].astype(float)
    multi = (bt.n_goals > 1)[:, None]
    b = gm / ng
    out = np.zeros((N, T, G))
    h, eps, alpha = p["hazard"], p["outlier"], p["alpha"]
    use_map = map_name is not None and alpha > 0
    for t in range(T):
        a = (bt.active[:, t] & bt.live[:, t])[:, None] & multi
        if h > 0:
            bp = np.where(multi, (1 - h) * b + h * (1 - b) / np.maximum(ng - 1, 1) * gm, b)
        else:
            bp = b
        ll = p["beta"] * bt.cos3[:, t] + p["beta_xy"] * bt.cosxy[:, t]
        ll = np.where(bt.held[:, t][:, None], p["repeat"] * ll, ll)
        b = np.where(a, _pool(bp, ll, gm), b)
        if use_map:
            e = a & bt.effect[:, t][:, None]
            if e.any():
                s = bt.maps[str(map_name)][:, t]
                tot = s.sum(axis=1, keepdims=True)
                q = np.where(tot > 0, s / np.where(tot > 0, tot, 1.0), gm / ng)
                ll2 = alpha * np.log((q + eps) / (1 + ng * eps))
                b = np.where(e, _pool(b, ll2, gm), b)
        out[:, t] = b
    return out


def log_score(bt: Batch, probs: np.ndarray, min_goals: int = 2) -> float:
    """Mean ``log max(p_true, LOG_FLOOR)`` over the live ticks of trials with at least
    ``min_goals`` goals."""
    sel = bt.live & (bt.n_goals >= min_goals)[:, None]
    pt = np.take_along_axis(probs, bt.truth[..., None], axis=2)[..., 0]
    return float(np.log(np.maximum(pt[sel], LOG_FLOOR)).mean())


def _to_params(z: np.ndarray, free: list[str], fixed: dict[str, float]) -> dict[str, float]:
    p = dict(fixed)
    for name, v in zip(free, z, strict=True):
        if name == "hazard":
            p[name] = float(0.5 / (1 + np.exp(-v)))  # (0, 0.5)
        elif name == "repeat":
            p[name] = float(1 / (1 + np.exp(-v)))  # (0, 1)
        else:
            p[name] = float(np.exp(v))
    return p


def _from_params(p: dict[str, float], free: list[str]) -> np.ndarray:
    z = []
    for name in free:
        v = p[name]
        if name == "hazard":
            z.append(np.log(v / (0.5 - v)))
        elif name == "repeat":
            z.append(np.log(v / (1 - v)))
        else:
            z.append(np.log(v))
    return np.array(z)


#: The grid the search starts from (its best point).
START_GRID = {
    "alpha": (0.1, 0.3, 1.0),
    "beta": (0.3, 1.0, 3.0),
    "beta_xy": (0.3, 1.0, 3.0),
    "hazard": (0.003, 0.02),
    "outlier": (0.02, 0.1),
    "repeat": (0.2, 0.9),
}


def fit(
    bt: Batch, map_name: str | None, fixed: dict[str, float], max_evals: int = 400
) -> dict[str, object]:
    """Maximise :func:`log_score` of :func:`filter_probs` over the parameters not in
    ``fixed``; returns the parameters, the score and the number of evaluations."""
    import itertools

    from scipy.optimize import minimize

    fixed = dict(fixed)
    if map_name is None:
        fixed.setdefault("alpha", 0.0)
    if fixed.get("alpha", 1.0) == 0.0:
        fixed.setdefault("outlier", 0.05)
    free = [k for k in PARAMS if k not in fixed]
    evals = [0]

    def score(p: dict[str, float]) -> float:
        evals[0] += 1
        return log_score(bt, filter_probs(bt, p, map_name))

    grid = [
        dict(zip(free, v, strict=True)) for v in itertools.product(*(START_GRID[k] for k in free))
    ]
    best = max(grid, key=lambda g: score({**fixed, **g}))
    res = minimize(
        lambda z: -score(_to_params(z, free, fixed)),
        _from_params({**fixed, **best}, free),
        method="Nelder-Mead",
        options={"maxfev": max_evals, "xatol": 1e-3, "fatol": 1e-5},
    )
    p = _to_params(res.x, free, fixed)
    return {
        "params": {k: float(f"{p[k]:.4g}") for k in PARAMS},
        "log_score": round(-float(res.fun), 5),
        "free": free,
        "evaluations": evals[0],
        "start_grid_points": len(grid),
    }
