"""ONNX export of a trained RT checkpoint (docs/sources.md#onnx): ``rtctl export MODEL.pt``.

One file, one stateless graph with two independent halves, so any ONNX runtime (or Netron) can
read it and :class:`rtctl.Predictor` can run the halves on different control ticks:

encoder  ``history (B, 8, 9)`` SI states ``[p m, v m/s, a m/s^2]``, oldest first, present last,
         left-padded (``(B, 8, 13)`` for a model trained with ``rt.user_input``: each frame's
         state and then the operator's input frame, :func:`rtctl.features.input_frame`;
         metadata ``rtctl.user_input`` = 1); ``mask (B, 8)`` 1 = valid frame, the valid
         frames a suffix of the row (padded frames may hold anything)
         -> ``prior_probs (B, K)`` p(z|x); ``h_x (B, E)`` history encoding; ``present (B, D)``
         standardised present state; ``origin (B, 3)`` present position [m].
decoder  ``h_x``, ``present``, ``origin`` (fed back from the encoder), ``z (B, S, K)`` one-hot
         latent classes, ``eps (B, S, H, 3)`` standard-normal noise of the fed-back sample
         (zeros = mean feedback, the most-likely decode)
         -> ``positions (B, S, H, 3)`` [m]; ``velocity_mean (B, S, H, 3)`` [m/s];
         ``velocity_chol (B, S, H, 3, 3)`` [m/s] lower Cholesky factor of the velocity
         covariance; ``position_cov (B, S, H, 3, 3)`` [m^2] from
         ``Sigma_p,t = Sigma_p,t-1 + dt^2 Sigma_v,t``.

The ×15 model scale and the standardisation live inside the graph: the boundary is SI. ``B`` and
``S`` are dynamic; ``H`` (decode steps) is fixed at export (default 30 = 3 s, longer than the
1.2 s training horizon so the table-plane goal inference can follow a mode to the table; the
first 12 steps are exactly the 12-step prediction because the decoder is autoregressive).

The file's metadata (``metadata_props``) records what a consumer needs: see :func:`metadata`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from torch import nn

from export import checkpoint
from export.graph_parts import (
    DecoderChunk,
    DecoderHeads,
    DecoderStart,
    DecoderStep,
    Encoder,
    EncoderCell,
    EncoderFrames,
    EncoderHead,
    MeanDecoder,
    Sampler,
)
from export.model import RobotTrajectron
from rtctl.data import sha256_file
from rtctl.errors import ConfigError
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
    GRAPH_VERSION,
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
)
from rtctl.graph import MODEL_KIND as KIND

#: ONNX opset of the exported graph.
OPSET = 17


def _to_onnx(module: nn.Module, args: tuple, inputs, outputs, dyn: dict, opset: int):
    import io
    import warnings

    import onnx

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            args,
            buf,
            input_names=list(inputs),
            output_names=list(outputs),
            dynamic_axes={k: v for k, v in dyn.items() if k in (*inputs, *outputs)},
            opset_version=opset,
            dynamo=False,
        )
    return onnx.load_from_string(buf.getvalue())


def metadata(model: RobotTrajectron, blob: dict[str, Any], sha256: str, horizon: int) -> dict:
    """The ``metadata_props`` of an exported file (all values are strings in ONNX)."""
    cfg = model.cfg
    rec = blob.get("record", {})
    summary = {
        k: rec.get(k) for k in ("command", "seed", "git_commit", "epoch", "val_t8_ml") if k in rec
    }
    if "data" in rec:
        summary["data_sha256"] = rec["data"].get("sha256")
    return {
        "rtctl.model_kind": KIND,
        "rtctl.graph_version": str(GRAPH_VERSION),
        "rtctl.checkpoint_model": blob["model"],
        "rtctl.checkpoint_version": str(blob["version"]),
        "rtctl.checkpoint_sha256": sha256,
        "rtctl.dt_s": repr(cfg.dt),
        "rtctl.history": str(cfg.history),
        "rtctl.min_history": "3",
        "rtctl.train_horizon": str(cfg.horizon),
        "rtctl.decode_steps": str(horizon),
        "rtctl.K": str(cfg.K),
        "rtctl.encoding_dim": str(cfg.enc_hidden),
        "rtctl.state_dim": str(cfg.input_dim),
        "rtctl.user_input": str(int(cfg.user_input)),
        "rtctl.goal_input": str(int(cfg.goal_input)),
        "rtctl.feature_layout": "history[..., 0:3] position m, 3:6 velocity m/s, "
        "6:9 acceleration m/s^2 (backward differences, rtctl.features.state_sequence)"
        + (
            "; 9:12 operator input: commanded velocity / v_max, 12 input known "
            "(rtctl.features.input_frame)"
            if cfg.user_input
            else ""
        ),
        "rtctl.frame": "robot base frame, grasp point (rtctl_ee)",
        "rtctl.units": "inputs and outputs SI: m, m/s, m/s^2, m^2",
        "rtctl.model_config": json.dumps(cfg.to_dict(), sort_keys=True),
        "rtctl.training_record": json.dumps(summary, sort_keys=True),
    }


def _trace(model: RobotTrajectron, horizon: int, decode_chunk: int, opset: int) -> list:
    """The sub-graphs (encoder, decoder, sampler, decoder start/chunk/heads; the cell parts:
    encoder frames/cell/head, decoder step), traced from ``model`` with symbolic batch, mode
    and sample axes."""
    cfg = model.cfg
    B, S = 2, 3
    # symbolic axes; the sampler's draw axis has its own name (same name = same size in ONNX)
    dyn: dict[str, dict[int, str]] = {n: {0: "batch"} for n in (*ENCODER_INPUTS, *ENCODER_OUTPUTS)}
    dyn |= {n: {0: "batch", 1: "modes"} for n in ("z", "start_z", *DECODER_OUTPUTS)}
    dyn |= {n: {0: "batch", 1: "samples"} for n in (*SAMPLER_INPUTS[3:], *SAMPLER_OUTPUTS)}
    enc_args: tuple = (torch.zeros(B, cfg.history, cfg.history_dim), torch.ones(B, cfg.history))
    enc_inputs = ENCODER_INPUTS
    if cfg.goal_input:
        enc_args += (torch.zeros(B, 4, 3), torch.ones(B, 4))
        enc_inputs += GOAL_INPUTS
        dyn |= {n: {0: "batch", 1: "goals"} for n in GOAL_INPUTS}
    enc_outputs = ENCODER_OUTPUTS + GOAL_OUTPUTS * cfg.goal_input
    dyn |= {n: {0: "batch", 1: "goals"} for n in GOAL_OUTPUTS}
    enc = _to_onnx(Encoder(model).eval(), enc_args, enc_inputs, enc_outputs, dyn, opset)
    S_args = (
        torch.zeros(B, cfg.enc_hidden),
        torch.zeros(B, cfg.input_dim),
        torch.zeros(B, 3),
        torch.zeros(B, S, cfg.K),
    )
    mean_dec = MeanDecoder(model, horizon).eval()
    dec = _to_onnx(mean_dec, S_args, DECODER_INPUTS, DECODER_OUTPUTS, dyn, opset)
    Hd = mean_dec.Hd
    dyn |= {n: {0: "rows"} for n in (*START_OUTPUTS, *CHUNK_INPUTS, *CHUNK_OUTPUTS)}
    dyn |= {n: {0: "batch", 1: "modes", 2: "steps"} for n in ("heads_hs", *HEADS_OUTPUTS)}
    start = _to_onnx(
        DecoderStart(mean_dec).eval(),
        (S_args[0], S_args[1], S_args[3]),
        START_INPUTS,
        START_OUTPUTS,
        dyn,
        opset,
    )
    chunk = _to_onnx(
        DecoderChunk(mean_dec, decode_chunk).eval(),
        (torch.zeros(B * S, Hd), torch.zeros(B * S, 4 * Hd)),
        CHUNK_INPUTS,
        CHUNK_OUTPUTS,
        dyn,
        opset,
    )
    heads = _to_onnx(
        DecoderHeads(mean_dec).eval(),
        (torch.zeros(B, S, horizon, Hd), torch.zeros(B, 3)),
        HEADS_INPUTS,
        HEADS_OUTPUTS,
        dyn,
        opset,
    )
    smp = _to_onnx(
        Sampler(model, horizon).eval(),
        (*S_args, torch.zeros(B, S, horizon, 3)),
        SAMPLER_INPUTS,
        SAMPLER_OUTPUTS,
        dyn,
        opset,
    )
    # the per-cell parts: the encoder frame by frame, the decoder step by step
    cells_enc = Encoder(model).eval()
    E = cfg.enc_hidden
    dyn |= {n: {0: "batch"} for n in (*FRAMES_INPUTS, *FRAMES_OUTPUTS, *CELL_INPUTS)}
    dyn |= {n: {0: "batch"} for n in (*CELL_OUTPUTS, *HEAD_INPUTS, *HEAD_OUTPUTS)}
    dyn |= {n: {0: "batch", 1: "goals"} for n in (*HEAD_GOAL_INPUTS, *HEAD_GOAL_OUTPUTS)}
    dyn |= {n: {0: "rows"} for n in (*STEP_INPUTS, *STEP_OUTPUTS)}
    frames = _to_onnx(
        EncoderFrames(cells_enc).eval(), enc_args[:2], FRAMES_INPUTS, FRAMES_OUTPUTS, dyn, opset
    )
    x = torch.zeros(B, cells_enc.lstm.input_size)  # a standardised frame
    h0 = torch.zeros(B, E)
    cell = _to_onnx(
        EncoderCell(cells_enc).eval(), (x, h0, h0), CELL_INPUTS, CELL_OUTPUTS, dyn, opset
    )
    head_args: tuple = (h0, torch.zeros(B, 3), *enc_args[2:])
    head_in = HEAD_INPUTS + HEAD_GOAL_INPUTS * cfg.goal_input
    head_out = HEAD_OUTPUTS + HEAD_GOAL_OUTPUTS * cfg.goal_input
    head = _to_onnx(EncoderHead(cells_enc).eval(), head_args, head_in, head_out, dyn, opset)
    step = _to_onnx(
        DecoderStep(mean_dec).eval(),
        (torch.zeros(B * S, Hd), torch.zeros(B * S, 4 * Hd)),
        STEP_INPUTS,
        STEP_OUTPUTS,
        dyn,
        opset,
    )
    return [enc, dec, smp, start, chunk, heads, frames, cell, head, step]


def _merge(graphs: list):
    """One graph from :func:`_trace`'s parts."""
    import onnx

    enc, dec, smp, start, chunk, heads, frames, cell, head, step = graphs
    # One graph: the decoder and sampler halves read the encoder's named outputs, so any
    # runtime can run it whole and rtctl.Predictor can cut it back into its halves
    # (onnx.utils.Extractor).
    parts = [
        onnx.compose.add_prefix(
            mp, f"{tag}/", rename_inputs=False, rename_outputs=False, rename_functions=False
        )
        for tag, mp in (
            ("encoder", enc),
            ("decoder", dec),
            ("sampler", smp),
            ("decoder_start", start),
            ("decoder_chunk", chunk),
            ("decoder_heads", heads),
            ("encoder_frames", frames),
            ("encoder_cell", cell),
            ("encoder_head", head),
            ("decoder_step", step),
        )
    ]
    link = [(n, n) for n in ("h_x", "present", "origin")]
    enc_out = [o.name for o in enc.graph.output]  # the encoder's, goal_probs included if any
    proto = onnx.compose.merge_models(
        parts[0],
        parts[1],
        io_map=link,
        outputs=enc_out + list(DECODER_OUTPUTS),
        producer_name="rtctl",
    )
    outputs = enc_out + list(DECODER_OUTPUTS)
    # the head reads the present position only to place goal candidates (a goal-aware model)
    head_link = [(n, n) for n in ("cells_origin",) if n in {i.name for i in head.graph.input}]
    for part, names, links in (
        (parts[2], SAMPLER_OUTPUTS, link),
        (parts[3], START_OUTPUTS, link[:2]),
        (parts[4], CHUNK_OUTPUTS, []),
        (parts[5], HEADS_OUTPUTS, link[2:]),
        (parts[6], FRAMES_OUTPUTS, []),
        (parts[7], CELL_OUTPUTS, []),
        (parts[8], [o.name for o in head.graph.output], head_link),
        (parts[9], STEP_OUTPUTS, []),
    ):
        outputs += list(names)
        proto = onnx.compose.merge_models(
            proto, part, io_map=links, outputs=outputs, producer_name="rtctl"
        )
    return proto


