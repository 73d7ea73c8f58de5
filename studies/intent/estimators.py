"""The goal estimators replayed on a recording: RT on the controller's history, MaxEnt IOC fed
velocities from positions or buttons, the recursive fusion of RT's scores, and the scoring
rule (a strict argmax; ties count as wrong)."""

from __future__ import annotations

import numpy as np

from rtctl.errors import ConfigError
from studies.intent.settings import OUTLIER, TIE_RTOL


def histories(path: np.ndarray, jump: float) -> list[np.ndarray]:
    """The controller's history at each tick of ``path (T, 3)`` [m]: ``T`` arrays ``(n, 3)``
    from the same :class:`rtctl.history.HistoryBuffer` the controller samples (the last
    ``HISTORY_KEPT`` positions, started over after a jump of more than ``jump`` [m])."""
    from rtctl.history import HistoryBuffer

    buf = HistoryBuffer(jump)
    out = []
    for x in np.asarray(path, dtype=np.float64):
        buf.push(x)
        out.append(buf.positions())
    return out


def rt_scores(predictor, path: np.ndarray, goals: np.ndarray, cfg) -> np.ndarray:
    """RT's goal belief ``(T, G)`` at every tick of ``path (T, 3)`` [m] for ``goals (G, 3)`` [m].

    ``cfg``: the :class:`rtctl.ControllerConfig` whose ``goal_modes``, ``goal`` and
    ``history_reset_jump`` are used. Ticks whose history has fewer than ``MIN_HISTORY``
    positions keep the previous belief (the controller's initial 0.01/G at the start). The
    ticks' histories (:func:`histories`) are encoded and decoded as one batch; each is the
    controller's ``encode`` / ``decode`` / ``goals_from_prediction`` of that history, at every
    tick rather than the controller's every ``predict_every``-th.
    """
    from rtctl.features import MIN_HISTORY
    from rtctl.goals import goals_from_prediction

    T, G = len(path), len(goals)
    out = np.full((T, G), 0.01 / G)
    hist = histories(path, cfg.history_reset_jump)
    ticks = [t for t in range(T) if len(hist[t]) >= MIN_HISTORY]
    if ticks:
        states = np.stack([predictor.states(hist[t]) for t in ticks])
        # a goal-aware model reads the table's cubes, as the controller's belief gives them
        g = np.broadcast_to(goals, (len(ticks), G, 3)) if predictor.goal_input else None
        batch = predictor.decode(predictor.encode_states(states, g), cfg.goal_modes)
        have = np.zeros(T, dtype=bool)
        for i, t in enumerate(ticks):
            out[t] = goals_from_prediction(batch[i], goals, cfg.goal).probs
            have[t] = True
        for t in range(1, T):  # hold the last belief where no prediction ran
            if not have[t]:
                out[t] = out[t - 1]
    return out


