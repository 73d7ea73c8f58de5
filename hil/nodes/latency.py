"""A streaming latency summary of fixed size: p50 / p99 / max of any number of samples; and
:class:`PhaseTimer`, a node cycle's time split by phase, with its worst cycles.

The driver node steps the controller hundreds of times a second for as long as a soak runs, so
it cannot keep every step's compute time. :class:`LatencyHistogram` counts samples in fixed
log-spaced bins instead: :data:`BINS_PER_DECADE` bins per decade from :data:`LOW_US` to
:data:`HIGH_US` (plus an under- and an overflow bin), a few kilobytes whatever the run's length.

Resolution: a percentile is reported as the geometric centre of its bin, so it is within a
factor ``10 ** (1 / (2 * BINS_PER_DECADE))`` (±1.2 %) of the exact order statistic for samples
between 0.1 us and 10 s; the maximum is kept exactly.
"""

from __future__ import annotations

import heapq
import math
import time

#: Bins per decade of the histogram (bin width 10 ** (1/100), 2.3 %).
BINS_PER_DECADE = 100
#: Lower and upper edge of the binned range [us]; samples outside go to the edge bins.
LOW_US, HIGH_US = 0.1, 1e7
_DECADES = round(math.log10(HIGH_US / LOW_US))
_N = _DECADES * BINS_PER_DECADE


class LatencyHistogram:
    """Counts of latency samples [us] in log-spaced bins (module docstring)."""

    def __init__(self) -> None:
        self.counts = [0] * (_N + 2)  # [0]: below LOW_US, [-1]: at or above HIGH_US
        self.n = 0
        self.max_us: float | None = None

    def add(self, us: float) -> None:
        """Count one sample ``us`` [us] (non-finite samples are ignored)."""
        if not math.isfinite(us):
            return
        if us < LOW_US:
            i = 0
        else:
            i = min(int(math.log10(us / LOW_US) * BINS_PER_DECADE) + 1, _N + 1)
        self.counts[i] += 1
        self.n += 1
        if self.max_us is None or us > self.max_us:
            self.max_us = us

    def percentile(self, p: float) -> float | None:
        """The ``p``-th percentile (0..100) [us], to the bin's resolution; ``None``: no samples."""
        if not self.n:
            return None
        rank = max(1, math.ceil(p / 100 * self.n))
        seen, i = 0, 0
        for i, c in enumerate(self.counts):  # noqa: B007 (i is the bin found)
            seen += c
            if seen >= rank:
                break
        if i == 0:
            return LOW_US
        if i == _N + 1:
            return self.max_us
        centre = LOW_US * 10 ** ((i - 0.5) / BINS_PER_DECADE)
        return min(centre, self.max_us) if self.max_us is not None else centre

    def summary(self) -> dict[str, float | None]:
        """``{"p50", "p99", "max"}`` [us] (``None`` each without samples), the reports' shape."""
        return {"p50": self.percentile(50), "p99": self.percentile(99), "max": self.max_us}


class PhaseTimer:
    """Where a node's cycles spend their time: per phase a :class:`LatencyHistogram` [us], and
    the ``worst`` cycles by total time with their split, to tell a deadline miss that the work
    caused (a long phase) from one the machine caused (short phases, a late wake-up).

    One cycle is ``start()``, then ``mark(phase)`` at the end of each phase, then ``end()``;
    ``wake_us`` (given to ``start``): how late the cycle began against its deadline (the
    pacer's lateness; 0 for cycles that are not paced). A few ``perf_counter_ns`` calls per
    cycle; a fixed size whatever the run's length.
    """

    def __init__(self, phases: tuple[str, ...], worst: int = 10) -> None:
        self.phases = phases
        self._keep = worst
        self.reset()

    def reset(self) -> None:
        """Forget every cycle so far (e.g. a node's start-up, before the measured session)."""
        self.hist = {p: LatencyHistogram() for p in (*self.phases, "total")}
        self._worst: list[tuple[float, int, dict[str, float]]] = []  # a min-heap by total
        self._t0 = self._t = 0
        self._cur: dict[str, float] = {}
        self._wake = 0.0
        self.cycles = 0

    def start(self, wake_us: float = 0.0) -> None:
        self._t0 = self._t = time.perf_counter_ns()
        self._cur = {}
        self._wake = wake_us

    def mark(self, phase: str) -> None:
        t = time.perf_counter_ns()
        self._cur[phase] = self._cur.get(phase, 0.0) + (t - self._t) / 1e3
        self._t = t

    def end(self) -> None:
        total = (time.perf_counter_ns() - self._t0) / 1e3
        for p, us in self._cur.items():
            self.hist[p].add(us)
        self.hist["total"].add(total)
        self.cycles += 1
        if len(self._worst) < self._keep or total > self._worst[0][0]:
            item = (total, self.cycles, {**self._cur, "late_start": self._wake})
            if len(self._worst) < self._keep:
                heapq.heappush(self._worst, item)
            else:
                heapq.heapreplace(self._worst, item)

    def report(self) -> dict:
        """``{"phases": {phase: p50/p99/max [us]}, "worst_cycles": [{cycle, total_us, the
        phases' us, late_start_us}, ...]}`` (worst first)."""
        worst = sorted(self._worst, reverse=True)
        return {
            "cycles": self.cycles,
            "phases": {p: h.summary() for p, h in self.hist.items()},
            "worst_cycles": [
                {
                    "cycle": k,
                    "total_us": round(t, 1),
                    **{f"{p}_us": round(v, 1) for p, v in split.items() if p != "late_start"},
                    "late_start_us": round(split["late_start"], 1),
                }
                for t, k, split in worst
            ],
        }