def export(
    model_path: str | Path,
    out: str | Path,
    horizon: int = 30,
    opset: int = OPSET,
    decode_chunk: int = 10,
) -> dict[str, str]:
    """Export the RT checkpoint ``model_path`` to ``out`` (ONNX); returns the metadata.

    The graph is checked with ``onnx.checker.check_model(full_check=True)`` before it is
    written; the file appears atomically (a temporary file renamed), never half-written.
    """
    import onnx

    model_path, out = Path(model_path), Path(out)
    if horizon < 1:
        raise ConfigError(f"export horizon {horizon}; expected >= 1 decode steps")
    if not 1 <= decode_chunk <= max(horizon - 1, 1):
        raise ConfigError(
            f"export decode_chunk {decode_chunk}; expected 1..{max(horizon - 1, 1)} steps"
        )
    model, blob = checkpoint.load(model_path)
    if blob["model"] != "rt":
        raise ConfigError(
            f"{model_path}: a {blob['model']!r} checkpoint; only 'rt' models export to the "
            "predictor graph"
        )
    assert isinstance(model, RobotTrajectron)
    sha = sha256_file(model_path)
    proto = _merge(_trace(model, horizon, decode_chunk, opset))
    meta = metadata(model, blob, sha, horizon)
    meta["rtctl.decode_chunk"] = str(decode_chunk)
    meta["rtctl.cells"] = "1"
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    proto.doc_string = (
        "Robot Trajectron predictor exported by rtctl; the interface is in the "
        "rtctl.* metadata and export/onnx.py."
    )
    onnx.checker.check_model(proto, full_check=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        onnx.save(proto, str(tmp))
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return meta
