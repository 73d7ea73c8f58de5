"""Goal beliefs: what the controller believes the user is reaching for.

:class:`rtctl.Controller` talks to its belief only through the small :class:`GoalBelief`
protocol, so a new belief plugs in without touching ``Controller.step()``:

* :meth:`~GoalBelief.reset` and :meth:`~GoalBelief.set_goals` between steps;
* :meth:`~GoalBelief.step` once per control step, after the step's history sample, with the
  grasp point, the user's velocity and whether this step is a model tick (0.1 s) and whether it
  added a history sample; the belief does its (bounded) share of work there;
* :attr:`~GoalBelief.probs` (``(G,)`` or None), :attr:`~GoalBelief.prediction` (the latest
  most-likely trajectory ``(N, 3)`` [m] or None) and :attr:`~GoalBelief.n_pred` (its point
  count, the RT law's ``N_pred``) are read every step.

The shipped beliefs also keep ``prediction_cov``: the ``(N, 3, 3)`` [m^2] position covariances
of :attr:`~GoalBelief.prediction`'s points (None without one; read-only, for views and logs:
the controller never reads it, and keeping it costs no work on the step).

Shipped beliefs: :class:`RTBelief` (the Robot Trajectron's staged pipeline: encoder, decoder
parts, table-plane goal inference), :class:`MaxEntBelief` (MaxEnt IOC from the user's commands)
and :class:`NoBelief` (teleop). :func:`make_belief` builds the one a
:class:`~rtctl.config.ControllerConfig` asks for. For benchmarks, :mod:`hil.run.bounds` wraps a
belief and replaces only its goal probabilities (the true goal, certain; every goal equally
likely): the bounds any belief under the same law lies between.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from rtctl.errors import ConfigError
from rtctl.goals import GoalEstimate, fuse_step, prepare
from rtctl.history import HistoryBuffer
from rtctl.intent import MaxEntPredictor
from rtctl.schedule import Effect, Schedule, make_schedule

if TYPE_CHECKING:
    from rtctl.config import ControllerConfig
    from rtctl.predictor import Predictor


class GoalBelief(Protocol):
    """The controller's view of a goal belief (module docstring)."""

    probs: np.ndarray | None
    prediction: np.ndarray | None
    #: ``(N, 3, 3)`` [m^2] the prediction's position covariances, or None
    prediction_cov: np.ndarray | None
    n_pred: int

    @property
    def work(self) -> str:
        """What model work the last step ran (``""``: none; :attr:`RTBelief.work`)."""

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        """A new reach from grasp point ``x0 (3,)`` [m] toward ``goals (G, 3)`` [m]."""

    def set_goals(self, goals: np.ndarray) -> None:
        """The objects changed between steps; the belief restarts over ``goals (G, 3)``."""

    def step(
        self, x: np.ndarray, v_u: np.ndarray, active: bool, tick: bool, sampled: bool,
        history: HistoryBuffer,
    ) -> None:  # fmt: skip
        """One control step at grasp point ``x (3,)`` [m] with user velocity ``v_u (3,)``
        [m/s]; ``tick``: a model step (0.1 s) starts here; ``sampled``: ``history`` got a
        sample on this step."""


class NoBelief:
    """Teleop: no belief, no prediction."""

    probs: np.ndarray | None = None
    prediction: np.ndarray | None = None
    prediction_cov: np.ndarray | None = None
    n_pred = 0
    work = ""

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        pass

    def set_goals(self, goals: np.ndarray) -> None:
        pass

    def step(self, x, v_u, active, tick, sampled, history) -> None:
        pass


class MaxEntBelief:
    """MaxEnt IOC (:class:`rtctl.intent.MaxEntPredictor`), updated on every model tick while
    the user presses. ``probs`` is normalised over the goals."""

    prediction: np.ndarray | None = None
    prediction_cov: np.ndarray | None = None
    n_pred = 0
    work = ""

    def __init__(self, goals: np.ndarray, cfg: ControllerConfig) -> None:
        self.maxent = MaxEntPredictor(goals, cfg.maxent)
        self.probs: np.ndarray | None = self.maxent.probs

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        self.maxent.reset(x0)
        self.probs = self.maxent.probs

    def set_goals(self, goals: np.ndarray) -> None:
        self.maxent.set_goals(goals)
        self.probs = self.maxent.probs

    def step(self, x, v_u, active, tick, sampled, history) -> None:
        if tick and active:
            self.probs = self.maxent.update(x, v_u)


