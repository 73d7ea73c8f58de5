"""Real-time pacing: deadlines, late starts, overruns, and what happens after an overrun."""

import time

import pytest

from hil.run.pacing import LATE_START_BINS, Pacer


@pytest.mark.serial  # the monotonic clock: a busy neighbour makes the pacer late
def test_pacer_holds_the_rate():
    p = Pacer(500.0, spin_us=300)
    t = time.monotonic()
    for _ in range(100):
        p.wait()
    wall = time.monotonic() - t
    # every wait is one deadline; a stall of a period or more (a preempted VM) drops the
    # deadlines it passed, and they count too: the grid is kept, never early
    n = 100 + p.stats.skipped
    assert p.stats.cycles == n
    assert wall >= n / 500 * 0.999


@pytest.mark.serial  # one episode: a preemption in the catch-up would make two
def test_with_catch_up_a_stall_is_one_episode_of_overruns_binned_by_periods():
    p = Pacer(1000.0, spin_us=0, skip_missed=False)
    p.wait()
    time.sleep(0.0155)  # a 15 ms stall: the next ~15 deadlines are already past
    n = 0
    while p.wait() > 0:
        n += 1
    s = p.stats
    assert s.episodes == 1 and s.misses == n >= 10
    assert s.worst_lateness_ms >= 10.0
    assert sum(s.late_periods) == s.misses and s.late_periods[-1] >= 1  # >= 4 periods late
    assert s.skipped == 0 and s.late_starts >= n  # every caught-up cycle began late
    d = s.as_dict()
    assert d["miss_share"] == s.misses / s.cycles


@pytest.mark.serial  # late starts and deadlines by the monotonic clock
def test_by_default_the_deadlines_a_stall_passed_are_dropped_and_counted_as_late_starts():
    t_start = time.monotonic()  # no deadline of the pacer's grid lies before this
    p = Pacer(1000.0, spin_us=0)
    p.wait()
    time.sleep(0.0155)
    late = p.wait()  # the overrun: runs at once, the passed deadlines are dropped
    assert late > 0.010
    s = p.stats
    assert s.misses == 1 and s.episodes == 1
    assert s.skipped == int(late * 1000) >= 10
    assert s.late_starts >= s.skipped
    assert s.late_start_over[-1] == s.skipped  # dropped deadlines count as later than any bin
    # the loop is back on the original grid: the next wait is not an overrun and ends on a
    # deadline of t0 + n / rate, so no more cycles than deadlines have been booked since the
    # pacer began (counted from before it, so a late first wait cannot shrink the count)
    assert p.wait() <= 0
    assert p.stats.misses == 1
    assert s.cycles <= (time.monotonic() - t_start) * 1000 + 2


class FakeClock:
    """A clock for the pacer (``hil.run.pacing.time``): ``sleep`` oversleeps by ``wake_late``
    [s]; every clock read costs ``tick`` [s], so a spin loop ends; ``work(s)`` is a cycle's
    own time. ``slept`` and ``spun`` [s] add up where the waits went."""

    def __init__(self, wake_late=0.0, tick=1e-6):
        self.t, self.wake_late, self.tick = 100.0, wake_late, tick
        self.slept = self.spun = 0.0

    def monotonic(self):
        self.t += self.tick
        self.spun += self.tick
        return self.t

    def sleep(self, s):
        self.t += s + self.wake_late
        self.slept += s + self.wake_late

    def work(self, s):
        self.t += s


def test_a_wake_up_after_the_deadline_is_a_late_start_even_for_an_empty_loop(monkeypatch):
    """The overrun count cannot see this: the loop came back before its deadline and slept
    across it."""
    clock = FakeClock(wake_late=0.002)  # every sleep wakes 2 ms (half a 250 Hz period) late
    monkeypatch.setattr("hil.run.pacing.time", clock)
    p = Pacer(250.0, spin_us=500)
    for _ in range(10):
        p.wait()
    s = p.stats
    assert s.misses == 0  # never came back after a deadline
    # every cycle slept across its deadline: a sleep to 0.5 ms before it, 2 ms too long
    assert s.late_starts == s.cycles == 10
    assert s.worst_start_ms == pytest.approx(1.5, abs=0.01) and p.last_start >= 0.0015
    over = dict(zip(LATE_START_BINS, s.late_start_over, strict=True))
    assert over[0.25] == 10 and over[0.5] == 0  # 1.5 ms is 0.375 of a 4 ms period
    assert s.as_dict()["late_start_share"] == 1.0
    # with a tolerance above the lateness the same wake-ups are on time
    clock2 = FakeClock(wake_late=0.002)
    monkeypatch.setattr("hil.run.pacing.time", clock2)
    lax = Pacer(250.0, spin_us=500, late_tolerance=0.6)
    for _ in range(10):
        lax.wait()
    assert lax.stats.late_starts == 0 and lax.stats.late_start_over[3] == 10  # 0.25 bin


def spun_per_cycle(monkeypatch, works, duty=0.9, rate=1000.0):
    """Run a pacer on :class:`FakeClock` with the cycles' own times ``works`` [s]; returns the
    mean spin [s] per cycle over the last half, and the pacer."""
    clock = FakeClock()
    monkeypatch.setattr("hil.run.pacing.time", clock)
    p = Pacer(rate, spin_us=500, max_duty=duty)
    p.wait()
    half = len(works) // 2
    for i, w in enumerate(works):
        if i == half:
            clock.spun = 0.0
        clock.work(w)
        p.wait()
    return clock.spun / (len(works) - half), p


def test_the_spin_is_cut_where_the_loop_would_keep_its_core_busier_than_max_duty(monkeypatch):
    """0.7 ms of work per 1 ms period with 0.5 ms of spin asked for would keep the core busy
    all the time (a SCHED_FIFO process doing that is stopped by the kernel): once the average
    reaches max_duty the spin is cut, to about 0.2 ms with 0.9 and 0.1 ms with 0.8."""
    spun, p = spun_per_cycle(monkeypatch, [0.0007] * 4000, duty=0.9)
    assert p.stats.misses == 0 and p.stats.late_starts == 0
    assert spun == pytest.approx(0.0002, abs=0.00003)
    spun, _ = spun_per_cycle(monkeypatch, [0.0007] * 4000, duty=0.8)
    assert spun == pytest.approx(0.0001, abs=0.00003)


def test_a_long_cycle_now_and_then_keeps_its_whole_spin(monkeypatch):
    """The average, not each cycle: one 0.7 ms cycle in ten among 0.1 ms ones (average duty
    ~0.66) spins the whole 0.5 ms every time, so the rare long one does not have to wake up
    from a sleep just before its deadline."""
    spun, p = spun_per_cycle(monkeypatch, [0.0007 if i % 10 == 0 else 0.0001 for i in range(4000)])
    assert spun == pytest.approx(0.0005, abs=0.00002)
    assert p.stats.misses == 0 and p.stats.late_starts == 0


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"rate_hz": 100.0, "max_duty": 0.0}, "max_duty"),
        ({"rate_hz": 100.0, "max_duty": 1.5}, "max_duty"),
        ({"rate_hz": 100.0, "late_tolerance": -0.1}, "late_tolerance"),
    ],
)
def test_bad_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        Pacer(**kw)
