"""A prediction's work in bounded calls, for a fixed-rate loop that gives each of its steps a
share (:mod:`rtctl.fine`, :mod:`rtctl.schedule`): call ``advance()`` until it returns the
result, ``parts`` calls in all.

* :class:`DecodeJob`: the mean-feedback decode in chunk parts (start, chunks of
  ``decode_chunk`` GRU steps, the output heads), any graph.
* :class:`EncodeJob` and :class:`StepJob`, for a graph with the per-cell parts
  (:attr:`rtctl.Predictor.cells`): the encoder as its frames, one LSTM cell per history frame
  (a padded frame's call does nothing, so the count is fixed) and its head; the decoder's
  start, one GRU step per call, the output heads. No call runs more than one recurrent step
  (the frames, the encoder's head and the decoder's heads are one call each).

Each equals the one-call :meth:`rtctl.Predictor.encode_states` / :meth:`~rtctl.Predictor.decode`
to float rounding (tests/rtctl/test_jobs.py); the same job on the same inputs gives the same
bits.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from rtctl.errors import PredictorInputError
from rtctl.graph import DECODER_OUTPUTS, decode_job_parts
from rtctl.prediction import BatchPrediction, Encoding, anchored

#: :class:`rtctl.Predictor`, which imports this module (so it is not imported here, not even
#: for its type)
Predictor = Any


def _start(p: Predictor, enc: Encoding, idx: np.ndarray) -> list:
    """The decoder's start for the modes ``idx (B, S)`` of ``enc``: ``[h (B·S, Hd), c (B·S,
    4Hd)]``, the state after step 0 and the constant of every later step."""
    feed = {"h_x": enc.h_x, "present": enc.present, "start_z": p._eye[idx]}
    return p._parts[0].run(None, feed)


def _heads(p: Predictor, enc: Encoding, idx: np.ndarray, H: np.ndarray) -> BatchPrediction:
    """The decoder's heads on the hidden states ``H (B, S, T, Hd)`` of the modes ``idx``: the
    prediction, anchored where ``enc`` carries an anchor."""
    out = p._parts[2].run(None, {"heads_hs": np.ascontiguousarray(H), "origin": enc.origin})
    arrays = dict(zip(DECODER_OUTPUTS, out, strict=True))
    arrays["mode_index"] = np.ascontiguousarray(idx)
    return BatchPrediction(p, enc, anchored(p, enc, arrays))


class DecodeJob:
    """A mean-feedback decode in parts (:meth:`Predictor.decode_job`): call :meth:`advance`
    until it returns the :class:`BatchPrediction`; :attr:`parts` calls in all."""

    def __init__(self, predictor: Predictor, enc: Encoding, idx: np.ndarray, parts: int) -> None:
        p = predictor
        chunks = p.decode_chunks
        if parts < 2:
            raise PredictorInputError(f"decode_job: parts={parts}; expected >= 2")
        self.parts = decode_job_parts(chunks, parts)
        self._p, self._enc, self._idx = p, enc, idx
        self._chunks = chunks
        # chunks run per advance: spread as evenly as the count allows, later calls lighter
        # (the last one also runs the heads)
        base, extra = divmod(chunks, self.parts)
        self._plan = [base + (1 if i < extra else 0) for i in range(self.parts)]
        self._done = 0
        self._hs: list[np.ndarray] = []

    @property
    def done(self) -> bool:
        return self._done >= self.parts

    def advance(self) -> BatchPrediction | None:
        """Run the next part; the prediction when it was the last, else ``None``."""
        if self.done:
            raise PredictorInputError("decode_job: already finished")
        p = self._p
        chunk = p._parts[1]
        if self._done == 0:
            self._h, self._c = _start(p, self._enc, self._idx)
            self._hs.append(self._h[:, None])
        for _ in range(self._plan[self._done]):
            self._h, hs = chunk.run(None, {"chunk_h": self._h, "chunk_c": self._c})
            self._hs.append(hs)
        self._done += 1
        if not self.done:
            return None
        B, S = self._idx.shape
        T = p.decode_steps
        H = np.concatenate(self._hs, 1)[:, :T].reshape(B, S, T, -1)
        return _heads(p, self._enc, self._idx, H)


class BoundCell:
    """A recurrent part of the graph for one row, bound once to fixed buffers
    (onnxruntime's ``IOBinding``): its state ping-pongs between two buffer sets, its other
    inputs are read from :attr:`inputs` (write into them), so a call converts nothing. Inside a
    1 kHz loop that is ~60 us less per call than ``run()`` on this project's machine
    (results/latency/ort_in_loop.json). One job uses it at a time (:meth:`claim`; a job dropped
    unfinished frees it when it is collected).

    Args:
        session: the part's onnxruntime session (its inputs of shape ``(1, n)`` here).
        states: ``{input: output}``, the state each call reads and writes.
        inputs: its other inputs.
    """

    def __init__(self, session: Any, states: dict[str, str], inputs: tuple[str, ...]) -> None:
        width = {i.name: int(i.shape[1]) for i in session.get_inputs()}
        self._session, self.names = session, tuple(states)
        #: the other inputs' buffers ``(1, n)`` float32, read by the next call
        self.inputs = {n: np.zeros((1, width[n]), np.float32) for n in inputs}
        self._state = [{n: np.zeros((1, width[n]), np.float32) for n in states} for _ in "ab"]
        self._bind = []
        for a, b in ((0, 1), (1, 0)):
            io = session.io_binding()
            for n, buf in self.inputs.items():
                io.bind_cpu_input(n, buf)
            for n, o in states.items():
                io.bind_cpu_input(n, self._state[a][n])
                out = self._state[b][n]
                io.bind_output(o, "cpu", 0, np.float32, list(out.shape), out.ctypes.data)
            self._bind.append(io)
        self._cur = 0
        self._owner: Any = None

    def claim(self, job: object) -> bool:
        """Give this cell to ``job`` if no live job holds it."""
        if self._owner is not None and self._owner() is not None:
            return False
        self._owner = weakref.ref(job)
        return True

    def release(self) -> None:
        self._owner = None

    def set_state(self, values: dict[str, np.ndarray]) -> None:
        """Start from ``values`` (``(1, n)`` each, copied)."""
        self._cur = 0
        for n, v in values.items():
            np.copyto(self._state[0][n], v)

    def state(self, name: str) -> np.ndarray:
        """The state after the last call (a buffer the next call overwrites: copy to keep)."""
        return self._state[self._cur][name]

    def __call__(self) -> None:
        self._session.run_with_iobinding(self._bind[self._cur])
        self._cur ^= 1


class EncodeJob:
    """:meth:`rtctl.Predictor.encode_states` of model histories ``states (B, history, C)``
    (and goal candidates ``goals (B, M, 3)`` [m]) in ``history + 2`` calls of :meth:`advance`:
    the frames; one LSTM cell per frame, oldest first (a frame no row holds is a call that does
    nothing; a row's padded frames keep its state, as the whole encoder's); the head (the goal
    context and the prior), which returns the :class:`~rtctl.prediction.Encoding`."""

    def __init__(self, predictor: Predictor, states: np.ndarray, goals: np.ndarray | None) -> None:
        p = predictor
        if not p.cells:
            raise PredictorInputError(
                f"{p.path}: the graph has no per-cell parts; re-export it with this rtctl"
            )
        self._p, self._feed = p, p.encoder_feed(states, goals)
        self._anchor = p.anchor_rows(states)
        self.parts = p.history + 2
        self._k = 0
        cell = p.bound_cells()[0]
        self._bound = cell if len(states) == 1 and cell.claim(self) else None

    def advance(self) -> Encoding | None:
        """Run the next call; the encoding when it was the last, else ``None``."""
        if self._k >= self.parts:
            raise PredictorInputError("encode_job: already finished")
        frames, cell, head, _ = self._p._cells
        feed, k = self._feed, self._k
        self._k += 1
        if k == 0:
            self._x, self._present, self._origin = frames.run(
                None, {"cells_history": feed["history"], "cells_mask": feed["mask"]}
            )
            self._h = np.zeros((len(self._x), cell.get_inputs()[1].shape[1]), np.float32)
            self._c = self._h
            if self._bound is not None:
                self._bound.set_state({"cell_h": self._h, "cell_c": self._c})
            return None
        if k < self.parts - 1:
            valid = feed["mask"][:, k - 1 : k] > 0.5  # (B, 1)
            if self._bound is not None:  # one row: a valid frame's call, bound
                if valid[0, 0]:
                    np.copyto(self._bound.inputs["cell_x"], self._x[:, k - 1])
                    self._bound()
            elif valid.any():
                x = np.ascontiguousarray(self._x[:, k - 1])
                h, c = cell.run(None, {"cell_x": x, "cell_h": self._h, "cell_c": self._c})
                self._h, self._c = np.where(valid, h, self._h), np.where(valid, c, self._c)
            return None
        if self._bound is not None:
            self._h = self._bound.state("cell_h").copy()
            self._bound.release()
        run = {"cells_h": self._h}
        if self._p.goal_input:
            run |= {
                "cells_origin": self._origin,
                "cells_goals": feed["goals"],
                "cells_goal_mask": feed["goal_mask"],
            }
        out = head.run(None, run)
        gp = out[2] if self._p.goal_input else None
        return Encoding(out[0], out[1], self._present, self._origin, gp, self._anchor)


class StepJob:
    """:meth:`rtctl.Predictor.decode` (mean feedback) of the modes ``idx (B, S)`` of ``enc``
    in ``decode_steps + 1`` calls of :meth:`advance`: the decoder's start (step 0), one GRU
    step per call, the output heads with the anchor, which return the
    :class:`~rtctl.prediction.BatchPrediction`."""

    def __init__(self, predictor: Predictor, enc: Encoding, idx: np.ndarray) -> None:
        p = predictor
        if not p.cells:
            raise PredictorInputError(
                f"{p.path}: the graph has no per-cell parts; re-export it with this rtctl"
            )
        self._p, self._enc, self._idx = p, enc, idx
        self.parts = p.decode_steps + 1
        self._hs: list[np.ndarray] = []
        self._k = 0
        step = p.bound_cells()[1]
        self._bound = step if idx.size == 1 and step.claim(self) else None

    def advance(self) -> BatchPrediction | None:
        """Run the next call; the prediction when it was the last, else ``None``."""
        p, k = self._p, self._k
        if k >= self.parts:
            raise PredictorInputError("step_job: already finished")
        self._k += 1
        if k == 0:
            self._h, self._c = _start(p, self._enc, self._idx)
            self._hs.append(self._h)
            if self._bound is not None:
                self._bound.set_state({"step_h": self._h})
                np.copyto(self._bound.inputs["step_c"], self._c)
            return None
        if k < p.decode_steps:
            if self._bound is not None:  # one row: bound, the state kept as a copy
                self._bound()
                self._hs.append(self._bound.state("step_h").copy())
            else:
                step = p._cells[3]
                (self._h,) = step.run(None, {"step_h": self._h, "step_c": self._c})
                self._hs.append(self._h)
            return None
        if self._bound is not None:
            self._bound.release()
        B, S = self._idx.shape
        H = np.stack(self._hs, 1).reshape(B, S, p.decode_steps, -1)
        return _heads(p, self._enc, self._idx, H)