class RTBelief:
    """The Robot Trajectron's belief: a prediction from every ``predict_every``-th history
    sample, its model work spread over the steps after by a schedule
    (:mod:`rtctl.schedule`: coarse below 500 Hz, fine from 500 Hz, or a worker process), its
    goal map and most-likely trajectory taking effect on the schedule's due step. Before the
    first prediction the belief is the authors' initial ``0.01 / G`` per goal; a lone goal is
    certain (``probs == [1]``) throughout.

    Raises:
        ConfigError: the schedule's steps do not fit between two predictions.
    """

    def __init__(self, predictor: Predictor, goals: np.ndarray, cfg: ControllerConfig) -> None:
        self.predictor, self.cfg, self.goals = predictor, cfg, goals
        #: what this step ran of a prediction's work (:attr:`rtctl.StepOutput.work`)
        self.work = ""
        #: predictions that have taken effect (the hook of :mod:`rtctl.belief_filter`)
        self.effects = 0
        self._estimate: Any = None  # GoalEstimate, or a worker reply's bytes (see estimate)
        #: the latest goal map's probabilities over the goals (``(G,)``; ``estimate.probs``)
        self.map_probs: np.ndarray | None = None
        #: a goal-aware model's posterior over the goals (``(G,)``, from the encoding of the
        #: latest prediction to take effect; ``None``: the model reads no goals)
        self.learned: np.ndarray | None = None
        #: how the model work is spread over steps (:mod:`rtctl.schedule`)
        self.schedule: Schedule = make_schedule(predictor, cfg)
        spacing = cfg.predict_every * cfg.steps_per_tick
        if self.schedule.kind != "coarse" and self.schedule.pipeline_steps >= spacing:
            self.schedule.close()
            raise ConfigError(
                f"ControllerConfig.split={cfg.split!r}: a prediction's "
                f"{self.schedule.pipeline_steps + 1} steps do not fit in the {spacing} between "
                f"predictions at {cfg.rate_hz} Hz (raise goal_rows, or use split='coarse')"
            )
        self.reset(np.zeros(3), goals)

    @property
    def pipeline_steps(self) -> int:
        """Steps from the history sample to the step its prediction takes effect on."""
        return self.schedule.pipeline_steps

    @property
    def units_per_prediction(self) -> int:
        """The fine units of one prediction (0 for the coarse schedule)."""
        return self.schedule.units_per_prediction

    @property
    def decode_parts(self) -> int:
        """The decoder's parts of one prediction (0 for the coarse schedule: ``cfg``'s)."""
        return 0 if self.schedule.kind == "coarse" else self.schedule.decode_parts

    @property
    def worker(self) -> Any:
        """The prediction process of ``split="worker"`` (:mod:`rtctl.offload`), or None."""
        return self.schedule.worker

    def close(self) -> None:
        """Stop the prediction process of ``split="worker"`` (idempotent; nothing otherwise)."""
        self.schedule.close()

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        self.goals = goals
        self.schedule.cancel(goals)
        self.learned = None
        self.decoded: Any = None
        self.prediction: np.ndarray | None = None
        self.prediction_cov: np.ndarray | None = None
        self.n_pred = 0
        self._restart()

    def set_goals(self, goals: np.ndarray) -> None:
        self.goals = goals
        prepare(goals, self.cfg.goal)
        self.schedule.cancel(goals)  # a prediction in flight over the old goals: dropped
        self._restart()

    def _restart(self) -> None:
        n = len(self.goals)
        self._log_b = np.zeros(n)
        # the authors' initial belief; a lone goal is certain (their grid score of one object
        # is ~0.18, so w_g stayed near its floor on every 4th trial)
        self.probs: np.ndarray | None = np.ones(1) if n == 1 else np.full(n, 0.01 / n)

    def step(self, x, v_u, active, tick, sampled, history: HistoryBuffer) -> None:
        cfg, sch = self.cfg, self.schedule
        work = ""
        if sch.busy:
            work, effect = sch.advance()
            if effect is not None:
                self._take(effect)
        if (
            sampled
            and (history.samples - 1) % cfg.predict_every == 0
            and history.ready
            and not sch.busy
        ):
            work = sch.start(history, self.goals) or work
        self.work = work

    @property
    def estimate(self) -> GoalEstimate | None:
        """The latest goal map (:class:`rtctl.goals.GoalEstimate`; None before the first)."""
        e = self._estimate
        if e is not None and not isinstance(e, GoalEstimate):  # a reply's, unpacked when read
            from rtctl.offload import unpack

            e = self._estimate = unpack(np.frombuffer(e, np.float64)).estimate
        return e

    def _take(self, e: Effect) -> None:
        """A prediction takes effect: its goal map, fused into the belief where
        ``cfg.goal_fusion`` asks (the fusion reads ``_log_b``, which only this changes)."""
        if len(self.goals) == 1:
            probs = np.ones(1)
        elif self.cfg.goal_fusion is None:
            probs = e.map_probs
        else:
            self._log_b, probs = fuse_step(self._log_b, e.map_probs, self.cfg.goal_fusion)
        self._estimate, self.map_probs, self.learned, self.probs = (
            e.estimate, e.map_probs, e.learned, probs,
        )  # fmt: skip
        self.prediction, self.prediction_cov, self.n_pred = e.prediction, e.prediction_cov, e.n
        #: the decoded modes of the prediction in effect (:class:`rtctl.predictor.Prediction`;
        #: None from a worker's reply): for studies that map the same prediction otherwise
        self.decoded = e.decoded
        self.effects += 1


def make_belief(cfg: ControllerConfig, goals: np.ndarray) -> GoalBelief:
    """The belief of ``cfg.mode``: RT (loads ``cfg.model``), MaxEnt, or none (teleop); with
    ``cfg.belief == "filter"`` the recursive Bayes filter of :mod:`rtctl.belief_filter` (in mode
    ``"rt"`` over RT's staged goal maps and the user's motion, in mode ``"maxent"`` over the
    motion only).

    Raises:
        ConfigError: the model file is unreadable or contradicts the model facts.
    """
    if cfg.mode == "rt":
        from rtctl.predictor import Predictor

        rt = RTBelief(Predictor(cfg.model, gate=cfg.path_gate), goals, cfg)  # type: ignore[arg-type]
        if cfg.goal_belief == "filter":
            from rtctl.belief_filter import FilterBelief

            return FilterBelief(cfg.belief_filter, goals, rt)
        return rt
    if cfg.mode == "maxent" and cfg.goal_belief == "filter":
        from rtctl.belief_filter import FilterBelief

        return FilterBelief(cfg.belief_filter, goals, None)
    if cfg.mode == "maxent":
        return MaxEntBelief(goals, cfg)
    return NoBelief()
