"""Replaying a recorded trial through the controller's beliefs, and the per-tick evidence the
filter's calibration re-uses.

:func:`drive` steps any :class:`rtctl.belief.GoalBelief` as :class:`rtctl.Controller` does: at
every 0.1 s tick a history sample (``history="always"``) and ``steps_per_tick`` control steps
(the tick's step, then the ones a staged RT prediction spreads its work over), the user's
velocity (and the history's input frame) formed from the recorded input as the controller
forms them. So RT's grid map is the
controller's own :class:`~rtctl.belief.RTBelief` (a prediction every 2nd sample, taking effect
``decode_parts + 2`` steps later, the belief held in between), MaxEnt the controller's
:class:`~rtctl.belief.MaxEntBelief`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studies.belief.recording import Trial


def user_velocities(trial: Trial, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """``v_u (T, 3)`` [m/s] and ``active (T,)``: buttons rescaled to ``v_max``
    (:func:`rtctl.assist.user_velocity`), a twist's direction at ``v_max``, as
    ``Controller.step`` forms them."""
    from rtctl.assist import unit, user_velocity

    if trial.twist:
        v = np.array([v_max * unit(u) for u in trial.inputs]).reshape(-1, 3)
    else:
        v = np.array([user_velocity(u, v_max) for u in trial.inputs]).reshape(-1, 3)
    return v, np.einsum("ij,ij->i", v, v) > 0


def drive(belief, trial: Trial, cfg, on_step=None) -> np.ndarray:
    """The belief's ``probs`` after each tick ``(T, G)`` (NaN where it has none).

    ``cfg``: the :class:`rtctl.ControllerConfig` (its rate, ``v_max``, history jump);
    ``on_step(t)``: called after every control step of tick ``t``."""
    from rtctl.features import input_sequence
    from rtctl.history import HistoryBuffer

    v, active = user_velocities(trial, cfg.v_max)
    frames = input_sequence(np.asarray(trial.inputs).reshape(-1, 3), cfg.v_max, not trial.twist)
    hist = HistoryBuffer(cfg.history_reset_jump)
    belief.reset(trial.path[0], trial.cubes)
    out = np.full((len(trial.path), len(trial.cubes)), np.nan)
    for t, x in enumerate(trial.path):
        hist.push(x, bool(active[t]), frames[t])
        for k in range(cfg.steps_per_tick):
            belief.step(x, v[t], bool(active[t]), k == 0, k == 0, hist)
            if on_step is not None:
                on_step(t)
        if belief.probs is not None:
            out[t] = belief.probs
    return out


@dataclass
class Evidence:
    """One trial's replayed beliefs and per-tick evidence.

    Attributes:
        truth: ``(T,)`` intended goal; active: ``(T,)`` a button held / the stick pushed;
            held: ``(T,)`` the command equals the previous tick's.
        cos3, cosxy: ``(T, G)`` cosines of the command to each goal direction (3-D, x-y).
        effect: ``(T,)`` a new RT prediction took effect during the tick.
        grid, analytic: ``(T, G)`` that prediction's goal scores (the controller's grid map;
            the analytic map of the same prediction); zero where no prediction took effect.
        learned: ``(T, G)`` a goal-aware model's own posterior over the goals of that
            prediction (:attr:`rtctl.belief.RTBelief.learned`); zero for a model without.
        rt: ``(T, G)`` the controller's RT belief after each tick (unnormalised grid scores).
        maxent: ``(T, G)`` the controller's MaxEnt belief (state-updating).
    """

    trial: Trial
    truth: np.ndarray
    active: np.ndarray
    held: np.ndarray
    cos3: np.ndarray
    cosxy: np.ndarray
    effect: np.ndarray
    grid: np.ndarray
    analytic: np.ndarray
    learned: np.ndarray
    rt: np.ndarray
    maxent: np.ndarray

    @property
    def G(self) -> int:
        return len(self.trial.cubes)


def evidence(trial: Trial, predictor, cfg) -> Evidence:
    """Replay ``trial`` through the controller's RT and MaxEnt beliefs (``cfg``: a mode-"rt"
    :class:`rtctl.ControllerConfig`) and collect the filter's evidence."""
    from rtctl.belief import MaxEntBelief, RTBelief
    from rtctl.belief_filter import cosines
    from rtctl.goals import GoalConfig, goals_from_prediction

    T, G = len(trial.path), len(trial.cubes)
    rt = RTBelief(predictor, trial.cubes, cfg)
    grid, analytic, learned = np.zeros((T, G)), np.zeros((T, G)), np.zeros((T, G))
    effect = np.zeros(T, dtype=bool)
    seen = [0]
    ana = GoalConfig(method="analytic")

    def on_step(t: int) -> None:
        if rt.effects != seen[0]:
            seen[0] = rt.effects
            assert rt.estimate is not None
            effect[t] = True
            grid[t] = rt.estimate.probs
            if rt.learned is not None:
                learned[t] = rt.learned
            # the same prediction's analytic map (study only: the controller computes one map)
            analytic[t] = goals_from_prediction(rt.decoded, trial.cubes, ana).probs

    rt_probs = drive(rt, trial, cfg, on_step)
    maxent = drive(MaxEntBelief(trial.cubes, cfg), trial, cfg)
    v, active = user_velocities(trial, cfg.v_max)
    cos3, cosxy = np.zeros((T, G)), np.zeros((T, G))
    for t in range(T):
        cos3[t], cosxy[t] = cosines(trial.path[t], v[t], trial.cubes)
    held = np.zeros(T, dtype=bool)
    held[1:] = np.all(v[1:] == v[:-1], axis=1)
    return Evidence(
        trial, trial.truth(), active, held, cos3, cosxy, effect, grid, analytic, learned,
        rt_probs, maxent,
    )  # fmt: skip
