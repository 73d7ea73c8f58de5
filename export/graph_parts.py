"""What each part of the exported RT graph computes: the torch modules :mod:`export.onnx`
traces, one per part, from a trained :class:`export.model.RobotTrajectron` (same weights).

The whole halves (encoder, decoder, sampler), the decoder in chunks (start, chunk, heads) and
the per-cell parts a control loop can run one bounded call at a time: the encoder as its input
frames, one LSTM cell per frame and the goal context with the prior; the decoder one GRU step at
a time. Their tensor names are :mod:`rtctl.graph`'s.
"""

from __future__ import annotations

import torch
from torch import nn

from export.model import RobotTrajectron, cholesky_factor
from rtctl.features import STATE_DIM


class Encoder(nn.Module):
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

    def prep(self, history: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """SI history and mask -> the LSTM's input frames ``x_st (B, T, D)`` (zero where
        padded) and the present position in model units ``origin_u (B, 3)``."""
        cfg = self.model.cfg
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
        return torch.where(valid, x_st, torch.zeros_like(x_st)), origin_u

    def finish(
        self,
        h_x: torch.Tensor,
        origin: torch.Tensor,
        goals: torch.Tensor | None = None,
        goal_mask: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, ...]:
        """The LSTM's state after the last valid frame ``h_x (B, E)`` and the present
        position ``origin (B, 3)`` [m] -> ``(prior_probs, h_x)`` and, for a
        goal-aware model given candidates, the goal context added and ``goal_probs``."""
        m, cfg = self.model, self.model.cfg
        probs_g = None
        if cfg.goal_input and goals is not None and goal_mask is not None:
            # candidates relative to the present position, as export.model.goal_features
            g_st = (goals - origin[:, None]) * (cfg.scale / cfg.std[0])
            g_st = g_st * (goal_mask[..., None] > 0.5).to(g_st.dtype)
            logits: list[torch.Tensor] = []
            h_x = m.fuse_goals(h_x, g_st, goal_mask, logits)
            probs_g = torch.softmax(logits[0], -1) * goal_mask
        probs = torch.softmax(m.prior_logits(h_x), -1)
        return (probs, h_x) if probs_g is None else (probs, h_x, probs_g)

    def forward(
        self,
        history: torch.Tensor,
        mask: torch.Tensor,
        goals: torch.Tensor | None = None,
        goal_mask: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, ...]:
        x_st, origin_u = self.prep(history, mask)
        origin = origin_u / self.model.cfg.scale
        probs, h_x, *probs_g = self.finish(self.encode(x_st, mask), origin, goals, goal_mask)
        return (probs, h_x, x_st[:, -1], origin, *probs_g)


class EncoderFrames(nn.Module):
    """Encoder cells, part 1 (``encoder_frames``): SI history and mask -> the LSTM's input
    frames ``cells_x (B, T, D)`` (zero where padded), ``cells_present (B, D)`` and
    ``cells_origin (B, 3)`` [m] (the whole encoder's ``present`` and ``origin``)."""

    def __init__(self, enc: Encoder) -> None:
        super().__init__()
        self.enc = enc

    def forward(self, history, mask) -> tuple[torch.Tensor, ...]:
        x_st, origin_u = self.enc.prep(history, mask)
        return x_st, x_st[:, -1], origin_u / self.enc.model.cfg.scale


class EncoderCell(nn.Module):
    """Encoder cells, part 2 (``encoder_cell``): one frame ``cell_x (B, D)`` through the
    history LSTM from its state ``cell_h, cell_c (B, E)`` -> the next state. Run over the
    valid frames in order from a zero state, its last ``h`` is the whole encoder's LSTM output
    (the same sequence LSTM, one step at a time)."""

    def __init__(self, enc: Encoder) -> None:
        super().__init__()
        self.lstm = enc.lstm

    def forward(self, x, h, c) -> tuple[torch.Tensor, torch.Tensor]:
        _, (h1, c1) = self.lstm(x[:, None], (h[None], c[None]))
        return h1[0], c1[0]


class EncoderHead(nn.Module):
    """Encoder cells, part 3 (``encoder_head``): the LSTM's last state ``cells_h (B, E)`` and
    ``cells_origin (B, 3)`` [m] (and the goal candidates) -> ``cells_prior_probs``,
    ``cells_h_x`` (and ``cells_goal_probs``), as the whole encoder."""

    def __init__(self, enc: Encoder) -> None:
        super().__init__()
        self.enc = enc

    def forward(self, h, origin, goals=None, goal_mask=None) -> tuple[torch.Tensor, ...]:
        return self.enc.finish(h, origin, goals, goal_mask)


class Sampler(nn.Module):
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


class MeanDecoder(nn.Module):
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


class DecoderStart(nn.Module):
    """Chunked decoding, part 1: step 0 and the step constant (``decoder_start`` half)."""

    def __init__(self, dec: MeanDecoder) -> None:
        super().__init__()
        self.dec = dec

    def forward(self, h_x, present, z) -> tuple[torch.Tensor, torch.Tensor]:
        return self.dec.start(h_x, present, z)


class DecoderChunk(nn.Module):
    """Chunked decoding, part 2: ``n`` more steps (``decoder_chunk`` half); the hidden states
    come out as ``(BS, n, Hd)``."""

    def __init__(self, dec: MeanDecoder, n: int) -> None:
        super().__init__()
        self.dec, self.n = dec, n

    def forward(self, h, c) -> tuple[torch.Tensor, torch.Tensor]:
        h, hs = self.dec.steps(h, c, self.n)
        return h, torch.cat(hs, -1).reshape(-1, self.n, self.dec.Hd)


class DecoderStep(nn.Module):
    """Decoder cells (``decoder_step``): one more GRU step from ``step_h (BS, Hd)`` and the
    step constant ``step_c (BS, 4Hd)`` -> ``step_h_next``, a chunk of one step."""

    def __init__(self, dec: MeanDecoder) -> None:
        super().__init__()
        self.dec = dec

    def forward(self, h, c) -> torch.Tensor:
        return self.dec.steps(h, c, 1)[0]


class DecoderHeads(nn.Module):
    """Chunked decoding, part 3: hidden states ``(B, S, T, Hd)`` -> the decoder's outputs."""

    def __init__(self, dec: MeanDecoder) -> None:
        super().__init__()
        self.dec = dec

    def forward(self, H, origin) -> tuple[torch.Tensor, ...]:
        return self.dec.heads(H, origin)
