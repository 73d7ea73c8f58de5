"""Bounds for benchmarks: a belief's goal probabilities replaced by the best and the worst a
belief can give, so that any belief under the same law lies between them.

:class:`OracleBelief` (the goal the user really reaches for, certain) and
:class:`UniformBelief` (every goal equally likely) wrap a :class:`rtctl.belief.GoalBelief`: the
inner belief runs as usual (its prediction and point count still feed the law, e.g. RT's
trajectory field); only the probabilities the law reads are replaced.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rtctl.belief import GoalBelief


class _Bound:
    """A bound for benchmarks: the ``inner`` belief runs as usual (its prediction and point
    count feed the law), but the goal probabilities the law sees are replaced."""

    def __init__(self, inner: GoalBelief) -> None:
        self.inner = inner
        self.goals = np.zeros((0, 3))
        self.probs: np.ndarray | None = None
        self.prediction: np.ndarray | None = None
        self.prediction_cov: np.ndarray | None = None
        self.n_pred = 0

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        self.inner.reset(x0, goals)
        self.goals = np.asarray(goals, dtype=np.float64).reshape(-1, 3)
        self._sync()

    def set_goals(self, goals: np.ndarray) -> None:
        self.inner.set_goals(goals)
        self.goals = np.asarray(goals, dtype=np.float64).reshape(-1, 3)
        self._sync()

    def step(self, x, v_u, active, tick, sampled, history) -> None:
        self.inner.step(x, v_u, active, tick, sampled, history)
        self._sync()

    def _sync(self) -> None:
        self.prediction, self.n_pred = self.inner.prediction, self.inner.n_pred
        self.prediction_cov = getattr(self.inner, "prediction_cov", None)
        self.probs = self._probs()

    def _probs(self) -> np.ndarray | None:
        raise NotImplementedError


class UniformBelief(_Bound):
    """The lower bound of a belief: every goal equally likely (``1 / G`` each), whatever the
    user does; the ``inner`` belief's prediction still feeds the law (RT's trajectory field)."""

    def _probs(self) -> np.ndarray | None:
        n = len(self.goals)
        return np.full(n, 1.0 / n) if n else None


class OracleBelief(_Bound):
    """The upper bound of a belief: the goal the user really reaches for, certain.

    ``intent()`` returns that goal's position ``(3,)`` [m] (or None while unknown, e.g. before
    the first trial: then uniform); the probabilities are one-hot on the nearest of the
    current goals, re-read every step, so a change of mind is known the moment it happens. The
    ``inner`` belief's prediction still feeds the law."""

    def __init__(self, inner: GoalBelief, intent: Callable[[], np.ndarray | None]) -> None:
        self.intent = intent
        super().__init__(inner)

    def _probs(self) -> np.ndarray | None:
        n = len(self.goals)
        if not n:
            return None
        g = self.intent()
        if g is None:
            return np.full(n, 1.0 / n)
        d = self.goals - np.asarray(g, dtype=np.float64).reshape(3)
        p = np.zeros(n)
        p[int(np.argmin(np.einsum("ij,ij->i", d, d)))] = 1.0
        return p