def position_velocities(path: np.ndarray, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """MaxEnt's user velocity derived from the replayed positions (spec §3.3).

    Returns ``v_u (T, 3)`` [m/s], ``v_u[t] = v_max unit(path[t + 1] - path[t])``, and ``active
    (T,)`` bool, True where that displacement is non-zero (the analogue of a held button). The
    last tick has no successor: ``v_u = 0``, inactive (no update). The ×1.3 command gain is
    *not* applied: ``MaxEntPredictor.update`` applies ``MaxEntConfig.command_gain`` itself."""
    from rtctl.assist import unit

    path = np.asarray(path, dtype=np.float64)
    v = np.zeros_like(path)
    for t in range(len(path) - 1):
        v[t] = v_max * unit(path[t + 1] - path[t])
    return v, np.any(v != 0.0, axis=1)


def filter_probs(
    scores: np.ndarray, path: np.ndarray, goals: np.ndarray, v_max: float, cfg, every: int = 2
) -> np.ndarray:
    """The shipped recursive Bayes filter (:mod:`rtctl.belief_filter`, parameters ``cfg``, a
    :class:`~rtctl.belief_filter.BeliefFilterConfig`) replayed ``(T, G)``: per tick the hazard
    and the motion likelihood of the same position-derived command MaxEnt gets
    (:func:`position_velocities`), and RT's goal map ``scores[t]`` pooled every ``every``-th
    tick (the controller's ``predict_every``). Uniform before the first update."""
    from rtctl.belief_filter import map_loglik, motion_loglik, pool, predict

    v, active = position_velocities(path, v_max)
    T, G = scores.shape
    b = np.full(G, 1.0 / G)
    out = np.empty((T, G))
    last = None
    for t in range(T):
        held = last is not None and bool(np.array_equal(v[t], last))
        last = v[t]
        if active[t] and G > 1:
            ll = motion_loglik(path[t], v[t], goals, cfg)
            b = pool(predict(b, cfg.hazard), cfg.repeat * ll if held else ll)
            if cfg.alpha > 0 and t % every == 0:
                b = pool(b, map_loglik(scores[t], cfg.alpha, cfg.outlier))
        out[t] = b
    return out


def button_velocities(buttons: np.ndarray, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """MaxEnt's user velocity from the recorded buttons, as the controller's maxent mode forms
    it: ``v_u (T, 3)`` = ``user_velocity(buttons, v_max)`` [m/s], ``active (T,)`` = a button
    held."""
    from rtctl.assist import user_velocity

    b = np.clip(np.asarray(buttons), -1, 1)
    v = np.array([user_velocity(x, v_max) for x in b]).reshape(-1, 3)
    return v, np.any(b != 0, axis=1)


def maxent_probs(
    path: np.ndarray,
    buttons: np.ndarray | None,
    goals: np.ndarray,
    mcfg,
    v_max: float,
    source: str = "buttons",
) -> np.ndarray:
    """MaxEnt-IOC belief ``(T, G)`` after each tick: reset at ``path[0]`` [m], then on every
    active tick ``t`` ``MaxEntPredictor(goals, mcfg).update(path[t], v_u[t])`` (the belief is
    held on inactive ticks, the controller's maxent-mode cadence).

    ``source="buttons"``: ``v_u``, active from :func:`button_velocities` of ``buttons (T, 3)``;
    ``source="positions"`` (the spec's protocol): from :func:`position_velocities` of ``path``
    (``buttons`` unused)."""
    from rtctl.intent import MaxEntPredictor

    if source == "positions":
        v, active = position_velocities(path, v_max)
    elif source == "buttons":
        if buttons is None or len(buttons) != len(path):
            raise ConfigError("maxent_probs: source='buttons' needs one button row per position")
        v, active = button_velocities(buttons, v_max)
    else:
        raise ConfigError(f"maxent_probs: source {source!r}; expected 'positions' or 'buttons'")
    m = MaxEntPredictor(goals, mcfg)
    m.reset(path[0])
    p = m.probs
    out = np.empty((len(path), len(goals)))
    for t, x in enumerate(path):
        if active[t]:
            p = m.update(x, v[t])
        out[t] = p
    return out


def fuse(scores: np.ndarray, lam: float, outlier: float = OUTLIER) -> np.ndarray:
    """Recursive Bayesian fusion with exponential forgetting of per-tick goal scores ``(T, G)``.

    Each tick's scores are normalised over the goals, ``q_t`` (uniform when they sum to 0: no
    information), and mixed with an outlier mass ``outlier`` per goal, so that one confident wrong
    prediction cannot veto a goal: ``L_t = (q_t + outlier) / (1 + G outlier)``. The belief is
    ``log b_t = lam log b_{t-1} + log L_t`` (normalised), ``b_{-1}`` uniform: a Bayes filter
    whose posterior is flattened by the power ``lam`` each tick (exponential forgetting), so
    evidence older than about ``1 / (1 - lam)`` ticks fades and a change of intent can win.
    A tick without information (a tie) keeps the argmax. ``lam = 0`` is the per-tick estimate.
    Returns ``(T, G)`` probabilities.
    """
    from rtctl.goals import fuse_step

    s = np.asarray(scores, dtype=np.float64)
    out = np.empty_like(s)
    b = np.zeros(s.shape[1])
    for t in range(len(s)):
        b, out[t] = fuse_step(b, s[t], lam, outlier)
    return out


def correct(probs: np.ndarray, truth: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """``(T,)`` bool: the intended goal ``truth[t]`` is *strictly* the argmax of ``probs[t]``.

    A tie (another goal within a relative ``rtol`` of the maximum, including an all-equal or
    all-zero belief) and a non-finite belief count as wrong."""
    p = np.asarray(probs, dtype=np.float64)
    top = p.max(axis=1)
    near = p >= (top * (1.0 - rtol))[:, None]
    hit = near[np.arange(len(p)), np.asarray(truth)]
    return hit & (near.sum(axis=1) == 1) & np.isfinite(top)


def ties(probs: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """``(T,)`` bool: two or more goals share the maximum of ``probs (T, G)`` (no decision)."""
    p = np.asarray(probs, dtype=np.float64)
    top = p.max(axis=1)
    return (p >= (top * (1.0 - rtol))[:, None]).sum(axis=1) > 1
