"""What every schedule shares (:mod:`rtctl.schedule`): the :class:`Effect` a prediction has
when it takes effect, and the :class:`Schedule` base."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rtctl.fine import PredictionResult, effect_values

if TYPE_CHECKING:
    from rtctl.config import ControllerConfig
    from rtctl.history import HistoryBuffer
    from rtctl.predictor import Predictor


class Effect(NamedTuple):
    """What a prediction taking effect sets (before the belief's fusion of goal maps).

    ``estimate``: the goal map (:class:`rtctl.goals.GoalEstimate`, or a worker reply's packed
    bytes, unpacked when read); ``map_probs (G,)`` its probabilities; ``learned (G,)`` a
    goal-aware model's posterior or None; ``prediction (n, 3)`` [m] the most-likely means down
    to the table plane, ``prediction_cov (n, 3, 3)`` [m^2] their covariances, ``n`` their count;
    ``decoded`` the decoded modes (:class:`rtctl.predictor.Prediction`; None from a worker).
    """

    estimate: Any
    map_probs: np.ndarray
    learned: np.ndarray | None
    prediction: np.ndarray
    prediction_cov: np.ndarray
    n: int
    decoded: Any = None


def effect_of(res: PredictionResult, n_goals: int, plane_height: float) -> Effect:
    """The :class:`Effect` of a finished prediction (:func:`rtctl.fine.effect_values`)."""
    learned, pred, cov, n = effect_values(
        res.goal_probs, res.most_likely, res.most_likely_cov, n_goals, plane_height
    )
    return Effect(res.estimate, res.estimate.probs, learned, pred, cov, n, res.decoded)


class Schedule:
    """The base of the schedules (module doc). One prediction is in flight at a time.

    Attributes:
        kind: ``"coarse"``, ``"fine"`` or ``"worker"``.
        pipeline_steps: steps from the history sample to the step its prediction takes effect.
        units_per_prediction: the fine units of one prediction (0 for the coarse schedule).
        decode_parts: the decoder's parts of one prediction.
        worker: the child process (:class:`rtctl.offload.PredictionWorker`) or None.
    """

    kind = ""
    pipeline_steps = 0
    units_per_prediction = 0
    decode_parts = 0
    worker: Any = None

    def __init__(self, predictor: Predictor, cfg: ControllerConfig) -> None:
        self.predictor, self.cfg = predictor, cfg
        self.busy = False  # a prediction is in flight
        self._goals = np.zeros((0, 3))

    def start(self, history: HistoryBuffer, goals: np.ndarray) -> str:
        """A prediction from this step's history sample over ``goals (G, 3)`` [m]; returns what
        of it this step ran (``""``: nothing yet)."""
        raise NotImplementedError

    def advance(self) -> tuple[str, Effect | None]:
        """This step's share of the prediction in flight: ``(work, effect)``, the effect on
        the due step (None before)."""
        raise NotImplementedError

    def cancel(self, goals: np.ndarray) -> None:
        """Drop the prediction in flight (a reset, new goals); ``goals``: the goals from now."""
        self.busy = False
        self._goals = goals

    def close(self) -> None:
        """Stop what the schedule started (idempotent)."""

    def _effect(self, res: PredictionResult) -> Effect:
        return effect_of(res, len(self._goals), self.cfg.goal.plane_height)
