"""A streaming latency summary of fixed size: p50 / p99 / max of any number of samples.

The driver node steps the controller hundreds of times a second for as long as a soak runs, so
it cannot keep every step's compute time. :class:`LatencyHistogram` counts samples in fixed
log-spaced bins instead: :data:`BINS_PER_DECADE` bins per decade from :data:`LOW_US` to
:data:`HIGH_US` (plus an under- and an overflow bin), a few kilobytes whatever the run's length.

Resolution: a percentile is reported as the geometric centre of its bin, so it is within a
factor ``10 ** (1 / (2 * BINS_PER_DECADE))`` (±1.2 %) of the exact order statistic for samples
between 0.1 us and 10 s; the maximum is kept exactly.
"""

from __future__ import annotations

import math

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
