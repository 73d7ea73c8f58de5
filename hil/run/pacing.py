"""Fixed-rate pacing for the real-time HIL loops, and the process set-up that keeps them on time.

:class:`Pacer` is the monotonic-clock half of ``--realtime``: cycle ``n`` is due at
``t0 + n / rate``. After each cycle :meth:`Pacer.wait` sleeps until ``spin_us`` before the next
deadline, then busy-waits (a core that slept wakes with cold caches; measured here the encoder
call takes 90 us back to back and 1.2 ms after a 180 ms sleep). The pacer only measures and
waits: nothing the nodes compute depends on the clock. It counts two things:

* a **late start** (:attr:`PacerStats.late_starts`): a cycle that began more than
  ``late_tolerance`` periods after its deadline, whatever made it late: the cycle before ran
  past the deadline, or the process woke (or was resumed by the hypervisor) after it. This is a
  missed deadline, for a loop that does nothing as for one that works, and it is what the
  soak's target compares (``benchmarks.hil_soak``).
* an **overrun** (:attr:`PacerStats.misses`, the older count): the loop came back to wait for a
  deadline that had already passed. It sees the lateness that the cycle's own work and the
  stalls during it cause, but not a wake-up after the deadline: an empty loop that sleeps
  across its deadline and wakes 3 ms late has overrun nothing. A run of consecutive overruns
  is one *episode*.

After an overrun the late cycle runs at once. With ``skip_missed`` (the default) the deadlines
that passed meanwhile are dropped, counted as late starts and in :attr:`PacerStats.skipped`,
and the loop keeps the original grid from the next deadline ahead, as ros2_control's loop does
after an overrun and as the Panda's 1 kHz clock does whatever its client does. Without it every
passed deadline gets its cycle, back to back (*catching up*): a loop whose work fills most of
its period then takes many periods to catch up on one stall (at 1 kHz with 0.55 ms of work, 2.2
overruns per stall where an empty loop had 1.2), and under ``SCHED_FIFO`` the back-to-back
cycles can run into the kernel's real-time limit (``max_duty``), which stops the process 50 ms
at a time and makes the next stall.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from rtctl.realtime import gc_checkpoint, prepare_realtime, release_realtime

__all__ = [
    "LATE_START_BINS",
    "Pacer",
    "PacerStats",
    "gc_checkpoint",
    "prepare_realtime",
    "release_realtime",
]

#: Lateness thresholds [periods] for :attr:`PacerStats.late_start_over`: how many cycles began
#: later than each, so that a late-start share can be read at any of these tolerances.
LATE_START_BINS = (0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0)

#: Cycles over which :class:`Pacer` averages its duty (``max_duty``): 0.26 s at 1 kHz.
DUTY_WINDOW = 256


@dataclass
class PacerStats:
    """What the pacer saw.

    ``cycles``: the deadlines that came, a cycle run for each or dropped (``skipped``: dropped
    after an overrun with ``skip_missed``; each dropped one also counts as a late start, later
    than every threshold). ``late_starts``: cycles that began more than the pacer's
    ``late_tolerance`` periods after their deadline; ``late_start_over``: for each threshold of
    :data:`LATE_START_BINS` [periods], the cycles that began later than it; ``worst_start_ms``:
    the latest start of a cycle that ran [ms after its deadline]. The overrun count:
    ``misses`` (cycles whose deadline had passed when the loop came back to wait),
    ``episodes`` (runs of consecutive overruns), ``worst_lateness_ms``, and overrun lateness
    counts in bins of whole periods (``late_periods[0]``: late by under one period, ...; the
    last bin holds everything beyond).
    """

    cycles: int = 0
    misses: int = 0
    episodes: int = 0
    worst_lateness_ms: float = 0.0
    late_periods: tuple[int, ...] = (0, 0, 0, 0, 0)
    late_tolerance: float = 0.1
    late_starts: int = 0
    late_start_over: tuple[int, ...] = (0,) * len(LATE_START_BINS)
    worst_start_ms: float = 0.0
    skipped: int = 0

    def as_dict(self) -> dict:
        d = asdict(self)
        d["late_periods"] = list(self.late_periods)
        d["late_start_over"] = dict(
            zip(map(str, LATE_START_BINS), self.late_start_over, strict=True)
        )
        d["miss_share"] = self.misses / max(self.cycles, 1)
        d["late_start_share"] = self.late_starts / max(self.cycles, 1)
        return d


class Pacer:
    """Wait for the deadlines of a ``rate_hz`` loop (see the module docstring).

    Args:
        rate_hz: the loop's rate [Hz] (> 0).
        spin_us: busy-wait up to this long [us] before each deadline instead of sleeping.
        max_duty: the most of its time, on average, the loop keeps its core busy, working and
            spinning (default 0.9): while the running average (:data:`DUTY_WINDOW` cycles)
            is at or above it, the spin is cut so that work plus spin stays within
            ``max_duty`` of the period. Linux stops a ``SCHED_FIFO`` process that runs more
            than ``sched_rt_runtime_us`` of every ``sched_rt_period_us`` (950 of 1000 ms by
            default): a 1 kHz loop with 0.55 ms of work and 0.5 ms of spin was stopped 50 ms
            at a time. The average, not each cycle: cutting every cycle's spin to 0.8 of the
            period made a 1 kHz robot with 0.3 ms of work sleep to 0.2 ms before half its
            deadlines, and a wake-up that close is often late (2-minute checks, robot pinned:
            37 late starts against 16 with the average; the floor's 8 and 10).
        skip_missed: after an overrun, drop the deadlines that have passed (default) instead of
            running a cycle for each, back to back (see the module docstring).
        late_tolerance: a cycle that begins more than this many periods after its deadline is a
            late start (default 0.1: 100 us at 1 kHz, 400 us at 250 Hz).
    """

    def __init__(
        self,
        rate_hz: float,
        spin_us: float = 500.0,
        late_tolerance: float = 0.1,
        max_duty: float = 0.9,
        skip_missed: bool = True,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if not 0.0 < max_duty <= 1.0:
            raise ValueError(f"max_duty must be in (0, 1], got {max_duty}")
        if not 0.0 <= late_tolerance:
            raise ValueError(f"late_tolerance must be >= 0 periods, got {late_tolerance}")
        self.period = 1.0 / rate_hz
        self.spin = spin_us * 1e-6
        self._t0: float | None = None
        self._n = 0
        self._in_miss = False
        self._bins = [0] * 5
        self._over = [0] * len(LATE_START_BINS)
        self._tol = late_tolerance * self.period
        self._max_duty = max_duty
        self._duty = 0.0  # running average of (work + spin) / period
        self.skip_missed = skip_missed
        self._released: float | None = None  # when the last wait() let a cycle begin
        self.stats = PacerStats(late_tolerance=late_tolerance)
        #: how late [s] the cycle that the last :meth:`wait` released began (>= 0)
        self.last_start = 0.0

    def wait(self) -> float:
        """Call after each cycle: wait until the next one is due; returns how late [s] it was
        when called (> 0: an overrun, the cycle should run at once)."""
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        self._n += 1
        due = self._t0 + self._n * self.period
        s = self.stats
        s.cycles += 1
        late = now - due
        if late > 0:
            s.misses += 1
            if not self._in_miss:
                s.episodes += 1
            self._in_miss = True
            s.worst_lateness_ms = max(s.worst_lateness_ms, 1e3 * late)
            self._bins[min(int(late / self.period), len(self._bins) - 1)] += 1
            s.late_periods = tuple(self._bins)
            self._duty += (1.0 - self._duty) / DUTY_WINDOW  # busy all period, and more
            if self.skip_missed and late >= self.period:
                self._skip(int(late / self.period))
            self._start(late % self.period if self.skip_missed else late)
            return late
        self._in_miss = False
        work = 0.0 if self._released is None else now - self._released
        spin = self.spin
        if self._duty >= self._max_duty:
            spin = min(spin, max(0.0, self._max_duty * self.period - work))
        duty = min(work + min(spin, -late), self.period) / self.period
        self._duty += (duty - self._duty) / DUTY_WINDOW
        if -late > spin:
            time.sleep(-late - spin)
        while (t := time.monotonic()) < due:
            pass
        self._start(t - due)
        return late

    def _skip(self, k: int) -> None:
        """Drop the ``k`` deadlines after the current one, which have passed already."""
        self._n += k
        s = self.stats
        s.cycles += k
        s.skipped += k
        s.late_starts += k
        self._over = [n + k for n in self._over]
        s.late_start_over = tuple(self._over)

    def _start(self, late: float) -> None:
        """Book the lateness [s] with which a cycle began."""
        self.last_start = late
        self._released = time.monotonic()
        periods = late / self.period
        if periods <= LATE_START_BINS[0] and late <= self._tol:
            return
        s = self.stats
        for i, b in enumerate(LATE_START_BINS):
            if periods > b:
                self._over[i] += 1
        s.late_start_over = tuple(self._over)
        if late > self._tol:
            s.late_starts += 1
            s.worst_start_ms = max(s.worst_start_ms, 1e3 * late)
