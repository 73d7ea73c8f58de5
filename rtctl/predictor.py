"""The torch-free trajectory predictor: an exported RT graph run by onnxruntime.

::

    from rtctl import Predictor
    p = Predictor("rt-operators")
    out = p.predict(history)     # history (N, 3) [m], base frame, spaced p.dt, oldest first
    out.most_likely              # (H, 3) [m]
    out.modes, out.mode_probs    # (K, H, 3) [m], (K,)
    out.position_means, out.position_covs   # (K, H, 3) [m], (K, H, 3, 3) [m^2]
    out.sample(20, np.random.default_rng(0))  # (20, H, 3) [m]

``H`` is the training horizon (12 steps = 1.2 s at ``p.dt`` = 0.1 s). The graph decodes
``p.decode_steps`` (30) steps; :attr:`Prediction.extended_means` / ``extended_covs`` hold all of
them for the table-plane goal inference (:mod:`rtctl.goals`), and the first ``H`` are exactly the
``H``-step prediction because the decoder is autoregressive.

The work splits in two halves that a fixed-rate controller may run on different ticks:
:meth:`Predictor.encode` (history -> :class:`Encoding`, ~0.2 ms) and :meth:`Predictor.decode`
(encoding -> :class:`BatchPrediction`, all modes or only the most likely; latency figures in
results/latency/predictor_latency.json). Finer still, in bounded calls (:mod:`rtctl.jobs`):
:meth:`Predictor.decode_job` (the decode in chunk parts) and, for a graph with the per-cell
parts, :meth:`Predictor.encode_job` (one LSTM cell per call) and :meth:`Predictor.step_job`
(one GRU step per call).

Runtime settings (docs/sources.md#onnxruntime): CPU provider, one intra-op and one inter-op
thread, no spin-waiting, sequential execution, every graph optimisation; one warm-up run at
construction so the first real call is not the slow one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rtctl.anchor import IDENTITY, METADATA_KEY, PhysicsAnchor
from rtctl.errors import ConfigError, PredictorInputError
from rtctl.features import (
    INPUT_DIM,
    MIN_HISTORY,
    STATE_DIM,
    history_states,
)
from rtctl.graph import (
    CELL_INPUTS,
    CELL_OUTPUTS,
    CHUNK_INPUTS,
    CHUNK_OUTPUTS,
    DECODER_INPUTS,
    DECODER_OUTPUTS,
    ENCODER_INPUTS,
    ENCODER_OUTPUTS,
    FRAMES_INPUTS,
    FRAMES_OUTPUTS,
    GOAL_INPUTS,
    GOAL_OUTPUTS,
    HEAD_GOAL_INPUTS,
    HEAD_GOAL_OUTPUTS,
    HEAD_INPUTS,
    HEAD_OUTPUTS,
    HEADS_INPUTS,
    HEADS_OUTPUTS,
    SAMPLER_INPUTS,
    SAMPLER_OUTPUTS,
    START_INPUTS,
    START_OUTPUTS,
    STEP_INPUTS,
    STEP_OUTPUTS,
    decode_chunks,
    load_model,
)
from rtctl.jobs import BoundCell, DecodeJob, EncodeJob, StepJob
from rtctl.models import resolve_model
from rtctl.prediction import BatchPrediction, Encoding, Prediction, anchored


class Predictor:
    """Runs an exported RT graph (``rtctl export``) with onnxruntime.

    Args:
        path: the ``.onnx`` file, or a shipped model's name (``"rt-operators"``,
            :mod:`rtctl.models`).
        threads: onnxruntime intra-op threads (1 for a control loop).
        anchor: the physics anchor the decoded paths get (:mod:`rtctl.anchor`); ``None``:
            the one the file's metadata carries (``rtctl anchor``), the model's own path
            where it carries none. :data:`rtctl.anchor.IDENTITY` runs the model's own path.
        gate: run the anchor's learned gate where it has one (:mod:`rtctl.anchor_gate`);
            ``False``: its regime gains alone (what the controller's law follows by default,
            ``ControllerConfig.path_gate``).

    Raises:
        ConfigError: the file is missing, is not ONNX, or is not an rtctl RT graph of this
            interface version (the message names the file and the field).
    """

    def __init__(
        self,
        path: str | Path,
        threads: int = 1,
        anchor: PhysicsAnchor | None = None,
        gate: bool = True,
    ) -> None:
        self.path = resolve_model(path)
        proto, facts = load_model(self.path)
        self.metadata: dict[str, str] = {p.key: p.value for p in proto.metadata_props}
        if anchor is None:
            text = self.metadata.get(METADATA_KEY)
            anchor = IDENTITY if text is None else PhysicsAnchor.from_json(text, str(self.path))
        if not gate:
            anchor = anchor.without_gate()
        #: The physics anchor every decoded path gets (:mod:`rtctl.anchor`).
        self.anchor: PhysicsAnchor = anchor
        self._anchor = None if anchor.is_identity else anchor
        self.dt: float = facts["dt_s"]
        self.history: int = facts["history"]
        self.horizon: int = facts["train_horizon"]
        self.decode_steps: int = facts["decode_steps"]
        self.K: int = facts["K"]
        self.decode_chunk: int = facts["decode_chunk"]
        self.decode_chunks = decode_chunks(self.decode_steps, self.decode_chunk)
        self.model_config: dict[str, Any] = facts["model_config"]
        self.training_record: dict[str, Any] = facts["training_record"]
        #: The graph reads the operator's input frames beside the states
        #: (:func:`rtctl.features.input_frame`; pass ``inputs`` to :meth:`encode`).
        self.user_input: bool = facts["user_input"]
        #: The graph reads the goal candidates (pass ``goals`` to :meth:`encode`).
        self.goal_input: bool = facts["goal_input"]
        #: The graph has the per-cell parts (:meth:`encode_job`, :meth:`step_job`).
        self.cells: bool = facts["cells"]
        #: Channels of a history frame the graph reads: the state, and the input frame where
        #: :attr:`user_input` (9 or 13).
        self.frame_channels: int = STATE_DIM + INPUT_DIM * self.user_input
        try:
            self._open(proto, threads)
        except ConfigError:
            raise
        except Exception as exc:  # onnxruntime's own errors, re-raised as ours
            first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
            raise ConfigError(
                f"{self.path}: onnxruntime cannot run the graph as its metadata describes "
                f"({type(exc).__name__}: {first})"
            ) from exc

    def _open(self, proto: Any, threads: int) -> None:
        """The sessions of the graph's parts, and one warm-up run of each."""
        import onnxruntime as ort
        from onnx.utils import Extractor

        ex = Extractor(proto)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
        prov = ["CPUExecutionProvider"]

        def session(inputs: tuple[str, ...], outputs: tuple[str, ...]) -> Any:
            model = ex.extract_model(list(inputs), list(outputs)).SerializeToString()
            return ort.InferenceSession(model, opts, providers=prov)

        g = self.goal_input
        self._enc = session(ENCODER_INPUTS + GOAL_INPUTS * g, ENCODER_OUTPUTS + GOAL_OUTPUTS * g)
        self._dec = session(DECODER_INPUTS, DECODER_OUTPUTS)
        self._smp = session(SAMPLER_INPUTS, SAMPLER_OUTPUTS)
        self._parts = tuple(
            session(i, o)
            for i, o in (
                (START_INPUTS, START_OUTPUTS),
                (CHUNK_INPUTS, CHUNK_OUTPUTS),
                (HEADS_INPUTS, HEADS_OUTPUTS),
            )
        )
        chunk = self._parts[1]
        #: (frames, cell, head, step) sessions of a graph with the per-cell parts; the head
        #: reads the present position only where it places goal candidates
        self._cells: tuple[Any, ...] = ()
        self._bound: tuple[BoundCell, BoundCell] | None = None
        if self.cells:
            head_in = HEAD_INPUTS[: 1 + g] + HEAD_GOAL_INPUTS * g
            self._cells = tuple(
                session(i, o)
                for i, o in (
                    (FRAMES_INPUTS, FRAMES_OUTPUTS),
                    (CELL_INPUTS, CELL_OUTPUTS),
                    (head_in, HEAD_OUTPUTS + HEAD_GOAL_OUTPUTS * g),
                    (STEP_INPUTS, STEP_OUTPUTS),
                )
            )
        rows = {i.name: np.zeros((1, i.shape[1]), np.float32) for i in chunk.get_inputs()}
        steps = chunk.run(None, rows)[1].shape[1]
        if steps != self.decode_chunk:
            raise ConfigError(
                f"{self.path}: metadata rtctl.decode_chunk={self.decode_chunk}, but the graph's "
                f"chunk part decodes {steps} steps; expected them equal"
            )
        self._eye = np.eye(self.K, dtype=np.float32)
        self._all = np.arange(self.K)[None]
        warm = np.linspace(0, 0.01, self.history + 2)[:, None] + np.zeros(3)
        self.sample(self.encode(warm), 2, np.random.default_rng(0))
        self.decode(self.encode(warm), "ml")
        self.predict(warm)
        job = self.decode_job(self.encode(warm), "ml")
        while job.advance() is None:
            pass
        if self.cells:
            ejob = self.encode_job(self.states(warm)[None])
            while (enc := ejob.advance()) is None:
                pass
            sjob = self.step_job(enc, "ml")
            while sjob.advance() is None:
                pass

    # -- inputs -------------------------------------------------------------------------------
    def states(self, history: np.ndarray, inputs: np.ndarray | None = None) -> np.ndarray:
        """Model history ``(history, 9)`` (NaN-padded) of positions ``(N, 3)`` [m]; for a
        graph with :attr:`user_input` ``(history, 13)``, each frame's state and then the input
        frame of ``inputs (N, 4)`` (rows aligned with ``history``'s; ``None``: input unknown,
        zeros)."""
        h = np.asarray(history, dtype=np.float64)
        if h.ndim != 2 or h.shape[1] != 3:
            raise PredictorInputError(f"history has shape {h.shape}; expected (N, 3) positions [m]")
        if h.shape[0] < MIN_HISTORY:
            raise PredictorInputError(
                f"history has {h.shape[0]} positions; the model needs at least {MIN_HISTORY}"
            )
        tail = h[-(self.history + 2) :]
        if not np.all(np.isfinite(tail)):
            bad = int(np.argwhere(~np.isfinite(tail))[0, 0]) + h.shape[0] - tail.shape[0]
            raise PredictorInputError(f"history row {bad} is not finite")
        s = history_states(tail, self.history, self.dt)
        if not self.user_input:
            return s
        out = np.zeros((self.history, self.frame_channels))
        out[:, :STATE_DIM] = s
        if inputs is not None:
            u = np.asarray(inputs, dtype=np.float64)
            if u.shape != (h.shape[0], INPUT_DIM) or not np.all(np.isfinite(u)):
                raise PredictorInputError(
                    f"inputs have shape {u.shape}; expected ({h.shape[0]}, {INPUT_DIM}) finite "
                    "input frames, one per history position (rtctl.features.input_frame)"
                )
            n = min(self.history, u.shape[0])
            out[self.history - n :, STATE_DIM:] = u[-n:]
        out[np.isnan(s[:, 0])] = np.nan
        return out

    # -- the two halves -------------------------------------------------------------------------
    def encode_states(self, states: np.ndarray, goals: np.ndarray | None = None) -> Encoding:
        """Encode model histories ``(B, history, 9)`` (NaN rows = padding, on the left), or
        ``(B, history, 13)`` with the input frames (dropped for a graph that reads none; a
        9-channel history reads as "input unknown" in a graph that does).

        ``goals (B, M, 3)`` [m]: the goal candidates of each row (NaN rows: none), read by a
        graph with :attr:`goal_input`; ``None``: none known."""
        out = self._enc.run(None, self.encoder_feed(states, goals))
        gp = out[4] if self.goal_input else None
        return Encoding(out[0], out[1], out[2], out[3], gp, self.anchor_rows(states))

    def encoder_feed(self, states: np.ndarray, goals: np.ndarray | None) -> dict:
        """The encoder's inputs (``history``, ``mask`` and, for a graph with
        :attr:`goal_input`, ``goals``, ``goal_mask``) of :meth:`encode_states`' arguments."""
        mask = np.isfinite(states[..., 0]).astype(np.float32)
        x = np.nan_to_num(states[..., : self.frame_channels]).astype(np.float32)
        if x.shape[-1] < self.frame_channels:
            x = np.concatenate((x, np.zeros((*x.shape[:-1], INPUT_DIM), np.float32)), -1)
        feed = {"history": x, "mask": mask}
        if self.goal_input:
            B = states.shape[0]
            g = np.full((B, 0, 3), np.nan) if goals is None else np.asarray(goals, np.float64)
            g = g.reshape(B, -1, 3)
            if g.shape[1] == 0:  # none known: one empty slot (the graph's softmax needs one)
                g = np.full((B, 1, 3), np.nan)
            ok = np.asarray(np.isfinite(g).all(-1))
            feed["goals"] = np.where(ok[..., None], g, 0.0).astype(np.float32)
            feed["goal_mask"] = ok.astype(np.float32)
        return feed

    def anchor_rows(self, states: np.ndarray) -> Any:
        """The physics anchor of each model history ``(B, history, C)`` (None without one)."""
        a, c = self._anchor, self.frame_channels
        return None if a is None else a.rows(states[..., :c])

    def bound_cells(self) -> tuple[BoundCell, BoundCell]:
        """The encoder cell and the decoder step bound for one row (:class:`rtctl.jobs.BoundCell`,
        made on first use), which the cell jobs take when they run one row."""
        if self._bound is None:
            _, cell, _, step = self._cells
            self._bound = (
                BoundCell(cell, {"cell_h": "cell_h_next", "cell_c": "cell_c_next"}, ("cell_x",)),
                BoundCell(step, {"step_h": "step_h_next"}, ("step_c",)),
            )
        return self._bound

    def encode_job(self, states: np.ndarray, goals: np.ndarray | None = None) -> EncodeJob:
        """:meth:`encode_states` in bounded calls (:class:`rtctl.jobs.EncodeJob`; a graph with
        the per-cell parts, :attr:`cells`)."""
        return EncodeJob(self, states, goals)

    def step_job(self, enc: Encoding, modes: str | np.ndarray = "ml") -> StepJob:
        """:meth:`decode` one GRU step per call (:class:`rtctl.jobs.StepJob`; a graph with
        the per-cell parts, :attr:`cells`)."""
        return StepJob(self, enc, self._mode_indices(enc, modes))

    def encode(
        self,
        history: np.ndarray,
        inputs: np.ndarray | None = None,
        goals: np.ndarray | None = None,
    ) -> Encoding:
        """Encode one position history ``(N, 3)`` [m] (batch of one), with its input frames
        ``inputs (N, 4)`` (:meth:`states`) and the goal candidates ``goals (G, 3)`` [m], base
        frame, where the graph reads them (``None``: unknown)."""
        g = None
        if self.goal_input:
            g = np.zeros((0, 3)) if goals is None else np.asarray(goals, dtype=np.float64)
            if g.ndim != 2 or g.shape[1] != 3:
                raise PredictorInputError(f"goals have shape {g.shape}; expected (G, 3) [m]")
            g = g[None]
        return self.encode_states(self.states(history, inputs)[None], g)

    def decode(self, enc: Encoding, modes: str | np.ndarray = "all") -> BatchPrediction:
        """Decode latent modes of ``enc`` with mean feedback: ``"all"`` K classes, ``"ml"``
        only the most likely, or an index array ``(B, S)`` of classes."""
        idx = self._mode_indices(enc, modes)
        out = self._dec.run(
            None,
            {"h_x": enc.h_x, "present": enc.present, "origin": enc.origin, "z": self._eye[idx]},
        )
        arrays = dict(zip(DECODER_OUTPUTS, out, strict=True))
        arrays["mode_index"] = np.ascontiguousarray(idx)
        return BatchPrediction(self, enc, anchored(self, enc, arrays))

    def decode_job(
        self, enc: Encoding, modes: str | np.ndarray = "ml", parts: int = 3
    ) -> DecodeJob:
        """The same decode as :meth:`decode`, spread over ``parts`` calls of
        :meth:`DecodeJob.advance` (at least 2), so a fixed-rate loop can give each of its steps
        a bounded share: step 0 and the first chunk of ``decode_chunk`` steps, then chunks,
        the output heads with the last one. Equal to :meth:`decode` to float rounding."""
        return DecodeJob(self, enc, self._mode_indices(enc, modes), parts)

    def _mode_indices(self, enc: Encoding, modes: str | np.ndarray) -> np.ndarray:
        B = len(enc)
        if isinstance(modes, str):
            if modes == "all":
                idx = np.broadcast_to(self._all, (B, self.K))
            elif modes == "ml":
                idx = np.argmax(enc.probs, -1)[:, None]
            else:
                raise PredictorInputError(f"modes={modes!r}; expected 'all', 'ml' or indices")
        else:
            idx = np.asarray(modes)
            if idx.ndim != 2 or idx.shape[0] != B or idx.min() < 0 or idx.max() >= self.K:
                raise PredictorInputError(
                    f"modes has shape {idx.shape}; expected ({B}, S) classes in [0, {self.K})"
                )
        return idx

    def sample(self, enc: Encoding, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` sampled trajectories per encoded history, ``(B, n, H, 3)`` [m]: z ~ p(z|x)
        (inverse CDF of uniforms from ``rng``) and standard-normal velocity noise fed back
        through the decoder, as in training."""
        if n < 1:
            raise PredictorInputError(f"sample: n={n}; expected >= 1")
        B = len(enc)
        cdf = np.cumsum(enc.probs.astype(np.float64), -1)
        u = rng.random((B, n)) * cdf[:, -1:]
        idx = np.minimum((u[:, :, None] > cdf[:, None, :]).sum(-1), self.K - 1)
        eps = rng.standard_normal((B, n, self.decode_steps, 3)).astype(np.float32)
        (pos,) = self._smp.run(
            None,
            {
                "h_x": enc.h_x,
                "present": enc.present,
                "origin": enc.origin,
                "sample_z": self._eye[idx],
                "eps": eps,
            },
        )
        pos = pos[:, :, : self.horizon].astype(np.float64)
        return pos if enc.anchor is None else enc.anchor.apply(pos, self.dt)

    # -- one call -----------------------------------------------------------------------------
    def predict(
        self,
        history: np.ndarray,
        inputs: np.ndarray | None = None,
        goals: np.ndarray | None = None,
    ) -> Prediction:
        """Predict from one position history ``(N, 3)`` [m], spaced :attr:`dt`, oldest first
        (and its input frames and goal candidates, see :meth:`encode`).

        Only the last ``history + 2`` positions are used (8 frames and the two their
        derivatives need); with fewer, ``history`` must start at the start of the motion.
        """
        return self.decode(self.encode(history, inputs, goals))[0]

    def predict_batch(self, histories: np.ndarray, lengths: np.ndarray) -> BatchPrediction:
        """Predict for ``histories (B, N, 3)`` [m] whose row ``b`` holds ``lengths[b]`` valid
        positions first (oldest first); the rest of the row is ignored."""
        hs = np.asarray(histories, dtype=np.float64)
        ln = np.asarray(lengths)
        if hs.ndim != 3 or hs.shape[2] != 3:
            raise PredictorInputError(f"histories have shape {hs.shape}; expected (B, N, 3)")
        if ln.shape != (hs.shape[0],):
            raise PredictorInputError(f"lengths have shape {ln.shape}; expected ({hs.shape[0]},)")
        if np.any(ln > hs.shape[1]):
            raise PredictorInputError(f"a length exceeds the {hs.shape[1]} positions per row")
        states = np.stack([self.states(hs[b, : int(ln[b])]) for b in range(hs.shape[0])])
        return self.decode(self.encode_states(states))
