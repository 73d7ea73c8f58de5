"""The scoring of a replayed belief: confidently wrong and argmax accuracy early in a trial, the
log score of the true goal per part of the trial, and reliability (p_max vs accuracy)."""

from __future__ import annotations

from typing import Any

import numpy as np

from studies.belief.settings import (
    CONFIDENT,
    EARLY_FRACTION,
    LOG_FLOOR,
    PARTS,
    RELIABILITY_BINS,
    TIE_RTOL,
)


def normalised(p: np.ndarray) -> np.ndarray:
    """``(T, G)`` rows normalised to sum 1 (uniform where a row sums to 0 or is not finite):
    RT's grid map is an unnormalised table-plane mass, so it is scored by its normalised
    scores."""
    s = p.sum(axis=1, keepdims=True)
    ok = np.isfinite(s) & (s > 0)
    return np.where(ok, p / np.where(ok, s, 1.0), 1.0 / p.shape[1])


def tick_table(p: np.ndarray, truth: np.ndarray) -> dict[str, np.ndarray]:
    """Per tick of one trial (``p (T, G)`` normalised, ``truth (T,)``): ``early`` (in the first
    ``EARLY_FRACTION``), ``part`` (0..PARTS-1), ``correct`` (strict argmax; a tie is wrong),
    ``confident_wrong`` (some wrong goal has p >= CONFIDENT), ``log`` (log p_true, floored),
    ``pmax``."""
    T = len(truth)
    t = np.arange(T)
    idx = np.arange(T)
    top = p.max(axis=1)
    near = p >= (top * (1 - TIE_RTOL))[:, None]
    correct = near[idx, truth] & (near.sum(axis=1) == 1)
    wrong = p.copy()
    wrong[idx, truth] = -np.inf
    return {
        "early": t < EARLY_FRACTION * T,
        "part": np.minimum((PARTS * t) // T, PARTS - 1),
        "correct": correct,
        "confident_wrong": wrong.max(axis=1) >= CONFIDENT,
        "log": np.log(np.maximum(p[idx, truth], LOG_FLOOR)),
        "pmax": top,
    }


def pooled(tables: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}


def summary(tables: list[dict[str, np.ndarray]]) -> dict[str, Any]:
    """Tick-pooled figures of a set of trials' tick tables."""
    a = pooled(tables)
    e = a["early"]
    parts = [float(a["log"][a["part"] == k].mean()) for k in range(PARTS)]
    return {
        "trials": len(tables),
        "ticks": int(len(e)),
        "early_ticks": int(e.sum()),
        "confidently_wrong_early": round(float(a["confident_wrong"][e].mean()), 4),
        "accuracy_early": round(float(a["correct"][e].mean()), 4),
        "accuracy": round(float(a["correct"].mean()), 4),
        "log_score_parts": [round(v, 4) for v in parts],
        "log_score": round(float(a["log"].mean()), 4),
        "reliability": reliability(a["pmax"], a["correct"]),
    }


def reliability(pmax: np.ndarray, correct: np.ndarray) -> dict[str, Any]:
    """Bins of p_max over [0, 1]: mean p_max, accuracy and count per bin, and the expected
    calibration error (count-weighted |accuracy - mean p_max|)."""
    edges = np.linspace(0, 1, RELIABILITY_BINS + 1)
    k = np.clip(np.digitize(pmax, edges[1:-1]), 0, RELIABILITY_BINS - 1)
    conf, acc, n = [], [], []
    ece = 0.0
    for i in range(RELIABILITY_BINS):
        m = k == i
        n.append(int(m.sum()))
        conf.append(round(float(pmax[m].mean()), 4) if m.any() else None)
        acc.append(round(float(correct[m].mean()), 4) if m.any() else None)
        if m.any():
            ece += m.sum() * abs(float(correct[m].mean()) - float(pmax[m].mean()))
    return {
        "edges": [round(float(x), 2) for x in edges],
        "mean_pmax": conf,
        "accuracy": acc,
        "count": n,
        "ece": round(ece / max(len(pmax), 1), 4),
    }


def cluster_bootstrap(
    tables_a: list[dict[str, np.ndarray]], tables_b: list[dict[str, np.ndarray]],
    clusters: list[int], key: str, early: bool, n: int = 2000, seed: int = 0,
) -> list[float]:  # fmt: skip
    """95 % interval of the tick-pooled ``mean(a[key]) - mean(b[key])`` (``early``: the first
    40 % only), resampling the operators (``clusters``: one per trial) with replacement."""
    rng = np.random.default_rng(seed)
    ids = sorted(set(clusters))
    sums = {}
    for c in ids:
        sel = [i for i, x in enumerate(clusters) if x == c]
        row = []
        for tabs in (tables_a, tables_b):
            v = np.concatenate(
                [tabs[i][key][tabs[i]["early"]] if early else tabs[i][key] for i in sel]
            )
            row.append((float(v.sum()), len(v)))
        sums[c] = row
    diffs = []
    for _ in range(n):
        pick = rng.choice(ids, len(ids))
        sa = sum(sums[c][0][0] for c in pick)
        na = sum(sums[c][0][1] for c in pick)
        sb = sum(sums[c][1][0] for c in pick)
        nb = sum(sums[c][1][1] for c in pick)
        diffs.append(sa / max(na, 1) - sb / max(nb, 1))
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return [round(float(lo), 4), round(float(hi), 4)]
