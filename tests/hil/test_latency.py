"""The streaming latency summary agrees with exact percentiles to its stated resolution."""

import math

import numpy as np

from hil.latency import BINS_PER_DECADE, LatencyHistogram


def test_percentiles_are_within_the_bin_resolution_and_the_max_is_exact(rng):
    x = np.exp(rng.normal(np.log(200.0), 0.8, 20_000))  # a latency-like tail [us]
    h = LatencyHistogram()
    for v in x:
        h.add(float(v))
    tol = 10 ** (1 / BINS_PER_DECADE)  # one bin either side of the order statistic
    for p in (50, 99):
        exact = float(np.sort(x)[math.ceil(p / 100 * len(x)) - 1])
        assert exact / tol <= h.percentile(p) <= exact * tol
    s = h.summary()
    assert s["max"] == float(x.max()) and s["p50"] < s["p99"] <= s["max"]
    assert h.n == len(x) and len(h.counts) < 1000  # fixed size, whatever the run's length


def test_empty_and_out_of_range_samples():
    h = LatencyHistogram()
    assert h.summary() == {"p50": None, "p99": None, "max": None}
    h.add(float("nan"))
    assert h.n == 0
    h.add(0.0)
    h.add(5e7)  # beyond the top edge: reported as the exact maximum
    assert h.percentile(10) == 0.1 and h.percentile(100) == 5e7
