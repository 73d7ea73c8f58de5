"""A small dependency-free progress bar for long commands (stderr), and :func:`plural` for
the counts in their messages.

On a terminal it redraws one line at most 5 times a second; elsewhere (CI logs, pipes) it
prints a plain line every ``log_every_s`` seconds, so logs stay readable.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 shard"``, ``"3 shards"``: ``n`` and ``word`` in the number ``n`` asks for
    (``many`` where adding an "s" is wrong, e.g. ``plural(n, "trajectory", "trajectories")``)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def _hms(seconds: float) -> str:
    if not seconds < float("inf"):
        return "--:--"
    s = int(seconds)
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
        if s >= 3600
        else f"{s // 60:02d}:{s % 60:02d}"
    )


class Progress:
    """Progress of ``total`` units of work.

    Args:
        total: units to do.
        desc: label in front of the bar.
        unit: name of one unit (shown in the rate, e.g. ``traj/s``).
        initial: units already done (a resumed run); they do not count towards the rate.
        stream: where to write (stderr by default).
        extra: a short status string appended to the line (e.g. a loss).
    """

    def __init__(
        self,
        total: int,
        desc: str = "",
        unit: str = "it",
        initial: int = 0,
        stream: TextIO | None = None,
        log_every_s: float = 10.0,
    ) -> None:
        self.total, self.desc, self.unit = total, desc, unit
        self.done = initial
        self._initial = initial
        self.stream = stream if stream is not None else sys.stderr
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._period = 0.2 if self._tty else log_every_s
        self._t0 = time.monotonic()
        self._last = 0.0
        self.extra = ""

    @property
    def rate(self) -> float:
        """Units per second since the start (resumed units excluded)."""
        el = time.monotonic() - self._t0
        return (self.done - self._initial) / el if el > 0 else 0.0

    def update(self, n: int = 1, extra: str | None = None) -> None:
        """Add ``n`` finished units and redraw if it is time."""
        self.done += n
        if extra is not None:
            self.extra = extra
        now = time.monotonic()
        if now - self._last >= self._period or (n and self.done >= self.total):
            self._last = now
            self._draw()

    def line(self) -> str:
        """The current status line."""
        frac = self.done / self.total if self.total else 1.0
        rate = self.rate
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
        el = _hms(time.monotonic() - self._t0)
        tail = f" {self.extra}" if self.extra else ""
        return (
            f"{self.desc} [{bar}] {self.done}/{self.total} {100 * frac:5.1f}% "
            f"{rate:.1f} {self.unit}/s elapsed {el} eta {_hms(eta)}{tail}"
        )

    def _draw(self) -> None:
        self._drawn = (self.done, self.extra)
        if self._tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Draw the final state (unless it is the line last drawn) and end the line."""
        if getattr(self, "_drawn", None) != (self.done, self.extra) or self._tty:
            self._draw()
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()
