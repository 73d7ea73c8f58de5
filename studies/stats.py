"""The statistics the studies report: paired tests across participants, mean and sd, and
bootstrap intervals of pooled ratios. Plain numpy (scipy only for the t distribution's p)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Up to this many paired differences the sign-flip test enumerates every sign pattern.
EXACT_FLIPS_MAX_N = 16


def sign_flip_test(d: np.ndarray, max_exact: int = EXACT_FLIPS_MAX_N, seed: int = 0) -> float:
    """Two-sided paired sign-flip permutation p-value of the differences ``d (n,)``.

    Under H0 (no difference) every sign pattern of ``d`` is equally likely; the p-value is the
    fraction of patterns whose ``|sum|`` reaches the observed ``|sum(d)|`` (ties included, with a
    relative tolerance of 1e-9). Exact over all ``2^n`` patterns for ``n <= max_exact``, else a
    seeded Monte Carlo over ``2^max_exact`` patterns (the observed one included).
    """
    d = np.asarray(d, dtype=np.float64)
    n = d.size
    if n == 0:
        return float("nan")
    if n <= max_exact:
        bits = (np.arange(2**n)[:, None] >> np.arange(n)) & 1
    else:
        rng = np.random.default_rng(seed)
        bits = np.vstack([np.zeros((1, n), int), rng.integers(0, 2, (2**max_exact - 1, n))])
    sums = np.abs((1 - 2 * bits) @ d)
    obs = abs(float(d.sum()))
    return float(np.mean(sums >= obs - 1e-9 * max(1.0, obs)))


def paired_t(d: np.ndarray) -> dict[str, float | None]:
    """Paired t statistic of the differences ``d (n,)``: ``mean / (sd / sqrt(n))``, its degrees
    of freedom and, when scipy is importable, its two-sided p-value (else ``None``)."""
    d = np.asarray(d, dtype=np.float64)
    n = d.size
    sd = float(d.std(ddof=1)) if n > 1 else float("nan")
    if n < 2 or not sd > 0:
        return {"t": None, "df": n - 1, "p": None}
    t = float(d.mean() / (sd / math.sqrt(n)))
    try:
        from scipy import stats
    except ImportError:
        p = None
    else:
        p = float(2 * stats.t.sf(abs(t), n - 1))
    return {"t": t, "df": n - 1, "p": p}


def sample_sd(values: np.ndarray | list[float]) -> float:
    """Sample standard deviation (ddof 1) of ``values``; 0 for fewer than two values."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.std(ddof=1)) if v.size > 1 else 0.0


def mean_sd(values: list[float]) -> dict[str, Any]:
    """Mean and sample sd (ddof 1; 0 for one value) of ``values``, with n and the values."""
    v = np.asarray(values, dtype=np.float64)
    return {
        "mean": float(v.mean()),
        "sd": sample_sd(v),
        "n": int(v.size),
        "values": [float(x) for x in v],
    }


def bootstrap_ratio_ci(
    hits: np.ndarray, counts: np.ndarray, n: int = 2000, seed: int = 0
) -> list[float]:
    """95% percentile interval of the pooled ratio ``sum(hits) / sum(counts)`` when the units
    (``hits (K,)`` and ``counts (K,)`` paired, e.g. correct ticks and ticks per trajectory) are
    resampled with replacement ``n`` times (seeded). ``hits`` may be a paired difference."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(counts), (n, len(counts)))
    ratio = hits[idx].sum(axis=1) / counts[idx].sum(axis=1)
    return [float(np.percentile(ratio, 2.5)), float(np.percentile(ratio, 97.5))]
