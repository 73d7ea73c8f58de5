"""The worker schedule: the prediction in a child process, the fine schedule as its backstop.

The step after the history sample takes the request (floats), the next hands it over
(:class:`rtctl.offload.PredictionWorker`, its wire format :mod:`rtctl.offload_wire`); the
child runs :func:`rtctl.fine.fine_units` whole. The reply is looked for when the backstop would
start (:attr:`units_per_prediction` steps before the due step) and taken in light steps, one
each: copied and checked (``"reply"``), its fast part unpacked (``"unpack"``;
:func:`rtctl.offload.unpack_fast`), in effect on the due step (``"effect"``). Where it is not
back by then, this thread runs the fine units itself, one per step (``"backstop"``; all that
remain on the due step: ``"fallback"``), dropped if the reply comes first. The outputs are the
same either way, bit for bit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rtctl.fine import run_unit
from rtctl.schedule.base import Effect
from rtctl.schedule.fine import FineSchedule

if TYPE_CHECKING:
    from rtctl.config import ControllerConfig
    from rtctl.history import HistoryBuffer
    from rtctl.predictor import Predictor

#: The default delay, in the fine schedule's steps (:attr:`FineSchedule.units_per_prediction`):
#: the child has ``WORKER_DELAY_UNITS - 1`` times the fine schedule's steps before the backstop
#: starts (measured: results/latency/bench_step_1000_worker*.json, docs/realtime.md)
WORKER_DELAY_UNITS = 3


class WorkerSchedule(FineSchedule):
    """``split="worker"`` (module doc); its fine units are the backstop."""

    kind = "worker"

    def __init__(self, predictor: Predictor, cfg: ControllerConfig) -> None:
        super().__init__(predictor, cfg)
        spacing = cfg.predict_every * cfg.steps_per_tick
        d = cfg.worker_delay_steps
        self.pipeline_steps = (
            min(WORKER_DELAY_UNITS * self.units_per_prediction, spacing - 1) if d is None else d
        )
        from rtctl.offload import PredictionWorker

        self.worker = PredictionWorker(
            predictor.path, cfg, self.decode_parts, self.split_encoder, self.cells
        )
        self.ticket = 0
        self._phase = ""  # "request", "submit", then "await" until the due step
        self._history: HistoryBuffer | None = None
        self._request: tuple | None = None  # (H, positions, inputs) as floats
        self._got: tuple | None = None  # ("raw", a reply's checked copy) | ("effect", Effect)
        self._due = 0  # steps until the prediction in flight is due
        self._gflat: list[float] = []

    @property
    def awaiting(self) -> bool:
        """The request is handed over and its reply not yet in effect."""
        return self._phase == "await"

    def start(self, history: HistoryBuffer, goals: np.ndarray) -> str:
        self._goals, self._history = goals, history
        self._phase, self.busy = "request", True
        return ""

    def advance(self) -> tuple[str, Effect | None]:
        if self._phase == "request":  # the step after the sample: the request, as floats
            assert self._history is not None
            pos = self._history.flat_positions()  # arrays only if the backstop needs them
            inp = self._history.flat_inputs() if self.predictor.user_input else []
            self._request, self._history = (len(pos) // 3, pos, inp), None
            self._due, self._phase = self.pipeline_steps - 1, "submit"
            return "request", None
        if self._phase == "submit":  # the next: the hand-over
            assert self._request is not None
            h, pos, inp = self._request
            self.ticket += 1
            assert self.worker is not None
            g = len(self._goals)
            self.worker.submit(self.ticket, h, len(inp) // h, g, pos + inp + self._gflat)
            self._due, self._phase = self._due - 1, "await"
            return "submit", None
        self._due -= 1
        return self._await()

    def _await(self) -> tuple[str, Effect | None]:
        w, work, got = self.worker, "", self._got
        assert w is not None
        if got is not None and got[0] == "raw" and self._due > 0:
            self._got, work = ("effect", self._unpack(got[1])), "unpack"
        elif got is None:
            starting = self._units is None and self._due < self.units_per_prediction
            raw = None
            if starting:  # not back in time? counted, after the configured wait
                raw = w.take_raw(self.ticket, self.cfg.worker_wait_s)
            elif self._units is not None and self._due >= 3:  # a look, no system call
                raw = w.take_raw(self.ticket, 0.0, count_late=False)
            if raw is not None:  # back: a backstop running is dropped
                self._got, self._units, work = ("raw", raw), None, "reply"
            elif starting:  # the backstop, from here to the due step
                assert self._request is not None
                h, pos, inp = self._request
                self._units = self.units(
                    np.array(pos).reshape(h, 3),
                    np.array(inp).reshape(h, -1) if inp else None,
                    self._goals,
                )
        if self._units is not None:  # a backstop unit (all that remain: the due step)
            res, ran = None, 0
            while res is None:
                res, ran = run_unit(self._units)[1], ran + 1
                if self._due > 0:
                    break
            # one unit on a step is the backstop; all that remain at once, on the due step
            work = "backstop" if ran == 1 else "fallback"
            if res is not None:
                self._got, self._units = ("effect", self._effect(res)), None
        if self._due > 0:
            return work, None
        got = self._got
        assert got is not None
        # taken too late for a step of its own (a delay this short): unpacked here
        effect = got[1] if got[0] == "effect" else self._unpack(got[1])
        self._got, self._request, self._phase, self.busy = None, None, "", False
        return (work if work in ("backstop", "fallback") else "effect"), effect

    @staticmethod
    def _unpack(data: bytearray) -> Effect:
        """A reply's fast part (the child computed :func:`rtctl.fine.effect_values`); the goal
        map's other fields stay packed until read."""
        from rtctl.offload import unpack_fast

        probs, learned, pred, cov, n, full = unpack_fast(data)
        return Effect(full, probs, learned, pred, cov, n, None)

    def cancel(self, goals: np.ndarray) -> None:
        super().cancel(goals)  # an in-flight reply is dropped by its ticket
        self._phase, self._request, self._got, self._history = "", None, None, None
        self._gflat = np.asarray(goals, np.float64).reshape(-1).tolist()  # the hand-over's

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
