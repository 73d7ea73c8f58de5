"""Fixed-rate pacing for the real-time HIL loops, and the process set-up that keeps them on time.

:class:`Pacer` is the monotonic-clock half of ``--realtime``: cycle ``n`` is due at
``t0 + n / rate``. After each cycle :meth:`Pacer.wait` sleeps until ``spin_us`` before the next
deadline, then busy-waits (a core that slept wakes with cold caches; measured here the encoder
call takes 90 us back to back and 1.2 ms after a 180 ms sleep). A cycle that starts late is a
*miss*; it runs at once and no cycle is skipped, so one stall shows as a burst of misses, one
*episode*. The pacer only measures and waits: nothing the nodes compute depends on the clock.

:func:`rtctl.realtime.prepare_realtime` (re-exported here) is the process set-up the HIL
loops use: the garbage collector frozen, optionally ``SCHED_FIFO``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from rtctl.realtime import gc_checkpoint, prepare_realtime, release_realtime

__all__ = ["Pacer", "PacerStats", "gc_checkpoint", "prepare_realtime", "release_realtime"]


@dataclass
class PacerStats:
    """What the pacer saw: ``cycles`` waited for, ``misses`` (cycles that started late),
    ``episodes`` (runs of consecutive misses), ``worst_lateness_ms``, and lateness counts in
    bins of whole periods (``late_periods[0]``: late by under one period, ...; the last bin
    holds everything beyond)."""

    cycles: int = 0
    misses: int = 0
    episodes: int = 0
    worst_lateness_ms: float = 0.0
    late_periods: tuple[int, ...] = (0, 0, 0, 0, 0)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["late_periods"] = list(self.late_periods)
        d["miss_share"] = self.misses / max(self.cycles, 1)
        return d


class Pacer:
    """Wait for the deadlines of a ``rate_hz`` loop (see the module docstring)."""

    def __init__(self, rate_hz: float, spin_us: float = 500.0) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.period = 1.0 / rate_hz
        self.spin = spin_us * 1e-6
        self._t0: float | None = None
        self._n = 0
        self._in_miss = False
        self._bins = [0] * 5
        self.stats = PacerStats()

    def wait(self) -> float:
        """Call after each cycle: wait until the next one is due; returns its lateness [s]
        (> 0: it is already late and should run at once)."""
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
            return late
        self._in_miss = False
        if -late > self.spin:
            time.sleep(-late - self.spin)
        while time.monotonic() < due:
            pass
        return late
