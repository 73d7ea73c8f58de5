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
from export.model import RobotTrajectron, cholesky_factor
from rtctl.data import sha256_file
from rtctl.errors import ConfigError
from rtctl.features import STATE_DIM
from rtctl.graph import (
    CHUNK_INPUTS,
    CHUNK_OUTPUTS,
    DECODER_INPUTS,
    DECODER_OUTPUTS,
    ENCODER_INPUTS,
    ENCODER_OUTPUTS,
    GOAL_INPUTS,
    GOAL_OUTPUTS,
    GRAPH_VERSION,
    HEADS_INPUTS,
    HEADS_OUTPUTS,
    SAMPLER_INPUTS,
    SAMPLER_OUTPUTS,
    START_INPUTS,
    START_OUTPUTS,
)
from rtctl.graph import MODEL_KIND as KIND

#: ONNX opset of the exported graph.
OPSET = 17


class _Encoder(nn.Module):
    """Encoder half: SI history and mask -> prior, encoding, present state, origin [m]."""

    def __init__(self, model: RobotTrajectron) -> None:
        super().__init__()
        self.model = model
        cell = model.hist_cell
        # the history cell as one sequence LSTM (one ONNX LSTM node instead of an unrolled loop
        # of ~25 nodes a frame); same weights, same gate order
        self.lstm = nn.LSTM(cell.input_size, cell.hidden_size, batch_first=True)
        with torch.no_grad():
            self.lstm.weight_ih_l0.copy_(cell.weight_ih)
            self.lstm.weight_hh_l0.copy_(cell.weight_hh)
            self.lstm.bias_ih_l0.copy_(cell.bias_ih)
            self.lstm.bias_hh_l0.copy_(cell.bias_hh)

    def encode(self, x_st: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``RobotTrajectron.encode`` for left-padded histories: rotate each row so its valid
        frames come first, run the LSTM over all frames, take the output at the last valid
        one (later, padded frames cannot change it)."""
        T = x_st.shape[1]
        n = mask.sum(-1).round().long().clamp(1, T)  # valid frames per row
        idx = (torch.arange(T)[None] + (T - n)[:, None]) % T  # (B, T)
        x = torch.gather(x_st, 1, idx[..., None].expand(-1, -1, x_st.shape[-1]))
        y, _ = self.lstm(x)  # (B, T, E)
        last = (n - 1)[:, None, None].expand(-1, 1, y.shape[-1])
        return torch.gather(y, 1, last)[:, 0]

    def forward(
        self,
        history: torch.Tensor,
        mask: torch.Tensor,
        goals: torch.Tensor | None = None,
        goal_mask: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, ...]:
        m, cfg = self.model, self.model.cfg
        valid = mask[..., None] > 0.5
        history = torch.where(valid, history, torch.zeros_like(history))
        user = history[..., STATE_DIM:] if cfg.user_input else None
        history = history[..., :STATE_DIM]
        x = history * cfg.scale
        origin_u = x[:, -1, :3]
        offset = torch.cat((origin_u, torch.zeros_like(x[:, -1, 3:])), -1)
        x_st = (x - offset[:, None, :]) / x.new_tensor(cfg.std)
        if cfg.absolute_position:
            c = x.new_tensor(cfg.workspace_center)
            x_st = torch.cat((x_st, (history[..., :3] - c) / cfg.workspace_std), -1)
        if user is not None:
            x_st = torch.cat((x_st, user), -1)
        x_st = torch.where(valid, x_st, torch.zeros_like(x_st))
        h_x = self.encode(x_st, mask)
        probs_g = None
        if cfg.goal_input and goals is not None and goal_mask is not None:
            # candidates relative to the present position, as export.model.goal_features
            g_st = (goals - origin_u[:, None] / cfg.scale) * (cfg.scale / cfg.std[0])
            g_st = g_st * (goal_mask[..., None] > 0.5).to(g_st.dtype)
            logits: list[torch.Tensor] = []
            h_x = m.fuse_goals(h_x, g_st, goal_mask, logits)
            probs_g = torch.softmax(logits[0], -1) * goal_mask
        probs = torch.softmax(m.prior_logits(h_x), -1)
        out = (probs, h_x, x_st[:, -1], origin_u / cfg.scale)
        return out if probs_g is None else (*out, probs_g)


class _Sampler(nn.Module):
    """Sampling half: encoding, present, origin, latent one-hots and feedback noise -> the
    sampled positions [m] (the decoder fed its own noisy samples, as in training)."""

    def __init__(self, model: RobotTrajectron, horizon: int) -> None:
        super().__init__()
        self.model = model
        self.horizon = horizon

    def forward(self, h_x, present, origin, z, eps) -> torch.Tensor:
        m, cfg = self.model, self.model.cfg
        out = m.decode(h_x, z, present, eps, horizon=self.horizon)
        return m.positions(out["a"], origin * cfg.scale)


class _MeanDecoder(nn.Module):
    """Mean-feedback half, algebraically rearranged for a short graph.

    With mean feedback the decoder's input velocity is ``a_{t-1} = W_mu h_{t-1} + b_mu``, a
    linear function of the previous hidden state, so its share of the GRU input projection folds
    into the recurrent matrix: each step is one ``(128 x 512)`` MatMul and a few elementwise ops
    (the r/u gates take input and recurrent terms summed; the candidate keeps them apart, as
    ``GRUCell`` does). The heads (mean, sigma, correlation) run once on all steps after the loop.
    Equal to ``RobotTrajectron.decode(eps=None)`` to float rounding (tests/export/test_onnx.py).
    """

    def __init__(self, model: RobotTrajectron, horizon: int) -> None:
        super().__init__()
        self.model = model
        self.horizon = horizon
        cell = model.dec_cell
        Hd = cell.hidden_size
        zxd = model.cfg.K + model.cfg.enc_hidden
        W_i = cell.weight_ih.detach()  # (3Hd, zxd + 3), gate order r, u, n
        W_a = W_i[:, zxd:]  # (3Hd, 3)
        W_mu, b_mu = model.mu.weight.detach(), model.mu.bias.detach()
        W_h, b_h = cell.weight_hh.detach(), cell.bias_hh.detach()
        fold = W_a @ W_mu  # (3Hd, Hd): input share of a_{t-1} = W_mu h + b_mu
        # columns: [r,u pre-activations (2Hd) | candidate recurrent (Hd) | candidate input (Hd)]
        self.register_buffer(
            "W_step",
            torch.cat((W_h[: 2 * Hd] + fold[: 2 * Hd], W_h[2 * Hd :], fold[2 * Hd :]), 0).T.clone(),
        )
        self.register_buffer("W_zx", W_i[:, :zxd].T.clone())  # (zxd, 3Hd)
        self.register_buffer("W_a", W_a.T.clone())  # (3, 3Hd)
        self.register_buffer("c_mu", (W_a @ b_mu).clone())  # (3Hd,) input share of b_mu
        self.register_buffer("b_i", cell.bias_ih.detach().clone())
        self.register_buffer("b_h", b_h.clone())
        self.Hd = Hd

    def start(self, h_x, present, z) -> tuple[torch.Tensor, torch.Tensor]:
        """Step 0 (its fed-back velocity is ``a0(present)``, not a function of ``h``) and the
        per-row constant of every later step: ``h_0 (BS, Hd)``, ``c (BS, 4Hd)``."""
        m, Hd = self.model, self.Hd
        B, S, _ = z.shape
        zx = torch.cat((z, h_x[:, None].expand(B, S, h_x.shape[-1])), -1).reshape(B * S, -1)
        h = m.dec_init(zx)
        gz = zx @ self.W_zx + self.b_i  # (BS, 3Hd) constant input share
        a0 = m.a0(present)[:, None].expand(B, S, 3).reshape(B * S, 3)
        gi = gz + a0 @ self.W_a
        gh = h @ self.W_h0 + self.b_h
        r, u = torch.sigmoid(gi[:, : 2 * Hd] + gh[:, : 2 * Hd]).split(Hd, -1)
        n = torch.tanh(gi[:, 2 * Hd :] + r * gh[:, 2 * Hd :])
        h = n + u * (h - n)
        b_hn = self.b_h[2 * Hd :].expand(h.shape[0], Hd)
        c = torch.cat(((gz + self.c_mu)[:, : 2 * Hd] + self.b_h[: 2 * Hd], b_hn), -1)
        return h, torch.cat((c, (gz + self.c_mu)[:, 2 * Hd :]), -1)

    def steps(self, h, c, n: int) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """``n`` more steps from ``h (BS, Hd)``: the last hidden state and all ``n`` of them.

        Each step is one Gemm (recurrent + folded feedback + all constant terms), one Split
        into the four Hd-wide blocks [r | u | candidate recurrent | candidate input] and the
        gate arithmetic: 10 graph nodes, so the runtime's per-node cost stays small beside the
        ``(Hd x 4Hd)`` matrix-vector product."""
        hs = []
        for _ in range(n):
            r, u, nh, nx = torch.addmm(c, h, self.W_step).split(self.Hd, -1)
            g = torch.tanh(nx + torch.sigmoid(r) * nh)
            h = g + torch.sigmoid(u) * (h - g)
            hs.append(h)
        return h, hs

    def heads(self, H, origin) -> tuple[torch.Tensor, ...]:
        """Hidden states ``H (B, S, T, Hd)`` -> the decoder outputs (module docstring)."""
        m, cfg = self.model, self.model.cfg
        mu = m.mu(H)
        chol = cholesky_factor(m.log_sigma(H), torch.tanh(m.corr(H)), cfg.min_corr_det) / cfg.scale
        positions = m.positions(mu, origin * cfg.scale)
        position_cov = cfg.dt**2 * torch.cumsum(chol @ chol.transpose(-1, -2), 2)
        return positions, mu / cfg.scale, chol, position_cov

    def forward(self, h_x, present, origin, z) -> tuple[torch.Tensor, ...]:
        B, S, _ = z.shape
        h, c = self.start(h_x, present, z)
        _, hs = self.steps(h, c, self.horizon - 1)
        H = torch.cat([h, *hs], -1).reshape(B, S, self.horizon, self.Hd)
        return self.heads(H, origin)

    @property
    def W_h0(self) -> torch.Tensor:
        return self.model.dec_cell.weight_hh.detach().T


class _DecoderStart(nn.Module):
    """Chunked decoding, part 1: step 0 and the step constant (``decoder_start`` half)."""

    def __init__(self, dec: _MeanDecoder) -> None:
        super().__init__()
        self.dec = dec

    def forward(self, h_x, present, z) -> tuple[torch.Tensor, torch.Tensor]:
        return self.dec.start(h_x, present, z)


class _DecoderChunk(nn.Module):
    """Chunked decoding, part 2: ``n`` more steps (``decoder_chunk`` half); the hidden states
    come out as ``(BS, n, Hd)``."""

    def __init__(self, dec: _MeanDecoder, n: int) -> None:
        super().__init__()
        self.dec, self.n = dec, n

    def forward(self, h, c) -> tuple[torch.Tensor, torch.Tensor]:
        h, hs = self.dec.steps(h, c, self.n)
        return h, torch.cat(hs, -1).reshape(-1, self.n, self.dec.Hd)


class _DecoderHeads(nn.Module):
    """Chunked decoding, part 3: hidden states ``(B, S, T, Hd)`` -> the decoder's outputs."""

    def __init__(self, dec: _MeanDecoder) -> None:
        super().__init__()
        self.dec = dec

    def forward(self, H, origin) -> tuple[torch.Tensor, ...]:
        return self.dec.heads(H, origin)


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
    """The six sub-graphs (encoder, decoder, sampler, decoder start/chunk/heads), traced from
    ``model`` with symbolic batch, mode and sample axes."""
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
    enc = _to_onnx(_Encoder(model).eval(), enc_args, enc_inputs, enc_outputs, dyn, opset)
    S_args = (
        torch.zeros(B, cfg.enc_hidden),
        torch.zeros(B, cfg.input_dim),
        torch.zeros(B, 3),
        torch.zeros(B, S, cfg.K),
    )
    mean_dec = _MeanDecoder(model, horizon).eval()
    dec = _to_onnx(mean_dec, S_args, DECODER_INPUTS, DECODER_OUTPUTS, dyn, opset)
    Hd = mean_dec.Hd
    dyn |= {n: {0: "rows"} for n in (*START_OUTPUTS, *CHUNK_INPUTS, *CHUNK_OUTPUTS)}
    dyn |= {n: {0: "batch", 1: "modes", 2: "steps"} for n in ("heads_hs", *HEADS_OUTPUTS)}
    start = _to_onnx(
        _DecoderStart(mean_dec).eval(),
        (S_args[0], S_args[1], S_args[3]),
        START_INPUTS,
        START_OUTPUTS,
        dyn,
        opset,
    )
    chunk = _to_onnx(
        _DecoderChunk(mean_dec, decode_chunk).eval(),
        (torch.zeros(B * S, Hd), torch.zeros(B * S, 4 * Hd)),
        CHUNK_INPUTS,
        CHUNK_OUTPUTS,
        dyn,
        opset,
    )
    heads = _to_onnx(
        _DecoderHeads(mean_dec).eval(),
        (torch.zeros(B, S, horizon, Hd), torch.zeros(B, 3)),
        HEADS_INPUTS,
        HEADS_OUTPUTS,
        dyn,
        opset,
    )
    smp = _to_onnx(
        _Sampler(model, horizon).eval(),
        (*S_args, torch.zeros(B, S, horizon, 3)),
        SAMPLER_INPUTS,
        SAMPLER_OUTPUTS,
        dyn,
        opset,
    )
    return [enc, dec, smp, start, chunk, heads]


def _merge(graphs: list):
    """One graph from :func:`_trace`'s six."""
    import onnx

    enc, dec, smp, start, chunk, heads = graphs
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
    for part, names, links in (
        (parts[2], SAMPLER_OUTPUTS, link),
        (parts[3], START_OUTPUTS, link[:2]),
        (parts[4], CHUNK_OUTPUTS, []),
        (parts[5], HEADS_OUTPUTS, link[2:]),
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
