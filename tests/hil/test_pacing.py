"""Real-time pacing: deadlines and miss accounting."""

import time

import pytest

from hil.pacing import Pacer


def test_pacer_holds_the_rate():
    p = Pacer(500.0, spin_us=300)
    t = time.monotonic()
    for _ in range(100):
        p.wait()
    wall = time.monotonic() - t
    assert wall >= 100 / 500 * 0.999  # never early
    assert p.stats.cycles == 100


def test_a_stall_is_one_episode_of_misses_binned_by_periods():
    p = Pacer(1000.0, spin_us=0)
    p.wait()
    time.sleep(0.0155)  # a 15 ms stall: the next ~15 deadlines are already past
    n = 0
    while p.wait() > 0:
        n += 1
    s = p.stats
    assert s.episodes == 1 and s.misses == n >= 10
    assert s.worst_lateness_ms >= 10.0
    assert sum(s.late_periods) == s.misses and s.late_periods[-1] >= 1  # >= 4 periods late
    d = s.as_dict()
    assert d["miss_share"] == s.misses / s.cycles


def test_bad_rate_is_refused():
    with pytest.raises(ValueError, match="rate_hz"):
        Pacer(0.0)
