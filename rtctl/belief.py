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
:class:`~rtctl.config.ControllerConfig` asks for. For benchmarks, :mod:`rtctl.bounds` wraps a
belief and replaces only its goal probabilities (the true goal, certain; every goal equally
likely): the bounds any belief under the same law lies between.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from rtctl.errors import ConfigError
from rtctl.fine import PredictionResult, effect_values, fine_units, run_unit, unit_count
from rtctl.goals import GoalEstimate, GoalJob, fuse_step, goals_from_prediction, prepare
from rtctl.history import HistoryBuffer
from rtctl.intent import MaxEntPredictor

if TYPE_CHECKING:
    from rtctl.config import ControllerConfig
    from rtctl.predictor import DecodeJob, Encoding, Prediction, Predictor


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


#: ``split="worker"``'s default delay, in the fine split's steps
#: (:attr:`RTBelief.units_per_prediction`): the child has ``WORKER_DELAY_UNITS - 1`` times
#: the fine split's steps before the backstop
#: starts (measured: results/latency/bench_step_1000_worker*.json, README "Measured")
WORKER_DELAY_UNITS = 3


class RTBelief:
    """The Robot Trajectron's belief, as a pipeline spread over consecutive control steps.

    Every ``predict_every`` history samples (with at least ``MIN_HISTORY`` positions and no
    prediction in flight) a prediction starts. With the coarse split (``cfg.split``, the
    default below 500 Hz): the encoder on that step, the decoder's parts
    (:meth:`rtctl.Predictor.decode_job`, ``decode_parts`` chunks of GRU steps) on the next
    ones, goal inference on the step after, when the new belief and most-likely trajectory take
    effect. With the fine split (1 kHz): the encoder on the steps after the sample (its model
    states, then its graph call: one step for a graph with goal inputs), then one
    GRU chunk per step (:attr:`decode_parts` = as many as the model's ``decode_chunk``
    allows), then :class:`rtctl.goals.GoalJob`'s parts, the last one taking effect
    (:attr:`pipeline_steps` steps after the sample in all). So no step carries more than one
    bounded share of the model work. Before the first prediction the belief is the authors'
    initial ``0.01 / G`` per goal; a lone goal is certain (``probs == [1]``) throughout.

    Raises:
        ConfigError: the fine split's steps do not fit between two predictions.
    """

    _WORK = ("", "decode", "goals")

    def __init__(self, predictor: Predictor, goals: np.ndarray, cfg: ControllerConfig) -> None:
        self.predictor = predictor
        self.work = ""
        self.cfg = cfg
        self.goals = goals
        # the hook of rtctl.belief_filter: the latest goal map and how many have taken effect
        self.effects = 0
        self._estimate: Any = None  # GoalEstimate, or a worker reply's bytes (see estimate)
        #: the latest goal map's probabilities over the goals (``(G,)``; ``estimate.probs``)
        self.map_probs: np.ndarray | None = None
        #: a goal-aware model's posterior over the goals (``(G,)``, from the encoding of the
        #: latest prediction to take effect; ``None``: the model reads no goals)
        self.learned: np.ndarray | None = None
        self.fine = cfg.fine_split
        #: ``split="worker"``: the fine split's work in a child process (:mod:`rtctl.offload`),
        #: taking effect on the fine split's step; the steps between carry none of it
        self.offload = cfg.split == "worker"
        fine = self.fine or self.offload
        chunks = -(-(predictor.decode_steps - 1) // predictor.decode_chunk)
        #: decoder parts of one prediction (fine split: one GRU chunk each, the first with the
        #: decoder's start, the last with its output heads)
        self.decode_parts = min(predictor.decode_steps, chunks + 1) if fine else 0
        # the fine split's encoder in two steps, the model states (numpy) and the graph call,
        # where Predictor.encode is exactly those two (a graph without goal inputs)
        self._split_encoder = fine and not getattr(predictor, "goal_input", False)
        #: the fine split's units of one prediction (:func:`rtctl.fine.unit_count`)
        self.units_per_prediction = (
            unit_count(cfg, self.decode_parts, self._split_encoder) if fine else 0
        )
        #: steps from the history sample to the step the prediction takes effect on
        self.pipeline_steps = self.units_per_prediction if fine else cfg.decode_parts + 1
        spacing = cfg.predict_every * cfg.steps_per_tick
        if self.offload:  # the child's slack before the backstop, then the backstop's steps
            d = cfg.worker_delay_steps
            self.pipeline_steps = (
                min(WORKER_DELAY_UNITS * self.units_per_prediction, spacing - 1) if d is None else d
            )
        if fine and self.pipeline_steps >= spacing:
            raise ConfigError(
                f"ControllerConfig.split={cfg.split!r}: a prediction's "
                f"{self.pipeline_steps + 1} steps do not fit in the {spacing} between "
                f"predictions at {cfg.rate_hz} Hz (raise goal_rows, or use split='coarse')"
            )
        self.worker = None
        if self.offload:
            from rtctl.offload import PredictionWorker

            self.worker = PredictionWorker(
                predictor.path, cfg, self.decode_parts, self._split_encoder
            )
        self._ticket = 0
        #: the in-flight prediction's inputs (``split="worker"``): the due step's own
        #: computation when the child's reply is not back
        self._request: tuple | None = None
        self._due = 0  # steps until the in-flight prediction is due (split="worker")
        self.reset(np.zeros(3), goals)

    def close(self) -> None:
        """Stop the prediction process of ``split="worker"`` (idempotent; nothing otherwise)."""
        if self.worker is not None:
            self.worker.close()

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        self.goals = goals
        self._stage = 0
        self._request = None  # an in-flight reply is dropped by its ticket
        #: split="worker": the reply taken so far, ``(phase, value)``: ``"raw"`` (its checked
        #: copy) or ``"staged"`` (what taking effect sets; also the backstop's), or None
        self._got: tuple | None = None
        self._enc: Encoding | None = None
        self.learned = None
        self._job: DecodeJob | None = None
        self._goal_job: GoalJob | None = None
        self._work_units: Any = None  # the fine split's units in progress (rtctl.fine)
        self._pred: Prediction | None = None
        self.prediction: np.ndarray | None = None
        self.prediction_cov: np.ndarray | None = None
        self.n_pred = 0
        self._restart()

    def set_goals(self, goals: np.ndarray) -> None:
        self.goals = goals
        prepare(goals, self.cfg.goal)
        if self.fine or self.offload:  # a prediction in flight over the old goals: dropped
            self._stage, self._request, self._work_units = 0, None, None
            self._got = None
        self._restart()

    def _restart(self) -> None:
        n = len(self.goals)
        self._gflat = np.asarray(self.goals, np.float64).reshape(-1).tolist()  # the hand-over's
        self._log_b = np.zeros(n)
        # the authors' initial belief; a lone goal is certain (their grid score of one object
        # is ~0.18, so w_g stayed near its floor on every 4th trial: issue 14, defect 3)
        self.probs: np.ndarray | None = np.ones(1) if n == 1 else np.full(n, 0.01 / n)

    def step(self, x, v_u, active, tick, sampled, history: HistoryBuffer) -> None:
        #: what this step did of a prediction's work (for benchmarks and logs): "" (none),
        #: "states" (the fine split's encoder states), "encode", "decode" (a decoder part) or
        #: "goals" (goal inference or a part of it)
        if self.offload:
            self._step_worker(sampled, history)
            return
        if self.fine:
            self._step_fine(sampled, history)
            return
        self.work = self._WORK[self._stage]
        cfg, p = self.cfg, self.predictor
        if self._stage == 1:  # the decoder's parts on the steps after the encoder
            if self._job is None:
                assert self._enc is not None
                self._pred = p.decode(self._enc, cfg.goal_modes)[0]
                self._stage = 2
            elif (done := self._job.advance()) is not None:
                self._pred, self._job = done[0], None
                self._stage = 2
        elif self._stage == 2:  # goal inference on the next one; the results take effect
            self._take_effect()
        if (
            sampled
            and (history.samples - 1) % cfg.predict_every == 0
            and history.ready
            and self._stage == 0
        ):
            self._encode(history)
            self.work = "encode"
            assert self._enc is not None
            if cfg.decode_parts > 1:
                self._job = p.decode_job(self._enc, cfg.goal_modes, cfg.decode_parts)
            self._stage = 1

    def _encode(self, history: HistoryBuffer) -> None:
        p = self.predictor
        self._enc = p.encode(
            history.positions(),
            history.inputs() if p.user_input else None,
            self.goals if p.goal_input else None,
        )

    def _units(self, positions, inputs, goals):
        """The fine split's units of one prediction (:func:`rtctl.fine.fine_units`)."""
        return fine_units(
            self.predictor, positions, inputs, goals, self.cfg, self.decode_parts,
            self._split_encoder,
        )  # fmt: skip

    def _due_now(self, sampled: bool, history: HistoryBuffer) -> bool:
        """A prediction starts from this step's history sample."""
        return (
            sampled
            and (history.samples - 1) % self.cfg.predict_every == 0
            and history.ready
            and self._stage == 0
        )

    def _step_fine(self, sampled: bool, history: HistoryBuffer) -> None:
        """The fine split: one unit of the prediction's work per step (:mod:`rtctl.fine`),
        from the step after the history sample; the last one takes effect."""
        self.work = ""
        if self._stage == 1:
            if self._work_units is None:  # the step after the sample: the history is its
                p = self.predictor
                self._work_units = self._units(
                    history.positions(), history.inputs() if p.user_input else None, self.goals
                )
            self.work, res = run_unit(self._work_units)
            if res is not None:
                self._work_units = None
                self._take_result(res)
        if self._due_now(sampled, history):
            self._stage = 1

    def _step_worker(self, sampled: bool, history: HistoryBuffer) -> None:
        """``split="worker"``: hand the prediction over on the step after its history sample,
        apply the child's reply ``pipeline_steps`` after the sample; where the reply is not
        back :attr:`units_per_prediction` steps before that, run the fine split's units here,
        one per step, the last on the due step (the backstop; dropped when the reply comes
        first).
        The outputs are the same either way (:mod:`rtctl.offload`)."""
        self.work = ""
        w = self.worker
        assert w is not None
        if self._stage == 2:  # the step after the sample: the request, as floats
            pos = history.flat_positions()  # arrays only if the backstop needs them
            inp = history.flat_inputs() if self.predictor.user_input else []
            self._request = (len(pos) // 3, pos, inp)
            self.work = "request"
            self._due = self.pipeline_steps - 1
            self._stage = 3
        elif self._stage == 3:  # the next: the hand-over
            assert self._request is not None
            h, pos, inp = self._request
            self._ticket += 1
            w.submit(self._ticket, h, len(inp) // h, len(self.goals), pos + inp + self._gflat)
            self.work = "submit"
            self._due -= 1
            self._stage = 1
        elif self._stage == 1:
            self._due -= 1
            self._worker_step(w)
        if self._due_now(sampled, history):
            self._stage = 2

    def _worker_step(self, w) -> None:
        """A step of ``split="worker"`` between the hand-over and the due step. The reply is
        looked for when the backstop would start (``units_per_prediction`` steps before the
        due step) and on the backstop's steps, then taken in light steps, one each: copied
        and checked (kind ``reply``), its fast part unpacked with what taking effect will set
        (``unpack``; :func:`rtctl.offload.unpack_fast`), applied on the due step
        (``effect``)."""
        got = self._got
        if got is not None and got[0] == "raw" and self._due > 0:
            self._got, self.work = ("staged", self._staged_reply(got[1])), "unpack"
        elif got is None:
            starting = self._work_units is None and self._due < self.units_per_prediction
            raw = None
            if starting:  # not back in time? counted, after the configured wait
                raw = w.take_raw(self._ticket, self.cfg.worker_wait_s)
            elif self._work_units is not None and self._due >= 3:  # a look, no system call
                raw = w.take_raw(self._ticket, 0.0, count_late=False)
            if raw is not None:  # back: a backstop running is dropped
                self._got, self._work_units, self.work = ("raw", raw), None, "reply"
            elif starting:  # the backstop, from here to the due step
                assert self._request is not None
                h, pos, inp = self._request
                self._work_units = self._units(
                    np.array(pos).reshape(h, 3),
                    np.array(inp).reshape(h, -1) if inp else None,
                    self.goals,
                )
        if self._work_units is not None:  # a backstop unit (all that remain: due step)
            res, ran = None, 0
            while res is None:
                res, ran = run_unit(self._work_units)[1], ran + 1
                if self._due > 0:
                    break
            # one unit on a step is the backstop; all that remain at once, on the due step
            self.work = "backstop" if ran == 1 else "fallback"
            if res is not None:
                staged = self._staged_take(
                    res.estimate, res.goal_probs, res.most_likely, res.most_likely_cov
                )
                self._got, self._work_units = ("staged", staged), None
        if self._due == 0:
            got = self._got
            assert got is not None
            # taken too late for a step of its own (a delay this short): unpacked here
            staged = got[1] if got[0] == "staged" else self._staged_reply(got[1])
            self._got, self._request = None, None
            if self.work not in ("backstop", "fallback"):
                self.work = "effect"
            self._commit(staged)

    def _take_result(self, res: PredictionResult) -> None:
        self._pred, self._enc = None, None
        self._take(res.estimate, res.goal_probs, res.most_likely, res.most_likely_cov)

    def _staged_reply(self, data: bytearray) -> tuple:
        """What taking effect will set, from a worker reply's fast part (the child computed
        :func:`rtctl.fine.effect_values`); the goal map's other fields stay packed."""
        from rtctl.offload import unpack_fast

        probs, learned, pred, cov, n, full = unpack_fast(data)
        return self._staged_probs(full, probs, learned, pred, cov, n)

    @property
    def estimate(self) -> GoalEstimate | None:
        """The latest goal map (:class:`rtctl.goals.GoalEstimate`; None before the first)."""
        e = self._estimate
        if e is not None and not isinstance(e, GoalEstimate):  # a reply's, unpacked when read
            from rtctl.offload import unpack

            e = self._estimate = unpack(np.frombuffer(e, np.float64)).estimate
        return e

    def _take_effect(self) -> None:
        assert self._pred is not None
        self._apply(goals_from_prediction(self._pred, self.goals, self.cfg.goal))

    def _apply(self, est: GoalEstimate) -> None:
        """The new goal map and the staged prediction's most-likely trajectory take effect."""
        pred = self._pred
        assert pred is not None
        best = int(np.flatnonzero(pred.mode_index == pred.best_mode)[0])
        gp = None if self._enc is None else self._enc.goal_probs
        self._take(est, gp, pred.extended_means[best], pred.extended_covs[best])

    def _take(self, est: GoalEstimate, gp, ml: np.ndarray, covs: np.ndarray) -> None:
        """A prediction takes effect: its goal map ``est``, a goal-aware model's posterior
        ``gp`` (``(1, G')`` or None), the most-likely mode's means ``ml (decode_steps, 3)`` [m]
        and covariances ``covs (decode_steps, 3, 3)`` [m^2]."""
        self._commit(self._staged_take(est, gp, ml, covs))

    def _staged_take(self, est: GoalEstimate, gp, ml: np.ndarray, covs: np.ndarray) -> tuple:
        """:meth:`_take`'s values, computed (nothing set)."""
        learned, pred, cov, n = effect_values(
            gp, ml, covs, len(self.goals), self.cfg.goal.plane_height
        )
        return self._staged_probs(est, est.probs, learned, pred, cov, n)

    def _staged_probs(self, est, map_probs, learned, pred, cov, n) -> tuple:
        """The staged values with the belief's probabilities: the fusion reads ``_log_b``,
        which only a prediction taking effect changes, and one prediction is in flight at a
        time, so it may be computed ahead of the due step."""
        log_b = self._log_b
        if len(self.goals) == 1:
            probs = np.ones(1)
        elif self.cfg.goal_fusion is None:
            probs = map_probs
        else:
            log_b, probs = fuse_step(self._log_b, map_probs, self.cfg.goal_fusion)
        return est, map_probs, learned, log_b, probs, pred, cov, n

    def _commit(self, staged: tuple) -> None:
        self._estimate, self.map_probs, self.learned, self._log_b, self.probs = staged[:5]
        self.prediction, self.prediction_cov, self.n_pred = staged[5:]
        self.effects += 1
        self._stage = 0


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

        rt = RTBelief(Predictor(cfg.model), goals, cfg)  # type: ignore[arg-type]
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
