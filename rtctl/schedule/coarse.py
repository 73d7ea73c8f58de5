"""The coarse schedule: the fine units grouped into a few steps (below 500 Hz)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rtctl.fine import fine_units, run_unit
from rtctl.graph import decode_job_parts
from rtctl.schedule.base import Effect, Schedule

if TYPE_CHECKING:
    from collections.abc import Generator

    from rtctl.config import ControllerConfig
    from rtctl.fine import PredictionResult
    from rtctl.history import HistoryBuffer
    from rtctl.predictor import Predictor


class CoarseSchedule(Schedule):
    """The encoder on the history sample's step, one decoder part (``cfg.decode_parts`` of
    them, each a chunk of GRU steps or the output heads, as many as the model's chunks allow)
    per step after it, the whole goal map on the next, where the prediction takes effect. The
    encoder is one unit here (its states and its graph call together)."""

    kind = "coarse"

    def __init__(self, predictor: Predictor, cfg: ControllerConfig) -> None:
        super().__init__(predictor, cfg)
        parts = cfg.decode_parts
        self.decode_parts = decode_job_parts(predictor.decode_chunks, parts) if parts > 1 else 1
        self.pipeline_steps = self.decode_parts + 1
        self._units: Generator[str, None, PredictionResult] | None = None
        self._decoded = 0

    def start(self, history: HistoryBuffer, goals: np.ndarray) -> str:
        p = self.predictor
        self._goals = goals
        self._units = fine_units(
            p, history.positions(), history.inputs() if p.user_input else None, goals,
            self.cfg, self.cfg.decode_parts, False, True,
        )  # fmt: skip
        self.busy, self._decoded = True, 0
        run_unit(self._units)  # the encoder
        return "encode"

    def advance(self) -> tuple[str, Effect | None]:
        assert self._units is not None
        if self._decoded < self.decode_parts:  # a decoder part
            run_unit(self._units)
            self._decoded += 1
            return "decode", None
        res = run_unit(self._units)[1]  # the goal map, whole
        assert res is not None
        self._units, self.busy = None, False
        return "goals", self._effect(res)

    def cancel(self, goals: np.ndarray) -> None:
        super().cancel(goals)
        self._units = None
