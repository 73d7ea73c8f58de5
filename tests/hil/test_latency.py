"""The streaming latency summary agrees with exact percentiles to its stated resolution."""

import math

import numpy as np

from hil.nodes.latency import BINS_PER_DECADE, LatencyHistogram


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


def test_the_phase_timer_splits_cycles_and_keeps_the_worst(monkeypatch):
    """With a fake clock: each phase's time lands in its histogram, the total in ``total``, and
    the worst cycles (by total) are kept, worst first, with their split and late start."""
    from hil.nodes import latency
    from hil.nodes.latency import PhaseTimer

    now = [0]
    monkeypatch.setattr(latency.time, "perf_counter_ns", lambda: now[0])
    t = PhaseTimer(("rx", "work"), worst=2)
    for k, (rx, work) in enumerate([(10, 100), (10, 5000), (20, 300), (10, 100), (900, 100)]):
        t.start(wake_us=float(k))
        now[0] += rx * 1000
        t.mark("rx")
        now[0] += work * 1000
        t.mark("work")
        t.end()
    r = t.report()
    assert r["cycles"] == 5
    assert r["phases"]["work"]["max"] == 5000 and r["phases"]["rx"]["max"] == 900
    assert r["phases"]["total"]["max"] == 5010
    worst = r["worst_cycles"]
    assert [w["cycle"] for w in worst] == [2, 5]  # 5010 us, then 1000 us
    assert worst[0] == {
        "cycle": 2, "total_us": 5010.0, "rx_us": 10.0, "work_us": 5000.0, "late_start_us": 1.0
    }  # fmt: skip
