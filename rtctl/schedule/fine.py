"""The fine schedule: one unit of the prediction's work per step (from 500 Hz)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rtctl.fine import cell_units, fine_units, run_unit, unit_count
from rtctl.graph import decode_job_parts
from rtctl.schedule.base import Effect, Schedule

if TYPE_CHECKING:
    from collections.abc import Generator

    from rtctl.config import ControllerConfig
    from rtctl.fine import PredictionResult
    from rtctl.history import HistoryBuffer
    from rtctl.predictor import Predictor


class FineSchedule(Schedule):
    """:func:`rtctl.fine.fine_units`, one per step from the step after the sample; the last
    one takes effect, :attr:`units_per_prediction` steps after the sample. The units are cells
    (:attr:`cells`) for a graph with the per-cell parts where they fit between two predictions;
    else the encoder is one unit, two for a graph without goal inputs (its model states, then
    its graph call), and the decoder one GRU chunk per unit."""

    kind = "fine"

    def __init__(self, predictor: Predictor, cfg: ControllerConfig) -> None:
        super().__init__(predictor, cfg)
        #: the encoder in two units (its model states, its graph call) for a graph without
        #: goal inputs, where Predictor.encode is exactly those two
        self.split_encoder = not predictor.goal_input
        spacing = cfg.predict_every * cfg.steps_per_tick
        cells = cell_units(predictor)
        #: the units are the graph's cell parts (rtctl.jobs: no call more than one recurrent
        #: step), where it has them and a prediction's units fit between two predictions
        self.cells = bool(cells) and unit_count(cfg, 0, False, cells) < spacing
        #: decoder units of one prediction: with cells its start, one GRU step each, its heads;
        #: else one GRU chunk each, the first with the start, the last with the heads
        self.decode_parts = (
            predictor.decode_steps + 1
            if self.cells
            else decode_job_parts(predictor.decode_chunks, predictor.decode_steps)
        )
        self.units_per_prediction = unit_count(
            cfg, self.decode_parts, self.split_encoder, cells * self.cells
        )
        self.pipeline_steps = self.units_per_prediction
        self._units: Generator[str, None, PredictionResult] | None = None

    def units(self, positions: np.ndarray, inputs: np.ndarray | None, goals: np.ndarray):
        """The units of one prediction from this history (:func:`rtctl.fine.fine_units`)."""
        return fine_units(
            self.predictor, positions, inputs, goals, self.cfg, self.decode_parts,
            self.split_encoder, cells=self.cells,
        )  # fmt: skip

    def start(self, history: HistoryBuffer, goals: np.ndarray) -> str:
        p = self.predictor
        self._goals = goals
        self._units = self.units(
            history.positions(), history.inputs() if p.user_input else None, goals
        )
        self.busy = True
        return ""

    def advance(self) -> tuple[str, Effect | None]:
        assert self._units is not None
        kind, res = run_unit(self._units)
        if res is None:
            return kind, None
        self._units, self.busy = None, False
        return kind, self._effect(res)

    def cancel(self, goals: np.ndarray) -> None:
        super().cancel(goals)
        self._units = None
