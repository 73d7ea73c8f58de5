"""The Robot Trajectron CVAE (docs/sources.md#model) and the residual-LSTM baseline, in PyTorch.

Units: public inputs and outputs are SI (history states ``[p [m], v [m/s], a [m/s^2]]``,
positions [m]). Inside, everything is in the original code's *model units*, metres × 15
(:attr:`RTConfig.scale`), and standardised by the hand-set constants ``std`` — the ×15 lives
here and in the exported graph, nowhere else.

Shapes: B batch, H = 8 history frames, T = 12 future steps, K = 25 latent classes, S decodes
per window (1 most-likely, K modes or N samples).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rtctl.errors import ConfigError
from rtctl.features import GOAL_SLOTS, HISTORY, HORIZON, INPUT_DIM, MODEL_DT, STATE_DIM

LOG_2PI = math.log(2 * math.pi)


@dataclass(frozen=True)
class RTConfig:
    """Architecture and unit facts of the RT model (defaults: the authors' config.json)."""

    K: int = 25
    history: int = 8
    horizon: int = 12
    enc_hidden: int = 32
    fut_hidden: int = 32
    p_hidden: int = 32
    dec_hidden: int = 128
    enc_dropout: float = 0.25
    p_dropout: float = 0.1
    scale: float = 15.0
    dt: float = 0.1
    std: tuple[float, ...] = (3.0, 3.0, 3.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0)
    min_corr_det: float = 1e-4
    #: Also feed each frame's absolute position (not in the paper; see ``standardise``).
    absolute_position: bool = False
    #: Centre [m] and spread [m] that standardise the absolute position.
    workspace_center: tuple[float, float, float] = (0.45, 0.0, 0.3)
    workspace_std: float = 0.2
    #: Also feed each frame's operator input frame (not in the paper; see ``standardise``).
    user_input: bool = False
    #: Also read the goal candidates (the cubes on the table; not in the paper; see
    #: :meth:`RobotTrajectron.fuse_goals`).
    goal_input: bool = False
    #: Width of the goal encoder.
    goal_hidden: int = 32

    def __post_init__(self) -> None:
        # history, horizon and dt are the model facts (rtctl.features): the training windows and
        # the runtime buffer use those, so a config that contradicts them would train one model
        # and describe another in its exported metadata
        for name, want in (("history", HISTORY), ("horizon", HORIZON), ("dt", MODEL_DT)):
            got = getattr(self, name)
            if abs(got - want) > 1e-12:
                raise ConfigError(
                    f"RTConfig.{name}={got!r}: fixed at {want!r} by the model facts "
                    f"(rtctl.features), which the training windows and the runtime use"
                )

    @property
    def input_dim(self) -> int:
        """Channels per standardised history frame: 9, +3 with :attr:`absolute_position`,
        +4 with :attr:`user_input`."""
        return STATE_DIM + 3 * self.absolute_position + INPUT_DIM * self.user_input

    @property
    def history_dim(self) -> int:
        """Channels per SI history frame the model reads: 9 states, or 13 (states and the
        input frame) with :attr:`user_input`."""
        return STATE_DIM + INPUT_DIM * self.user_input

    def to_dict(self) -> dict:
        return asdict(self)


def standardise(
    history: torch.Tensor, cfg: RTConfig
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """SI history ``(B, H, 9)`` or ``(B, H, 13)`` (NaN-padded on the left) -> model inputs.

    Returns ``x_st (B, H, D)`` (padding -> 0), ``mask (B, H)`` (1 = valid), the present
    standardised state ``(B, D)`` = ``[0, 0, 0, v/2, a]`` in units, and the integration origin
    ``p0 (B, 3)`` in units (the present position). ``D`` = :attr:`RTConfig.input_dim`.

    The paper's model sees positions only relative to the present one, so it cannot tell how
    high above the table the hand is, nor where in the workspace. With
    ``cfg.absolute_position`` three channels ``(p - workspace_center) / workspace_std`` are
    appended to every frame (base frame, so the model is tied to the workspace it was trained
    in; the README's design section discusses this).

    With ``cfg.user_input`` the operator's input frame of every history frame
    (:func:`rtctl.features.input_frame`: the commanded velocity over ``v_max`` and a 1 for
    "known") is appended as it is; a 9-channel history reads as "input unknown" (zeros). The
    predictor then knows what the operator holds now, which the motion shows only a few frames
    later.
    """
    user = history[..., STATE_DIM : STATE_DIM + INPUT_DIM] if cfg.user_input else None
    if user is not None and user.shape[-1] < INPUT_DIM:
        user = torch.zeros_like(history[..., :INPUT_DIM])
    history = history[..., :STATE_DIM]
    x = history * cfg.scale
    p0 = x[:, -1, :3]
    std = x.new_tensor(cfg.std)
    offset = torch.cat((p0, torch.zeros_like(x[:, -1, 3:])), dim=-1)
    x_st = (x - offset[:, None, :]) / std
    if cfg.absolute_position:
        c = x.new_tensor(cfg.workspace_center)
        x_st = torch.cat((x_st, (history[..., :3] - c) / cfg.workspace_std), -1)
    if user is not None:
        x_st = torch.cat((x_st, user), -1)
    mask = ~torch.isnan(x_st[..., 0])
    x_st = torch.nan_to_num(x_st, nan=0.0)
    return x_st, mask.to(x_st.dtype), x_st[:, -1], p0


def goal_features(history: torch.Tensor, cfg: RTConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """The goal candidates a window carries, relative to the present position.

    ``history (B, H, 13 + 3 M [+ 1])``: channels ``13 + 3 m : 16 + 3 m`` of the present (last)
    frame hold candidate ``m``'s position [m], base frame, NaN for an empty slot, ``M`` =
    :data:`rtctl.features.GOAL_SLOTS` (or 0) (:data:`export.windows.FRAME_DIM`; a last, goal
    label channel is not read). Returns ``g_st (B, M, 3)`` = ``(g - p) / 0.2 m`` (the
    scale of the standardised positions; 0 for empty slots) and ``g_mask (B, M)`` (1 = a
    candidate). A history without goal channels has ``M = 0``.
    """
    lo = STATE_DIM + INPUT_DIM
    B = history.shape[0]
    g = history[:, -1, lo : lo + 3 * GOAL_SLOTS]
    g = g[:, : 3 * (g.shape[-1] // 3)].reshape(B, -1, 3)
    rel = (g - history[:, -1, None, :3]) * (cfg.scale / cfg.std[0])
    mask = ~torch.isnan(rel[..., 0])
    return torch.nan_to_num(rel, nan=0.0), mask.to(rel.dtype)


def cholesky_factor(
    log_sigma: torch.Tensor, corr: torch.Tensor, min_det: float = 1e-4
) -> torch.Tensor:
    """Analytic Cholesky factor ``L (..., 3, 3)`` of the covariance with standard deviations
    ``exp(log_sigma) (..., 3)`` and correlations ``corr = (rho_xy, rho_xz, rho_yz) (..., 3)``.

    ``1 - rho_xy^2`` and the correlation determinant are clamped to ``>= min_det``.
    """
    s = torch.exp(log_sigma)
    sx, sy, sz = s.unbind(-1)
    rxy, rxz, ryz = corr.unbind(-1)
    one_m = torch.clamp(1 - rxy**2, min=min_det)
    det = torch.clamp(1 - rxy**2 - rxz**2 - ryz**2 + 2 * rxy * rxz * ryz, min=min_det)
    r1 = torch.sqrt(one_m)
    zero = torch.zeros_like(sx)
    rows = (
        torch.stack((sx, zero, zero), -1),
        torch.stack((sy * rxy, sy * r1, zero), -1),
        torch.stack((sz * rxz, sz * (ryz - rxy * rxz) / r1, sz * torch.sqrt(det) / r1), -1),
    )
    return torch.stack(rows, -2)


def gaussian_log_prob(
    y: torch.Tensor, mu: torch.Tensor, L: torch.Tensor, compat_det_bug: bool = False
) -> torch.Tensor:
    """``log N(y; mu, L L^T)`` over the last axis (3-D), by forward substitution.

    With ``compat_det_bug`` the normaliser uses ``det(Sigma)`` in place of ``log det(Sigma)``,
    as the authors' code does (spec §7.1) — not a likelihood; for A/B comparison only.
    """
    d = y - mu
    l11, l21, l22 = L[..., 0, 0], L[..., 1, 0], L[..., 1, 1]
    l31, l32, l33 = L[..., 2, 0], L[..., 2, 1], L[..., 2, 2]
    u1 = d[..., 0] / l11
    u2 = (d[..., 1] - l21 * u1) / l22
    u3 = (d[..., 2] - l31 * u1 - l32 * u2) / l33
    maha = u1**2 + u2**2 + u3**2
    if compat_det_bug:
        norm = 0.5 * (l11 * l22 * l33) ** 2
    else:
        norm = torch.log(l11) + torch.log(l22) + torch.log(l33)
    return -0.5 * maha - norm - 1.5 * LOG_2PI


def masked_lstm(
    cell: nn.LSTMCell, x: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Run ``cell`` over ``x (B, H, D)`` from a zero state; frames with ``mask (B, H)`` = 0 keep
    the state unchanged. With left padding this equals running on the valid frames only
    (packed-sequence semantics) in a fixed-length, exportable loop. Returns ``(h, c)``."""
    h = x.new_zeros(x.shape[0], cell.hidden_size)
    c = torch.zeros_like(h)
    for k in range(x.shape[1]):
        h1, c1 = cell(x[:, k], (h, c))
        m = mask[:, k : k + 1]
        h, c = m * h1 + (1 - m) * h, m * c1 + (1 - m) * c
    return h, c


class RobotTrajectron(nn.Module):
    """History LSTM -> categorical latent (K) -> GRU decoder -> per-step 3-D Gaussians over
    velocity, integrated to positions (single integrator)."""

    def __init__(self, cfg: RTConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or RTConfig()
        d = cfg.input_dim
        self.hist_cell = nn.LSTMCell(d, cfg.enc_hidden)
        self.fut_lstm = nn.LSTM(3, cfg.fut_hidden, batch_first=True, bidirectional=True)
        self.fut_h0 = nn.Linear(d, cfg.fut_hidden)
        self.fut_c0 = nn.Linear(d, cfg.fut_hidden)
        self.p_z = nn.Sequential(
            nn.Linear(cfg.enc_hidden, cfg.p_hidden),
            nn.ReLU(),
            nn.Dropout(cfg.p_dropout),
            nn.Linear(cfg.p_hidden, cfg.K),
        )
        self.q_z = nn.Linear(cfg.enc_hidden + 4 * cfg.fut_hidden, cfg.K)
        self.a0 = nn.Linear(d, 3)
        zx = cfg.K + cfg.enc_hidden
        self.dec_init = nn.Linear(zx, cfg.dec_hidden)
        self.dec_cell = nn.GRUCell(zx + 3, cfg.dec_hidden)
        self.mu = nn.Linear(cfg.dec_hidden, 3)
        self.log_sigma = nn.Linear(cfg.dec_hidden, 3)
        self.corr = nn.Linear(cfg.dec_hidden, 3)
        if cfg.goal_input:
            E, G = cfg.enc_hidden, cfg.goal_hidden
            self.goal_key = nn.Sequential(
                nn.Linear(3 + E, G), nn.ReLU(), nn.Linear(G, G), nn.ReLU()
            )
            self.goal_score = nn.Linear(G, 1)
            self.goal_out = nn.Linear(G, E)

    # -- encoders ----------------------------------------------------------------------------
    def encode(
        self,
        x_st: torch.Tensor,
        mask: torch.Tensor,
        goals: tuple[torch.Tensor, torch.Tensor] | None = None,
        logits_out: list | None = None,
    ) -> torch.Tensor:
        """History encoding ``(B, enc_hidden)``: the LSTM state after the last valid frame,
        with ``cfg.goal_input`` and ``goals`` (:func:`goal_features`) the goal context added.

        Padded (left) frames keep the zero state, which equals running on the valid frames only
        (packed-sequence semantics) and exports as a fixed 8-step graph.
        """
        h, _ = masked_lstm(self.hist_cell, x_st, mask)
        if self.cfg.goal_input and goals is not None:
            h = self.fuse_goals(h, *goals, logits_out=logits_out)
        return F.dropout(h, self.cfg.enc_dropout, self.training)

    def fuse_goals(
        self,
        h: torch.Tensor,
        g_st: torch.Tensor,
        g_mask: torch.Tensor,
        logits_out: list | None = None,
    ) -> torch.Tensor:
        """``h (B, E)`` plus the goal context: each candidate ``g_st (B, M, 3)`` is encoded
        with the history (``e_m = f(g_m, h)``), scored (``s_m = w . e_m``), and the
        softmax-weighted sum over the candidates of ``g_mask (B, M)`` is mapped back to
        ``E`` and added. Permutation-invariant over the candidates; no candidate: ``h``
        unchanged. A learned inverse planner: which cube the motion so far heads for, read
        by the decoder and the prior. The scores are also the model's goal belief: with
        ``loss.goal_ce`` trained on the goal the operator aims at, ``softmax(s)`` is a learned
        posterior over the candidates (appended to ``logits_out`` when given)."""
        B, M, _ = g_st.shape
        e = self.goal_key(torch.cat((g_st, h[:, None].expand(B, M, h.shape[-1])), -1))
        s = self.goal_score(e)[..., 0]
        s = torch.where(g_mask > 0.5, s, torch.full_like(s, -1e4))
        if logits_out is not None:
            logits_out.append(s)
        a = torch.softmax(s, -1) * g_mask
        total = a.sum(-1, keepdim=True)
        a = a / torch.clamp(total, min=1e-6)
        ctx = self.goal_out((a[..., None] * e).sum(1))
        return h + ctx * (total > 0.5).to(h.dtype)

    def prior_logits(self, h_x: torch.Tensor) -> torch.Tensor:
        """Zero-mean logits of p(z|x), ``(B, K)``."""
        lg = self.p_z(h_x)
        return lg - lg.mean(-1, keepdim=True)

    def posterior_logits(
        self, h_x: torch.Tensor, y_st: torch.Tensor, present: torch.Tensor
    ) -> torch.Tensor:
        """Zero-mean logits of q(z|x, y), ``(B, K)``.

        ``y_st (B, T, 3)`` is the standardised future velocity; ``present (B, D)`` the present
        standardised state, which initialises the forward LSTM direction.
        """
        B = y_st.shape[0]
        h0 = torch.stack((self.fut_h0(present), y_st.new_zeros(B, self.cfg.fut_hidden)))
        c0 = torch.stack((self.fut_c0(present), y_st.new_zeros(B, self.cfg.fut_hidden)))
        _, (h, c) = self.fut_lstm(y_st, (h0, c0))
        y_e = torch.cat((h[0], h[1], c[0], c[1]), -1)
        y_e = F.dropout(y_e, self.cfg.enc_dropout, self.training)
        lg = self.q_z(torch.cat((h_x, y_e), -1))
        return lg - lg.mean(-1, keepdim=True)

    # -- decoder -----------------------------------------------------------------------------
    def decode(
        self,
        h_x: torch.Tensor,
        z: torch.Tensor,
        present: torch.Tensor,
        eps: torch.Tensor | None,
        horizon: int | None = None,
    ) -> dict[str, torch.Tensor]:
        """Decode ``S`` futures per window.

        Args:
            h_x: ``(B, enc_hidden)``.
            z: ``(B, S, K)`` one-hot latent classes.
            present: ``(B, D)`` present standardised state.
            eps: ``(B, S, T, 3)`` standard normal noise for the fed-back sample
                ``a = mu + L eps``; ``None`` feeds back the mean.

        Returns ``mu``, ``L`` (``(B, S, T, 3)``, ``(B, S, T, 3, 3)``, velocity in units/s) and
        ``a`` (the fed-back velocities, ``(B, S, T, 3)``).
        """
        cfg = self.cfg
        T = horizon or cfg.horizon
        B, S, _ = z.shape
        zx = torch.cat((z, h_x[:, None].expand(B, S, h_x.shape[-1])), -1).reshape(B * S, -1)
        h = self.dec_init(zx)
        a = self.a0(present)[:, None].expand(B, S, 3).reshape(B * S, 3)
        mus, Ls, acts = [], [], []
        for t in range(T):
            h = self.dec_cell(torch.cat((zx, a), -1), h)
            mu = self.mu(h)
            L = cholesky_factor(self.log_sigma(h), torch.tanh(self.corr(h)), cfg.min_corr_det)
            if eps is not None:
                a = mu + (L * eps[:, :, t].reshape(B * S, 1, 3)).sum(-1)
            else:
                a = mu
            mus.append(mu)
            Ls.append(L)
            acts.append(a)
        return {
            "mu": torch.stack(mus, 1).reshape(B, S, T, 3),
            "L": torch.stack(Ls, 1).reshape(B, S, T, 3, 3),
            "a": torch.stack(acts, 1).reshape(B, S, T, 3),
        }

    def positions(self, a: torch.Tensor, p0: torch.Tensor) -> torch.Tensor:
        """Integrate velocities ``(B, S, T, 3)`` [units/s] from ``p0 (B, 3)`` -> positions [m]."""
        return (p0[:, None, None] + self.cfg.dt * torch.cumsum(a, 2)) / self.cfg.scale

    @torch.no_grad()
    def predict(
        self,
        history: torch.Tensor,
        mode: str = "ml",
        n_samples: int = 20,
        generator: torch.Generator | None = None,
    ) -> dict[str, torch.Tensor]:
        """Predict futures for SI histories ``(B, H, 9)``.

        Modes: ``"ml"`` most likely (argmax p(z|x), mean feedback, S = 1); ``"modes"`` every
        latent class with mean feedback (S = K), weighted by p(z|x); ``"samples"`` ``n_samples``
        seeded draws of z ~ p(z|x) and of the fed-back Gaussian noise (S = n_samples).

        Returns ``pos (B, S, T, 3)`` [m], ``weights (B, S)``, ``mu``/``L`` (units/s) and
        ``prob (B, K)``.
        """
        x_st, mask, present, p0 = standardise(history, self.cfg)
        h_x = self.encode(x_st, mask, goal_features(history, self.cfg))
        logits = self.prior_logits(h_x)
        prob = torch.softmax(logits, -1)
        B, K = prob.shape
        eye = torch.eye(K, device=prob.device, dtype=prob.dtype)
        eps = None
        if mode == "ml":
            z = eye[prob.argmax(-1)][:, None]
            w = prob.gather(1, prob.argmax(-1, keepdim=True))
        elif mode == "modes":
            z = eye[None].expand(B, K, K)
            w = prob
        elif mode == "samples":
            idx = torch.multinomial(prob, n_samples, replacement=True, generator=generator)
            z = eye[idx]
            w = torch.full((B, n_samples), 1.0 / n_samples, dtype=prob.dtype)
            eps = torch.randn(
                B, n_samples, self.cfg.horizon, 3, generator=generator, dtype=prob.dtype
            )
        else:
            raise ValueError(f"mode {mode!r}; expected 'ml', 'modes' or 'samples'")
        out = self.decode(h_x, z, present, eps)
        out["pos"] = self.positions(out["a"], p0)
        out["weights"] = w
        out["prob"] = prob
        return out


class ResidualLSTM(nn.Module):
    """The paper's "vanilla residual LSTM" baseline (spec §4): LSTM(9 -> 128) over the
    standardised history, an autoregressive LSTMCell(128) decoder fed its previous velocity, a
    linear velocity head; positions integrated from the present position."""

    def __init__(self, cfg: RTConfig | None = None, hidden: int = 128) -> None:
        super().__init__()
        self.cfg = cfg or RTConfig()
        self.hidden = hidden
        self.enc = nn.LSTMCell(self.cfg.input_dim, hidden)
        self.dec = nn.LSTMCell(3, hidden)
        self.head = nn.Linear(hidden, 3)
        self.a0 = nn.Linear(self.cfg.input_dim, 3)

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Velocities ``(B, T, 3)`` [units/s] and positions ``(B, T, 3)`` [m]."""
        cfg = self.cfg
        x_st, mask, present, p0 = standardise(history, cfg)
        h, c = masked_lstm(self.enc, x_st, mask)
        a = self.a0(present)
        vs = []
        for _ in range(cfg.horizon):
            h, c = self.dec(a, (h, c))
            a = self.head(h)
            vs.append(a)
        v = torch.stack(vs, 1)
        pos = (p0[:, None] + cfg.dt * torch.cumsum(v, 1)) / cfg.scale
        return v, pos


class DirectMLP(nn.Module):
    """A plain regressor baseline: the 8-frame standardised history (and its mask), flattened,
    through a 2-hidden-layer MLP to the 12 future positions relative to the present [units]."""

    def __init__(self, cfg: RTConfig | None = None, hidden: int = 256) -> None:
        super().__init__()
        self.cfg = cfg = cfg or RTConfig()
        self.net = nn.Sequential(
            nn.Linear(cfg.history * (cfg.input_dim + 1), hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, cfg.horizon * 3),
        )

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Velocities ``(B, T, 3)`` [units/s] (differences of the positions) and positions [m]."""
        cfg = self.cfg
        x_st, mask, _, p0 = standardise(history, cfg)
        inp = torch.cat((x_st, mask[..., None]), -1).flatten(1)
        rel = self.net(inp).reshape(-1, cfg.horizon, 3)  # units, relative to p0
        pos_u = p0[:, None] + rel
        prev = torch.cat((p0[:, None], pos_u[:, :-1]), 1)
        return (pos_u - prev) / cfg.dt, pos_u / cfg.scale


class ExponentialVelocity(nn.Module):
    """The controller-aware extrapolation baseline: the present velocity decaying as
    ``exp(-k t)``, ``p(t) = p + v (1 - exp(-k t)) / k`` (the MMC servo converges roughly
    exponentially). ``k`` [1/s] is fitted on the training split (``rtctl train --model exp``)."""

    def __init__(self, cfg: RTConfig | None = None, k: float = 0.7) -> None:
        super().__init__()
        self.cfg = cfg or RTConfig()
        self.register_buffer("k", torch.tensor(float(k)))

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Velocities ``(B, T, 3)`` [units/s] and positions ``(B, T, 3)`` [m]."""
        cfg = self.cfg
        p, v = history[:, -1, :3], history[:, -1, 3:6]
        t = cfg.dt * torch.arange(1, cfg.horizon + 1, dtype=history.dtype)[None, :, None]
        k = self.k.to(history.dtype)
        pos = p[:, None] + v[:, None] * (1 - torch.exp(-k * t)) / k
        prev = torch.cat((p[:, None], pos[:, :-1]), 1)
        return (pos - prev) * cfg.scale / cfg.dt, pos
