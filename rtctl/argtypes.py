"""argparse types shared by the ``rtctl`` command line and the studies.

Each is a callable ``str -> value`` that raises :class:`argparse.ArgumentTypeError` with a
message naming what was expected, so argparse prints one line and exits with status 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable


def int_at_least(minimum: int, what: str) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``; ``what`` names it in the error message
    (``"expected a positive integer, got 0"``)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


#: An integer >= 1 (counts: trajectories, workers, epochs, samples, threads).
positive_int = int_at_least(1, "a positive integer")
#: An integer >= 0 (seeds).
nonneg_int = int_at_least(0, "an integer >= 0")
