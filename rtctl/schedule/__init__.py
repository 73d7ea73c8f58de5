"""How one RT prediction's model work is spread over control steps: the schedules.

A schedule is started on the step of a history sample, does a bounded share of the work on
each step after (:meth:`Schedule.advance`), and hands back the prediction's :class:`Effect` on
the step it is due, :attr:`Schedule.pipeline_steps` after the sample. The belief
(:class:`rtctl.belief.RTBelief`) only turns an effect into beliefs. Three schedules, chosen by
``ControllerConfig.split`` (:func:`make_schedule`):

==================================  =========================================================
:class:`~rtctl.schedule.coarse.CoarseSchedule`  the fine units grouped: the encoder on the
                                                sample's step, one decoder part per step, the
                                                goal map whole on the last (below 500 Hz)
:class:`~rtctl.schedule.fine.FineSchedule`      one unit per step (:mod:`rtctl.fine`)
:class:`~rtctl.schedule.worker.WorkerSchedule`  the units in a child process, the fine schedule
                                                as its backstop on this thread
==================================  =========================================================

All three run the same units (:func:`rtctl.fine.fine_units`), so a prediction's numbers are
the same bits whichever ran it; only the step it takes effect on differs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rtctl.schedule.base import Effect, Schedule, effect_of
from rtctl.schedule.coarse import CoarseSchedule
from rtctl.schedule.fine import FineSchedule
from rtctl.schedule.worker import WorkerSchedule

if TYPE_CHECKING:
    from rtctl.config import ControllerConfig
    from rtctl.predictor import Predictor

__all__ = [
    "CoarseSchedule", "Effect", "FineSchedule", "Schedule", "WorkerSchedule", "effect_of",
    "make_schedule",
]  # fmt: skip


def make_schedule(predictor: Predictor, cfg: ControllerConfig) -> Schedule:
    """The schedule ``cfg.split`` asks for (``"auto"``: fine from 500 Hz, coarse below)."""
    if cfg.split == "worker":
        return WorkerSchedule(predictor, cfg)
    if cfg.fine_split:
        return FineSchedule(predictor, cfg)
    return CoarseSchedule(predictor, cfg)
