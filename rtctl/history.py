"""The grasp-point history at the model's rate: what the RT encoder reads.

One :class:`HistoryBuffer` is sampled once per model step (``rtctl.features.MODEL_DT``, 0.1 s)
by whoever drives it: :class:`rtctl.Controller` on its own step count, the studies when they
replay recorded paths. It keeps the last :data:`~rtctl.features.HISTORY_KEPT` positions (the
model's 8 frames and the 2 their derivatives need) and starts over when a sample lands more
than ``reset_jump`` from the previous one (the authors' 0.2 m, e.g. after homing), so a
prediction never differentiates across a teleport. A prediction needs at least
:data:`~rtctl.features.MIN_HISTORY` positions (:attr:`HistoryBuffer.ready`).
"""

from __future__ import annotations

import collections
import math

import numpy as np

from rtctl.errors import ConfigError
from rtctl.features import HISTORY_KEPT, INPUT_DIM, MIN_HISTORY

_UNKNOWN = np.zeros(INPUT_DIM)


class HistoryBuffer:
    """Positions ``(n, 3)`` [m], base frame, one per model step, oldest first, ``n <= keep``.

    Beside each position it keeps the operator's input frame ``(4,)`` of that sample
    (:func:`rtctl.features.input_frame`; zeros, "input unknown", when none is given), which a
    predictor trained with inputs reads (:meth:`inputs`).

    Counters (since :meth:`clear`, not reset by a jump): :attr:`samples`, every :meth:`push`;
    :attr:`active_samples`, the pushes made while the user pressed (the RT law's ``N_past``).
    """

    def __init__(self, reset_jump: float = 0.2, keep: int = HISTORY_KEPT) -> None:
        if not (math.isfinite(reset_jump) and reset_jump > 0):
            raise ConfigError(f"HistoryBuffer.reset_jump={reset_jump}; expected a finite > 0 [m]")
        if keep < MIN_HISTORY:
            raise ConfigError(f"HistoryBuffer.keep={keep}; expected >= {MIN_HISTORY}")
        self.reset_jump = float(reset_jump)
        self.keep = int(keep)
        self.clear()

    def clear(self) -> None:
        """Empty the buffer and zero the counters (a new reach)."""
        self._pos: collections.deque[np.ndarray] = collections.deque(maxlen=self.keep)
        self._inp: collections.deque[np.ndarray] = collections.deque(maxlen=self.keep)
        self._last: list[float] | None = None  # the latest position, as floats
        self.samples = 0
        self.active_samples = 0

    def push(self, x: np.ndarray, active: bool = True, user: np.ndarray | None = None) -> bool:
        """Add the position ``x (3,)`` [m] and the input frame ``user (4,)`` (copied; ``None``:
        unknown); returns True when the sample started the history over (a jump of more than
        :attr:`reset_jump` from the previous sample)."""
        p = np.array(x, dtype=np.float64)
        xl = p.tolist()  # the jump test in floats: a few numpy calls cost more than the math
        last = self._last
        jumped = last is not None and math.dist(xl, last) > self.reset_jump
        if jumped:
            self._pos.clear()
            self._inp.clear()
        self._last = xl
        self._pos.append(p)
        self._inp.append(_UNKNOWN if user is None else np.array(user, dtype=np.float64))
        self.samples += 1
        if active:
            self.active_samples += 1
        return jumped

    def __len__(self) -> int:
        return len(self._pos)

    @property
    def ready(self) -> bool:
        """At least :data:`~rtctl.features.MIN_HISTORY` positions since the last start."""
        return len(self._pos) >= MIN_HISTORY

    def positions(self) -> np.ndarray:
        """The kept positions ``(n, 3)`` [m], oldest first (a new array)."""
        return np.asarray(self._pos).reshape(-1, 3)

    def inputs(self) -> np.ndarray:
        """The input frames ``(n, 4)`` of the kept positions, oldest first (a new array)."""
        return np.asarray(self._inp).reshape(-1, INPUT_DIM)
