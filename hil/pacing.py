"""Fixed-rate pacing for the real-time HIL loops, and the process set-up that keeps them on time.

:class:`Pacer` is the monotonic-clock half of ``--realtime``: cycle ``n`` is due at
``t0 + n / rate``. After each cycle :meth:`Pacer.wait` sleeps until ``spin_us`` before the next
deadline, then busy-waits (a core that slept wakes with cold caches; measured here the encoder
call takes 90 us back to back and 1.2 ms after a 180 ms sleep). A cycle that starts late is a
*miss*; it runs at once and no cycle is skipped, so one stall shows as a burst of misses, one
*episode*. The pacer only measures and waits: nothing the nodes compute depends on the clock.

:func:`prepare_realtime` is what a real-time Python process should do once its set-up is done:

* ``gc.freeze()``: every object alive after set-up moves to the garbage collector's permanent
  generation, so the collector never traverses it again. Without it the full collections of a
  long run grow with the heap (the driver's step log): measured here 21 ms after 90 s of a soak
  at 250 Hz, five missed cycles each. :func:`gc_checkpoint` freezes again at a quiet point
  (a trial boundary), so a full collection only ever sees one trial's objects. Frozen objects
  are still freed by reference counting; only garbage in reference cycles stays.
* optionally ``SCHED_FIFO`` at ``priority`` (Linux, needs root or CAP_SYS_NICE), so other
  processes on the machine cannot preempt the loop. It cannot stop a hypervisor from stealing
  the virtual CPU.
"""

from __future__ import annotations

import contextlib
import gc
import os
import time
from dataclasses import asdict, dataclass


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


def prepare_realtime(priority: int = 0, freeze_gc: bool = True) -> dict:
    """Set up this process for a real-time loop; returns what was done, for the run's report.

    ``priority`` 1..99 asks for ``SCHED_FIFO`` at that priority (0: leave the scheduler alone);
    when the OS refuses, the report says why and the loop runs at normal priority.
    """
    done: dict = {"gc_freeze": False, "sched_fifo": None}
    if freeze_gc:
        gc.collect()
        gc.freeze()
        done["gc_freeze"] = True
    if priority:
        if not 1 <= priority <= 99:
            raise ValueError(f"priority must be 0 (off) or 1..99, got {priority}")
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            done["sched_fifo"] = priority
        except (AttributeError, OSError) as e:
            done["sched_fifo"] = f"refused: {getattr(e, 'strerror', None) or e}"
    return done


def gc_checkpoint() -> None:
    """Freeze what is alive now (cheap: no traversal), at a quiet point such as a trial start."""
    gc.freeze()


def release_realtime(done: dict | None = None) -> None:
    """Undo :func:`prepare_realtime`: unfreeze the collector and, when ``done`` (its report)
    says SCHED_FIFO was set, go back to the normal scheduler."""
    gc.unfreeze()
    if done and isinstance(done.get("sched_fifo"), int):
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
