"""Bounds for benchmarks: a belief's goal probabilities replaced by the best and the worst a
belief can give, so that any belief under the same law lies between them; and its trajectory
replaced by physics, so that what the learned model adds can be measured.

:class:`OracleBelief` (the goal the user really reaches for, certain) and
:class:`UniformBelief` (every goal equally likely) wrap a :class:`rtctl.belief.GoalBelief`: the
inner belief runs as usual (its prediction and point count still feed the law, e.g. RT's
trajectory field); only the probabilities the law reads are replaced.
:class:`ConstantVelocityPath` does the converse: the inner belief's probabilities feed the law,
its most-likely trajectory is a constant-velocity extrapolation of the history (the paper's CV
baseline, :func:`constant_velocity_path`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from hil.run.config import RunConfig
from rtctl.belief import make_belief
from rtctl.belief_filter import FilterBelief
from rtctl.features import MODEL_DT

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
        self.prediction_cov = self.inner.prediction_cov
        self.probs = self._probs()

    @property
    def work(self) -> str:
        """What the inner belief's step ran of its model work."""
        return self.inner.work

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


#: Points of a constant-velocity path where no model says how many (the shipped models'
#: ``decode_steps``: 3 s at the model's 0.1 s).
CV_STEPS = 30


def constant_velocity_path(
    positions: np.ndarray, steps: int, plane_height: float, dt: float = MODEL_DT
) -> tuple[np.ndarray, int]:
    """The paper's constant-velocity baseline as a most-likely trajectory: from the latest of
    the history's ``positions (n, 3) [m]`` (one per model step ``dt`` [s], oldest first) on,
    their last backward difference kept for ``steps`` model steps, cut as a prediction taking
    effect is (:func:`rtctl.fine.effect_values`: up to the first point at or below
    ``plane_height`` [m]). Returns the points ``(k, 3) [m]`` and ``k``."""
    p = np.asarray(positions, dtype=np.float64)
    v = (p[-1] - p[-2]) / dt
    path = p[-1] + v * (dt * np.arange(1, steps + 1))[:, None]
    n = next((i + 1 for i, z in enumerate(path[:, 2].tolist()) if z <= plane_height), steps)
    return path[:n], n


class ConstantVelocityPath:
    """A no-model bound on the trajectory: the ``inner`` belief's goal probabilities feed the
    law unchanged, its most-likely trajectory is replaced by :func:`constant_velocity_path`
    from the history, so that the law's trajectory-following field follows physics instead of
    the model.

    The path is renewed when the inner belief's prediction would take effect (its ``effects``
    count moves: everything else equal, the same steps) or, for an inner belief that runs no
    model (``effects`` absent, e.g. the motion-only filter), every ``predict_every``-th history
    sample, as a model would be run. ``steps``: the path's points (the model's
    ``decode_steps``; :data:`CV_STEPS` without one); ``plane_height`` [m]: the table plane."""

    def __init__(
        self, inner: GoalBelief, predict_every: int, plane_height: float, steps: int = CV_STEPS
    ) -> None:
        self.inner, self.every, self.steps = inner, predict_every, steps
        self.plane_height = plane_height
        self.goals = np.zeros((0, 3))
        self.probs: np.ndarray | None = None
        self.prediction: np.ndarray | None = None
        self.prediction_cov: np.ndarray | None = None  # none: physics has no spread
        self.n_pred = 0
        self.effects = 0  # paths taken (the hook a filter over this belief would read)
        self._seen = 0
        self._samples = 0

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        self.inner.reset(x0, goals)
        self._restart(goals)

    def set_goals(self, goals: np.ndarray) -> None:
        self.inner.set_goals(goals)
        self._restart(goals)

    def _restart(self, goals: np.ndarray) -> None:
        self.goals = np.asarray(goals, dtype=np.float64).reshape(-1, 3)
        self.prediction, self.n_pred = None, 0
        self._seen = _model_effects(self.inner) or 0
        self._samples = 0
        self.probs = self.inner.probs

    def step(self, x, v_u, active, tick, sampled, history) -> None:
        self.inner.step(x, v_u, active, tick, sampled, history)
        self.probs = self.inner.probs
        effects = _model_effects(self.inner)
        if effects is not None:
            due = effects != self._seen
            self._seen = effects
        else:
            self._samples += bool(sampled)
            due = bool(sampled) and self._samples % self.every == 0
        if due and len(history) >= 2:
            self.prediction, self.n_pred = constant_velocity_path(
                history.positions(), self.steps, self.plane_height
            )
            self.effects += 1

    @property
    def work(self) -> str:
        """What the inner belief's step ran of its model work (the path here is numpy)."""
        return self.inner.work

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if close is not None:
            close()


def _model_effects(belief) -> int | None:
    """How many predictions have taken effect in ``belief`` or the beliefs it wraps (its
    ``inner`` chain; :attr:`rtctl.belief.RTBelief.effects`), ``None`` where none runs a model."""
    while belief is not None:
        effects = getattr(belief, "effects", None)
        if effects is not None:
            return int(effects)
        belief = getattr(belief, "inner", None)
    return None


def bound_belief(cfg: RunConfig, rig: Any) -> GoalBelief | None:
    """The benchmark bound ``cfg.belief`` asks for, wrapping the mode's own belief (None:
    the controller builds its own); ``rig``: what holds the operator node (``rig.operator``,
    read while the run goes on). The oracle reads the operator's current goal every step,
    so it knows a change of mind the moment the operator makes it. ``"cv"`` and ``"nomodel"``
    (mode ``"rt"``) are the no-model bounds: the law's trajectory from physics
    (:class:`hil.run.bounds.ConstantVelocityPath`), over the mode's belief or over the
    motion-only filter (no model loaded). ``"oracle-cv"`` is both an oracle and a no-model
    bound: the oracle's probabilities over the mode's belief with its trajectory from
    physics, so ``rt-oracle`` minus it is what the learned path adds once the goal is
    known."""
    if cfg.belief == "own":
        return None
    ccfg = cfg.controller_config()
    goals = np.asarray(ccfg.goals, dtype=float).reshape(-1, 3)
    plane = ccfg.goal.plane_height
    if cfg.belief == "nomodel":  # no ONNX at all: the motion-only filter, a physics path
        motion = FilterBelief(ccfg.belief_filter, goals, None)
        return ConstantVelocityPath(motion, ccfg.predict_every, plane)
    inner = make_belief(ccfg, goals)
    if cfg.belief in ("cv", "oracle-cv"):  # the learned trajectory replaced by physics
        rt = getattr(inner, "inner", inner)  # the filter's RT belief, or RT's own
        model = getattr(rt, "predictor", None)
        inner = ConstantVelocityPath(
            inner, ccfg.predict_every, plane, model.decode_steps if model else CV_STEPS
        )
        if cfg.belief == "cv":
            return inner
    if cfg.belief == "uniform":
        return UniformBelief(inner)

    def intent():
        op = None if rig.operator is None else rig.operator.op
        return getattr(op, "goal", None) if op is not None and rig.operator.active else None

    return OracleBelief(inner, intent)
