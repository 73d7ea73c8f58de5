"""One RT prediction as the fine split's bounded units of work, in one place.

``ControllerConfig(split="fine")`` runs one unit per control step; ``split="worker"`` runs
them all in a child process (:mod:`rtctl.offload`) and, when the child's reply is late, runs
them on the control thread again, one per step (the backstop). Both drive the same generator,
:func:`fine_units`, so each makes the same onnxruntime and numpy calls with the same arguments
in the same order: the same bits wherever the work ran.

Units, for a graph without goal inputs: the encoder's model states (numpy), the encoder's graph
call, then one GRU chunk per unit (the first with the decoder's start, the last with its output
heads, :meth:`rtctl.Predictor.decode_job`), then :class:`rtctl.goals.GoalJob`'s parts; a graph
with goal inputs runs its encoder as one unit (its states and goals in one call).
:func:`unit_count` says how many there are.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

import numpy as np

from rtctl.goals import GoalEstimate, GoalJob, goal_parts, goals_from_prediction


@dataclass(frozen=True)
class PredictionResult:
    """One prediction's outputs, as :meth:`rtctl.belief.RTBelief` applies them.

    Attributes:
        estimate: the goal map (:class:`rtctl.goals.GoalEstimate`).
        goal_probs: ``(1, G')`` a goal-aware model's posterior (``Encoding.goal_probs``) or None.
        most_likely: ``(decode_steps, 3)`` [m] the most-likely mode's decoded means, all steps;
        most_likely_cov: ``(decode_steps, 3, 3)`` [m^2] their covariances.
        decoded: the decoded modes (:class:`rtctl.predictor.Prediction`) the goal map was
            made from; None where it was not kept (a worker's reply).
    """

    estimate: GoalEstimate
    goal_probs: np.ndarray | None
    most_likely: np.ndarray
    most_likely_cov: np.ndarray
    decoded: Any = None


def effect_values(
    gp: np.ndarray | None, ml: np.ndarray, covs: np.ndarray, n_goals: int, plane_height: float
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, int]:
    """What a prediction taking effect sets beside its goal map: ``(learned, prediction,
    prediction_cov, n)``: a goal-aware model's posterior over the ``n_goals`` goals (``(G,)``
    float64, from ``gp (1, G')``; None without one), the most-likely means ``ml`` and
    covariances ``covs`` up to the first point at or below the plane (``n`` of them; the means
    copied, the covariances a view of the decoder's output, never written again)."""
    learned = None if gp is None else np.asarray(gp[0, :n_goals], np.float64)
    n = next((i + 1 for i, z in enumerate(ml[:, 2].tolist()) if z <= plane_height), len(ml))
    return learned, ml[:n].copy(), covs[:n], n


def unit_count(cfg, decode_parts: int, split_encoder: bool, cell_units: int = 0) -> int:
    """How many units :func:`fine_units` runs (the fine split's steps after the sample);
    ``cell_units``: the cell jobs' calls where the units are cells (:func:`cell_units`)."""
    goals = goal_parts(cfg.goal.method, cfg.goal_rows)
    if cell_units:
        return 1 + cell_units + goals
    return 1 + split_encoder + max(decode_parts, 1) + goals


def cell_units(predictor) -> int:
    """The calls of a prediction's cell jobs (:class:`rtctl.jobs.EncodeJob`,
    :class:`rtctl.jobs.StepJob`) for a graph with the per-cell parts, else 0."""
    p = predictor
    return (p.history + 2) + (p.decode_steps + 1) if p.cells else 0


def fine_units(
    predictor,
    positions: np.ndarray,
    inputs: np.ndarray | None,
    goals: np.ndarray,
    cfg,
    decode_parts: int,
    split_encoder: bool,
    whole_goals: bool = False,
    cells: bool = False,
) -> Generator[str, None, PredictionResult]:
    """The units of one prediction: each ``next()`` runs one and yields its kind (``"states"``,
    ``"encode"``, ``"decode"``, ``"goals"``); the last one returns the
    :class:`PredictionResult` (``StopIteration.value``; :func:`run_unit` unwraps it).

    Args:
        predictor: a :class:`rtctl.Predictor`.
        positions: ``(H, 3)`` [m] the history; ``inputs``: ``(H, C)`` its input frames (None
            for a model without the input); ``goals``: ``(G, 3)`` [m]. Read, never written.
        cfg: the :class:`rtctl.ControllerConfig` (``goal_modes``, ``goal``, ``goal_rows``).
        decode_parts: the decoder's parts (:attr:`rtctl.belief.RTBelief.decode_parts`);
            ``split_encoder``: the encoder in two units (a model without goal inputs);
            ``whole_goals``: the goal map as one unit (:func:`rtctl.goals.goals_from_prediction`,
            the same numbers as :class:`rtctl.goals.GoalJob`'s parts, in one call: the coarse
            schedule's);
        ``cells``: the units are cells (a graph with the per-cell parts): the model states,
            then :class:`rtctl.jobs.EncodeJob`'s calls (its head with the decoder's set-up),
            :class:`rtctl.jobs.StepJob`'s (its heads with the goal map's set-up), the goal
            map's parts; ``decode_parts`` and ``split_encoder`` are not read.
    """
    p = predictor
    inp = inputs if p.user_input else None
    if cells:
        states = p.states(positions, inp)
        yield "states"
        enc_job = p.encode_job(states[None], goals[None] if p.goal_input else None)
        while (enc := enc_job.advance()) is None:
            yield "encode"
        step_job = p.step_job(enc, cfg.goal_modes)
        yield "encode"
        while (stepped := step_job.advance()) is None:
            yield "decode"
        pred = stepped[0]
    elif split_encoder:
        states = p.states(positions, inp)
        yield "states"
        enc = p.encode_states(states[None])
    else:
        enc = p.encode(positions, inp, goals if p.goal_input else None)
    if not cells:
        job = p.decode_job(enc, cfg.goal_modes, decode_parts) if decode_parts > 1 else None
        yield "encode"
        if job is None:
            pred = p.decode(enc, cfg.goal_modes)[0]
        else:
            while (done := job.advance()) is None:
                yield "decode"
            pred = done[0]
    if whole_goals:  # the goal map in one call, on the unit after the decoder's last
        yield "decode"
        est = goals_from_prediction(pred, goals, cfg.goal)
    else:
        goal_job = GoalJob(pred, goals, cfg.goal, cfg.goal_rows)
        yield "decode"
        while (est := goal_job.advance()) is None:
            yield "goals"
    best = int(np.flatnonzero(pred.mode_index == pred.best_mode)[0])
    return PredictionResult(
        est, enc.goal_probs, pred.extended_means[best], pred.extended_covs[best], pred
    )


def run_unit(units: Generator[str, None, PredictionResult]) -> tuple[str, PredictionResult | None]:
    """Run the next unit: ``(kind, None)``, or ``("goals", result)`` for the last one."""
    try:
        return next(units), None
    except StopIteration as stop:
        return "goals", stop.value


def run_all(units: Generator[str, None, PredictionResult]) -> PredictionResult:
    """All the remaining units of :func:`fine_units` in one call (the child's work)."""
    while (res := run_unit(units)[1]) is None:
        pass
    return res
