"""The exported RT graph's interface, as :class:`rtctl.Predictor` reads it: the tensors it cuts
the graph at, the metadata facts, and :func:`load_model`, which checks a file (its kind,
interface version, model facts and static shapes) with onnx alone, without running it.

``export/onnx.py`` writes what this module reads; the names here are the contract between them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rtctl.errors import ConfigError
from rtctl.features import HISTORY, HORIZON, INPUT_DIM, MODEL_DT, STATE_DIM
from rtctl.models import resolve_model

#: ``rtctl.model_kind`` of the exported graph (export/onnx.py writes it).
MODEL_KIND = "rtctl.rt-predictor"
#: Graph interface version this predictor reads.
GRAPH_VERSION = 2
ENCODER_INPUTS = ("history", "mask")
#: The encoder's further inputs in a graph with ``rtctl.goal_input`` = 1: ``goals (B, M, 3)``
#: [m] base frame, ``goal_mask (B, M)`` 1 = a candidate (``M`` any number).
GOAL_INPUTS = ("goals", "goal_mask")
#: ... and its further output: ``goal_probs (B, M)``, the model's own posterior over the
#: candidates (the goal encoder's softmax; 0 on empty slots).
GOAL_OUTPUTS = ("goal_probs",)
ENCODER_OUTPUTS = ("prior_probs", "h_x", "present", "origin")
DECODER_INPUTS = ("h_x", "present", "origin", "z")
DECODER_OUTPUTS = ("positions", "velocity_mean", "velocity_chol", "position_cov")
SAMPLER_INPUTS = ("h_x", "present", "origin", "sample_z", "eps")
SAMPLER_OUTPUTS = ("sample_positions",)
# the mean-feedback decoder again, in three parts, so a caller can spread one decode over several
# control steps (rtctl.Controller does): start (step 0), chunks of ``rtctl.decode_chunk`` steps,
# heads (hidden states -> the DECODER_OUTPUTS); graph version 2
START_INPUTS = ("h_x", "present", "start_z")
START_OUTPUTS = ("start_h", "start_c")
CHUNK_INPUTS = ("chunk_h", "chunk_c")
CHUNK_OUTPUTS = ("chunk_h_next", "chunk_hs")
HEADS_INPUTS = ("heads_hs", "origin")
HEADS_OUTPUTS = ("heads_positions", "heads_velocity_mean", "heads_velocity_chol", "heads_cov")
# the per-cell parts (metadata rtctl.cells = 1), so that a fixed-rate loop's heaviest model call
# is one recurrent cell: the encoder as its frames, one LSTM cell per frame and its head (the
# goal context and the prior), the decoder one GRU step at a time (between its start and heads)
FRAMES_INPUTS = ("cells_history", "cells_mask")
FRAMES_OUTPUTS = ("cells_x", "cells_present", "cells_origin")
CELL_INPUTS = ("cell_x", "cell_h", "cell_c")
CELL_OUTPUTS = ("cell_h_next", "cell_c_next")
HEAD_INPUTS = ("cells_h", "cells_origin")
#: ... and in a graph with ``rtctl.goal_input`` = 1:
HEAD_GOAL_INPUTS = ("cells_goals", "cells_goal_mask")
HEAD_OUTPUTS = ("cells_prior_probs", "cells_h_x")
HEAD_GOAL_OUTPUTS = ("cells_goal_probs",)
STEP_INPUTS = ("step_h", "step_c")
STEP_OUTPUTS = ("step_h_next",)
#: The cell parts' tensors, for a graph with ``rtctl.cells`` = 1.
CELL_PARTS: tuple[tuple[str, ...], ...] = (
    *(FRAMES_INPUTS, FRAMES_OUTPUTS, CELL_INPUTS, CELL_OUTPUTS, HEAD_INPUTS, HEAD_OUTPUTS),
    *(STEP_INPUTS, STEP_OUTPUTS),
)
#: The tensors the predictor cuts the graph at.
_PARTS: tuple[tuple[str, ...], ...] = (
    *(ENCODER_INPUTS, ENCODER_OUTPUTS, DECODER_INPUTS, DECODER_OUTPUTS, SAMPLER_INPUTS),
    *(SAMPLER_OUTPUTS, START_INPUTS, START_OUTPUTS, CHUNK_INPUTS, CHUNK_OUTPUTS),
    *(HEADS_INPUTS, HEADS_OUTPUTS),
)
#: (tensor, axis, metadata field): the graph's static shapes that must agree with the metadata.
GRAPH_SHAPES = (
    ("history", 1, "rtctl.history"),
    ("mask", 1, "rtctl.history"),
    ("prior_probs", 1, "rtctl.K"),
    ("z", 2, "rtctl.K"),
    ("sample_z", 2, "rtctl.K"),
    ("start_z", 2, "rtctl.K"),
    ("eps", 2, "rtctl.decode_steps"),
    ("positions", 2, "rtctl.decode_steps"),
    ("sample_positions", 2, "rtctl.decode_steps"),
)


def load_model(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """Load an exported RT graph with onnx and check it without running it: the file, its kind
    and version, and its metadata against rtctl's model facts (:mod:`rtctl.features`) and the
    graph's own tensor names and shapes. Returns the ``onnx.ModelProto`` and the parsed
    metadata facts (``dt_s`` [s], ``history``, ``train_horizon``, ``decode_steps``, ``K``,
    ``decode_chunk``, ``model_config``, ``training_record``; ``user_input``, ``goal_input``,
    ``cells``: whether the graph reads the operator's inputs, reads goal candidates, has the
    per-cell parts).

    Raises:
        ConfigError: naming the file, the field, its value and what was expected.
    """
    import onnx

    path = resolve_model(path)
    expected = "expected an RT graph made by `rtctl export MODEL.pt`"
    if path.stat().st_size == 0:
        raise ConfigError(f"{path}: is empty (0 bytes); {expected}")
    try:
        proto = onnx.load(str(path))
    except Exception as exc:  # onnx raises DecodeError and others for junk
        raise ConfigError(f"{path}: not an ONNX model ({type(exc).__name__}); {expected}") from None
    if proto.ir_version == 0 or not proto.graph.node:  # protobuf parses some junk as a message
        raise ConfigError(f"{path}: not an ONNX model (no IR version or no graph); {expected}")
    meta = {p.key: p.value for p in proto.metadata_props}
    if meta.get("rtctl.model_kind") != MODEL_KIND:
        raise ConfigError(
            f"{path}: metadata rtctl.model_kind={meta.get('rtctl.model_kind')!r}, "
            f"expected {MODEL_KIND!r} (make one with `rtctl export MODEL.pt`)"
        )
    if meta.get("rtctl.graph_version") != str(GRAPH_VERSION):
        raise ConfigError(
            f"{path}: metadata rtctl.graph_version="
            f"{meta.get('rtctl.graph_version')!r}, this rtctl reads {GRAPH_VERSION}"
        )

    def field(key: str, kind: Any, expected: str) -> Any:
        if key not in meta:
            raise ConfigError(f"{path}: metadata {key} is missing; expected {expected}")
        try:
            return kind(meta[key])
        except ValueError:
            raise ConfigError(
                f"{path}: metadata {key}={meta[key]!r}; expected {expected}"
            ) from None

    facts: dict[str, Any] = {
        "dt_s": field("rtctl.dt_s", float, f"the model step {MODEL_DT} [s]"),
        "history": field("rtctl.history", int, f"{HISTORY} frames"),
        "train_horizon": field("rtctl.train_horizon", int, f"{HORIZON} steps"),
        "decode_steps": field("rtctl.decode_steps", int, f"an integer >= {HORIZON}"),
        "K": field("rtctl.K", int, "an integer >= 1 (latent classes)"),
        "decode_chunk": field("rtctl.decode_chunk", int, "an integer >= 1 (steps per chunk)"),
        "model_config": field("rtctl.model_config", json.loads, "a JSON object"),
        "training_record": field("rtctl.training_record", json.loads, "a JSON object"),
        # files exported before operator inputs existed have no such field: no input
        "user_input": meta.get("rtctl.user_input", "0"),
        "goal_input": meta.get("rtctl.goal_input", "0"),
        # files exported before the cell parts existed have none: the chunk parts serve
        "cells": meta.get("rtctl.cells", "0"),
    }
    for key in ("user_input", "goal_input", "cells"):
        if facts[key] not in ("0", "1"):
            raise ConfigError(f"{path}: metadata rtctl.{key}={facts[key]!r}; expected '0' or '1'")
        facts[key] = facts[key] == "1"
    for key, want in (("dt_s", MODEL_DT), ("history", HISTORY), ("train_horizon", HORIZON)):
        if not abs(facts[key] - want) <= 1e-9:  # NaN fails too
            raise ConfigError(
                f"{path}: metadata rtctl.{key}={facts[key]:g}, but rtctl's model facts say "
                f"{want:g} (rtctl.features); re-export the model with this rtctl"
            )
    for key, low in (("decode_steps", HORIZON), ("K", 1), ("decode_chunk", 1)):
        if facts[key] < low:
            raise ConfigError(f"{path}: metadata rtctl.{key}={facts[key]}; expected >= {low}")
    _check_graph(path, proto.graph, facts)
    return proto, facts


def _check_graph(path: Path, graph: Any, facts: dict[str, Any]) -> None:
    """The tensors the predictor cuts the graph at exist, and their static shapes agree with
    the metadata (a contradiction would surface as an onnxruntime error on the first call)."""
    names = {v.name for v in graph.input} | {o for n in graph.node for o in n.output}
    cells = facts.get("cells", False)
    parts = _PARTS + CELL_PARTS * cells
    parts += (HEAD_GOAL_INPUTS, HEAD_GOAL_OUTPUTS) * (cells and facts["goal_input"])
    missing = [t for part in parts for t in part if t not in names]
    if missing:
        raise ConfigError(
            f"{path}: the graph has no tensor {', '.join(missing)}; expected an rtctl RT graph "
            f"version {GRAPH_VERSION} (re-export the model with this rtctl)"
        )
    shapes = {v.name: v.type.tensor_type.shape.dim for v in (*graph.input, *graph.output)}
    dims = shapes.get("history")
    width = dims[2].dim_value if dims is not None and len(dims) > 2 else 0
    want_width = STATE_DIM + INPUT_DIM * facts["user_input"]
    if width and width != want_width:
        raise ConfigError(
            f"{path}: metadata rtctl.user_input={int(facts['user_input'])}, but the graph's "
            f"'history' has {width} channels; expected {want_width}"
        )
    for tensor, axis, key in GRAPH_SHAPES:
        dims = shapes.get(tensor)
        got = dims[axis].dim_value if dims is not None and len(dims) > axis else 0
        want = facts[key.removeprefix("rtctl.")]
        if got and got != want:  # 0: a dynamic or unknown size
            raise ConfigError(
                f"{path}: metadata {key}={want}, but the graph's {tensor!r} has {got} on axis "
                f"{axis}; expected them equal (re-export the model with this rtctl)"
            )


def decode_chunks(decode_steps: int, decode_chunk: int) -> int:
    """The graph's GRU chunks of ``decode_chunk`` steps after the decoder's first step."""
    return -(-(decode_steps - 1) // decode_chunk)


def decode_job_parts(chunks: int, parts: int) -> int:
    """The calls a decode in ``parts`` takes over ``chunks`` chunks
    (:meth:`rtctl.Predictor.decode_job`): at most one per chunk and one for the output heads,
    one in all for a graph with no chunks."""
    return min(parts, chunks + 1) if chunks else 1
