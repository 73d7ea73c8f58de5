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

_UNKNOWN = [0.0] * INPUT_DIM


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
        # floats, not arrays: a sample and a hand-over cost a few list operations where numpy
        # charged several calls (most of a 1 kHz step's model-tick cost on this VM, issue 17)
        self._pos: collections.deque[list[float]] = collections.deque(maxlen=self.keep)
        self._inp: collections.deque[list[float]] = collections.deque(maxlen=self.keep)
        self.samples = 0
        self.active_samples = 0

    def push(self, x, active: bool = True, user=None) -> bool:
        """Add the position ``x (3,)`` [m] and the input frame ``user (4,)`` (copied; ``None``:
        unknown; arrays or sequences of floats); returns True when the sample started the
        history over (a jump of more than :attr:`reset_jump` from the previous sample)."""
        xl = _floats(x, 3)
        jumped = bool(self._pos) and math.dist(xl, self._pos[-1]) > self.reset_jump
        if jumped:
            self._pos.clear()
            self._inp.clear()
        self._pos.append(xl)
        self._inp.append(_UNKNOWN if user is None else _floats(user, INPUT_DIM))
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
        return np.array(self._pos, dtype=np.float64).reshape(-1, 3)

    def inputs(self) -> np.ndarray:
        """The input frames ``(n, 4)`` of the kept positions, oldest first (a new array)."""
        return np.array(self._inp, dtype=np.float64).reshape(-1, INPUT_DIM)

    def flat_positions(self) -> list[float]:
        """:meth:`positions` as a flat list of floats (row-major)."""
        return [v for p in self._pos for v in p]

    def flat_inputs(self) -> list[float]:
        """:meth:`inputs` as a flat list of floats (row-major)."""
        return [v for u in self._inp for v in u]


def _floats(a, n: int) -> list[float]:
    """``a`` as ``n`` Python floats (a float64 array or list in one call)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,):
        return a.tolist()
    return np.asarray(a, dtype=np.float64).reshape(n).tolist()
