"""Training losses of the RT model (docs/sources.md#model, with the fixes of §7).

``loss = -(sum_t log p(y_t) - beta * KL + MI_p) + MSE_wta`` where
``log p(y_t) = logsumexp_z(log q(z|x,y) + log N(y_t; mu_zt, Sigma_zt))`` clamped at
``log_p_max``; KL(q||p) is batch-averaged and floored at ``kl_min`` (free bits); MI_p is the
mutual information of the prior; MSE_wta is the winner-takes-all MSE of the fed-back samples.
The MI and MSE terms are not in the paper; each term has a switch. ``compat_det_bug`` brings back
the authors' ``det`` in place of ``log det``.

Two of our own terms, off by default: ``prior_nll`` weights ``-log sum_z p(z|x) prod_t
N(y_t; mu_zt, Sigma_zt)``, the likelihood of the whole future under the *prior* mixture (the
mixture the deployed model uses), which teaches p(z|x) to rank the modes by how well they explain
a trajectory rather than only to match q; ``ml_mse`` weights the MSE of the prior's argmax mode,
decoded with the fed-back samples (``ml_feedback="sample"``) or, as the deployed most-likely
prediction is, with mean feedback (``"mean"``, one more decode of one mode); ``ml_ade`` weights
the most-likely path's own ADE (mean feedback, positions in model units, the mean over the
steps of the Euclidean distance, not its square). A squared error is least at the future's
mean, a hedge between "keep going" and "turn"; the ADE is least at its geometric median, which
goes with the likelier of the two: the metric the predictor is judged on.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from export.model import RobotTrajectron, gaussian_log_prob, goal_features, standardise
from export.windows import GOAL_LABEL


@dataclass(frozen=True)
class LossConfig:
    """Loss terms, schedules and their switches (defaults: the authors' code, det bug fixed)."""

    kl_min: float = 0.07
    log_p_max: float = 6.0
    beta_max: float = 100.0
    beta_center: float = 400.0
    beta_width: float = 100.0
    clip_min: float = 0.05
    clip_max: float = 5.0
    clip_center: float = 300.0
    clip_width: float = 60.0
    use_mi: bool = True
    use_wta_mse: bool = True
    compat_det_bug: bool = False
    prior_nll: float = 0.0
    ml_mse: float = 0.0
    ml_feedback: str = "sample"
    ml_ade: float = 0.0
    #: Weight of the goal classifier's cross-entropy (``rt.goal_input``; the goal encoder's
    #: scores against the goal the operator aims at, on operator windows; 0 = off).
    goal_ce: float = 0.0

    def beta(self, it: int) -> float:
        """KL weight at iteration ``it``."""
        return self.beta_max / (1 + math.exp(-(it - self.beta_center) / self.beta_width))

    def logit_clip(self, it: int) -> float:
        """Logit clamp at iteration ``it``."""
        return self.clip_min + (self.clip_max - self.clip_min) / (
            1 + math.exp(-(it - self.clip_center) / self.clip_width)
        )

    def to_dict(self) -> dict:
        return asdict(self)


def future_velocity_units(
    future: torch.Tensor, history: torch.Tensor, scale: float, dt: float
) -> torch.Tensor:
    """Backward-difference velocity ``(B, T, 3)`` [units/s] of the future positions [m], the
    first one taken from the present position (so integrating it reproduces the positions)."""
    p = torch.cat((history[:, -1:, :3], future), 1) * scale
    return (p[:, 1:] - p[:, :-1]) / dt


def rt_loss(
    model: RobotTrajectron, history: torch.Tensor, future: torch.Tensor, it: int, cfg: LossConfig
) -> tuple[torch.Tensor, dict[str, float]]:
    """Training loss of one batch (SI ``history (B, 8, 9)``, ``future (B, 12, 3)``)."""
    mc = model.cfg
    x_st, mask, present, _ = standardise(history, mc)
    y = future_velocity_units(future, history, mc.scale, mc.dt)  # labels (B, T, 3)
    y_st = y / y.new_tensor(mc.std[3:6])
    goals = goal_features(history, mc)
    goal_logits: list[torch.Tensor] = []
    h_x = model.encode(x_st, mask, goals, goal_logits)
    clip = cfg.logit_clip(it)
    p_lg = torch.clamp(model.prior_logits(h_x), -clip, clip)
    q_lg = torch.clamp(model.posterior_logits(h_x, y_st, present), -clip, clip)
    log_p, log_q = torch.log_softmax(p_lg, -1), torch.log_softmax(q_lg, -1)
    B, K = log_q.shape
    z = torch.eye(K, dtype=y.dtype)[None].expand(B, K, K)
    eps = torch.randn(B, K, mc.horizon, 3, dtype=y.dtype)
    out = model.decode(h_x, z, present, eps)
    lp = gaussian_log_prob(y[:, None], out["mu"], out["L"], cfg.compat_det_bug)  # (B, K, T)
    mix = torch.logsumexp(log_q[:, :, None] + lp, 1)  # (B, T)
    ll = torch.clamp(mix, max=cfg.log_p_max).sum(-1).mean()
    kl = (log_q.exp() * (log_q - log_p)).sum(-1).mean()
    kl = torch.clamp(kl, min=cfg.kl_min)
    loss = -ll + cfg.beta(it) * kl
    terms = {"ll": ll.item(), "kl": kl.item()}
    if cfg.use_mi:
        p = log_p.exp()
        pm = p.mean(0)
        mi = -(pm * torch.log(pm + 1e-12)).sum() + (p * log_p).sum(-1).mean()
        loss = loss - mi
        terms["mi"] = mi.item()
    if cfg.use_wta_mse:
        mse = ((out["a"] - y[:, None]) ** 2).mean((-1, -2)).min(1).values.mean()
        loss = loss + mse
        terms["mse"] = mse.item()
    if cfg.prior_nll:
        traj = torch.logsumexp(log_p + lp.sum(-1), 1).mean() / lp.shape[-1]
        loss = loss - cfg.prior_nll * traj
        terms["prior_ll"] = traj.item()
    if cfg.ml_mse:
        best = log_p.argmax(-1)
        if cfg.ml_feedback == "mean":  # decode the argmax mode as the deployed model does
            zb = torch.eye(K, dtype=y.dtype)[best][:, None]
            a_ml = model.decode(h_x, zb, present, None)["a"][:, 0]
        else:
            a_ml = out["a"][torch.arange(B), best]
        ml = ((a_ml - y) ** 2).mean()
        loss = loss + cfg.ml_mse * ml
        terms["ml_mse"] = ml.item()
    if cfg.ml_ade:
        best = model.prior_logits(h_x).argmax(-1)  # unclamped: the deployed model's argmax
        zb = torch.eye(K, dtype=y.dtype)[best][:, None]
        a_ml = model.decode(h_x, zb, present, None)["a"][:, 0]
        # displacements from the present [units]: the positions' ADE up to the scale
        err = torch.cumsum(a_ml - y, 1) * mc.dt
        ade = torch.sqrt((err**2).sum(-1) + 1e-12).mean()
        loss = loss + cfg.ml_ade * ade
        terms["ml_ade"] = ade.item()
    if cfg.goal_ce and goal_logits and history.shape[-1] > GOAL_LABEL:
        # the goal encoder's scores as a classifier of the goal the operator aims at now
        label = history[:, -1, GOAL_LABEL]
        known = (label >= 0) & (goals[1].sum(-1) > 0.5)
        if bool(known.any()):
            lg = torch.log_softmax(goal_logits[0][known], -1)
            ce = -lg.gather(1, label[known].long()[:, None]).mean()
            loss = loss + cfg.goal_ce * ce
            terms["goal_ce"] = ce.item()
    terms["loss"] = loss.item()
    return loss, terms


def nll_positions(
    model: RobotTrajectron, history: torch.Tensor, future: torch.Tensor
) -> torch.Tensor:
    """Negative log-likelihood ``(B,)`` [nats, per step, positions in m] of the true future
    under the predicted mixture: components z with weights p(z|x), mean feedback, position
    covariance ``Sigma_p,t = Sigma_p,t-1 + dt^2 Sigma_v,t`` (spec §3), averaged over the steps."""
    mc = model.cfg
    with torch.no_grad():
        out = model.predict(history, mode="modes")
        Sv = out["L"] @ out["L"].transpose(-1, -2)  # (B, K, T, 3, 3) units^2/s^2
        Sp = (mc.dt**2) * torch.cumsum(Sv, 2) / mc.scale**2  # m^2
        Lp = torch.linalg.cholesky(Sp)
        lp = gaussian_log_prob(future[:, None], out["pos"], Lp)  # (B, K, T)
        mix = torch.logsumexp(torch.log(out["prob"] + 1e-30)[:, :, None] + lp, 1)
        return -mix.mean(-1)
