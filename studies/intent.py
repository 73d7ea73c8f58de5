"""Change-of-intent study (the paper's Fig. 8(b)): robustness to position noise and adaptability.

    rtctl study intent [--trajectories 40] [--noise-seeds 20] [--seed 0] [--quick]
                       [--maxent-input {positions,buttons}]

Protocol (specs/shared-control.md §3.2, §3.3, §4.5; every choice below is also written into
``study_intent.json``):

1. **Recording.** The simulated six-button operator (``hil.operator``) drives the PyBullet Panda
   over the virtual CAN bus in teleop (``hil.run.run(mode="teleop", switch=True,
   record_paths=True)``, lockstep, one round per seed, seeds ``--seed``, ``--seed + 1``, ...).
   Each seed is one simulated participant (``OperatorConfig.draw``) whose switch fraction is the
   spec's U(0.3, 0.6) of the initial distance to goal A. A trial is kept when it switched from A to
   B, grasped B, and has at least ``MIN_ZONE_TICKS`` ticks before and after the switch. Paths are
   the grasp point [m, base frame] at every 0.1 s operator tick, stored rounded to 1 um (the
   replay uses the stored values).
2. **Replay** (open loop, 10 Hz, one estimate per tick). The goals are the cubes still on the
   table in that trial (``rtctl.config.PAPER_CUBES`` minus the ones grasped earlier in the
   round), in cube order, as the HIL run hands them to the controller.

   * ``rt``: ``rtctl.Predictor`` on the controller's history (the last ``HISTORY_KEPT`` = 10
     positions, reset after a ``history_reset_jump`` jump, at least ``MIN_HISTORY`` = 3), decoded
     with ``ControllerConfig.goal_modes`` and scored by ``rtctl.goals.goals_from_prediction`` with
     ``ControllerConfig().goal`` (the authors' grid map). Before the first prediction the
     belief is the controller's initial 0.01/G. Unlike the controller, which predicts every 2nd
     tick, the replay predicts at every tick.
   * ``maxent`` / ``maxent_frozen`` (the spec's protocol, §3.3): ``rtctl.intent.MaxEntPredictor``
     with ``MaxEntConfig()`` (state-updating) / ``MaxEntConfig(frozen_state=True)`` (the released
     code), reset at the first (noisy) position. Its input is derived from the same (noisy)
     positions RT sees, as the paper's position-only recordings force: at tick t,
     ``v_u = v_max unit(x_{t+1} - x_t)`` (:func:`position_velocities`, v_max = 0.1 m/s) at
     ``x_t``; ``MaxEntPredictor.update`` applies the ×1.3 command gain itself (``u = 1.3 v_u``,
     spec §2.1), so it is not applied here. It updates, as the controller does on model ticks
     while the user presses, on every tick whose displacement is non-zero (with noise: every
     tick; without: not while the robot stands). The last replayed tick has no successor and
     gets no update (its belief is the previous tick's). The robustness replay therefore
     includes the first post-switch position ``x_s``, noisy like the others, as the successor
     of the last scored tick ``s - 1``; it is not scored, and RT (causal) never sees it.
   * ``maxent_buttons`` / ``maxent_frozen_buttons`` (reported beside, not the spec's): the same
     predictors fed the operator's recorded buttons, as the controller's maxent mode is: updated
     on every tick with a button held, ``v_u = user_velocity(buttons, v_max)`` at the (noisy)
     position. Noise reaches them only through the positions they are scored at.
   * ``--maxent-input`` (default ``positions``) picks the pair the paper's claims and the
     "beyond the paper" goal are judged against; both pairs are always reported.
   * ``rt_fused`` (our remedy, not in the paper): RT's per-tick goal scores fused over time by a
     recursive Bayesian update with exponential forgetting, :func:`fuse`; its forgetting factor
     is chosen on recordings from seeds ``--seed + TUNE_SEED_OFFSET``, ... (disjoint from the
     reported ones) by a criterion of RT + fusion alone (:func:`tuning_score`), so it does not
     depend on MaxEnt or on ``--maxent-input``.

3. **Scoring.** At each tick the estimate is the argmax goal; it is correct when that goal is the
   intended one (A before ``switch_tick``, B from it on) *and strictly* the most probable: a tie
   (two goals within a relative 1e-9 of the maximum, e.g. a uniform belief) counts as wrong. So
   ticks without an estimate yet (RT's first 2 ticks, MaxEnt before its first update, RT's
   grid map when no predicted mode crosses the table plane) count as wrong. Accuracy = correct
   ticks / all ticks of the zone, pooled over the trajectories (the paper's definition).
4. **Zones.** Robustness: the ticks before the switch, with i.i.d. U(-eps, eps) added to every
   coordinate of every replayed position (the same draws, scaled by eps, for every eps), for each
   eps in ``EPSILONS`` and each of ``--noise-seeds`` noise draws (the recorded buttons of
   ``maxent*_buttons`` unchanged). Mean and sd are over the noise draws; a 95% bootstrap interval
   over trajectories is given too.
   Adaptability: the ticks from the switch on, without noise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.errors import ConfigError, RtctlError

#: Noise half-widths eps [m] of the robustness zone (spec §3.2's recommendation).
EPSILONS = (0.0, 0.005, 0.01, 0.015, 0.02)
#: ``--quick``: two of them.
QUICK_EPSILONS = (0.0, 0.02)
#: Ticks a trial needs before and after the switch to be kept.
MIN_ZONE_TICKS = 5
#: The spec's switch fraction of the initial distance to goal A (§4.5).
SWITCH_FRACTION = (0.3, 0.6)
#: Tuning recordings use seeds ``--seed + TUNE_SEED_OFFSET + i`` (disjoint from the reported).
TUNE_SEED_OFFSET = 1000
#: Forgetting factors tried for :func:`fuse` on the tuning recordings.
LAMBDAS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
#: Outlier mass per goal in :func:`fuse`'s likelihood (accuracy is flat over 1e-3 .. 0.1 on
#: exploratory seeds 100-109, used for nothing else).
OUTLIER = 0.01
#: Relative tolerance under which two goal probabilities are a tie.
TIE_RTOL = 1e-9
#: Stored positions are rounded to this many decimals of a metre (1 um).
POSITION_DECIMALS = 6
ESTIMATORS = (
    "rt",
    "rt_fused",
    "maxent",
    "maxent_frozen",
    "maxent_buttons",
    "maxent_frozen_buttons",
)
#: ``--maxent-input`` -> the MaxEnt pair (state-updating, as released) fed that input.
MAXENT_INPUTS = {
    "positions": ("maxent", "maxent_frozen"),
    "buttons": ("maxent_buttons", "maxent_frozen_buttons"),
}
#: Every MaxEnt estimator, the spec's pair first.
ALL_MAXENT = tuple(m for pair in MAXENT_INPUTS.values() for m in pair)
#: The spec's protocol (§3.3): MaxEnt's input derived from the replayed positions.
DEFAULT_MAXENT_INPUT = "positions"
LABELS = {
    "rt": "RT (controller's grid goal map)",
    "rt_fused": "RT + recursive fusion (ours)",
    "maxent": "MaxEnt IOC, state-updating, u from positions (spec)",
    "maxent_frozen": "MaxEnt IOC, as released (frozen state), u from positions (spec)",
    "maxent_buttons": "MaxEnt IOC, state-updating, u from buttons",
    "maxent_frozen_buttons": "MaxEnt IOC, as released (frozen state), u from buttons",
}
#: Short names of the MaxEnt variants in the reading.
READ_NAMES = {
    "maxent": "state-updating, u from positions",
    "maxent_frozen": "as released, u from positions",
    "maxent_buttons": "state-updating, u from buttons",
    "maxent_frozen_buttons": "as released, u from buttons",
}
#: The paper's qualitative result (Sec. V, "Experiment of Intent Estimation"; no numbers given).
PAPER_CLAIMS = (
    {"zone": "robustness", "epsilons_m": [0.0, 0.005, 0.01], "paper": "RT > MaxEnt"},
    {"zone": "robustness", "epsilons_m": [0.02], "paper": "MaxEnt > RT"},
    {"zone": "adaptability", "epsilons_m": [], "paper": "RT > MaxEnt"},
)
PAPER = {
    "figure": "Fig. 8(b)",
    "trajectories": 10,
    "text": (
        "Adaptability of RT higher than MaxEnt IOC; for eps <= 0.01 m RT outperforms MaxEnt IOC; "
        "at eps = 0.02 m MaxEnt IOC outperforms RT (RT mistakes the high noise for an intent "
        "change). No numbers are given; the eps set is not stated."
    ),
}


# -- recordings --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Recording:
    """One change-of-intent trajectory.

    Attributes:
        seed, round, trial: where it came from (``hil.run.run(seed=seed)``, trial index in the
            run's ``trials``).
        cubes: ids (indices into ``PAPER_CUBES``) of the cubes on the table, the goal order.
        goal_a, goal_b: indices into ``cubes`` of the first and the switched-to goal.
        switch_tick: index into ``path`` of the first tick aimed at B.
        path: ``(T, 3)`` [m] grasp point at every 0.1 s tick, base frame.
        buttons: ``(T, 3)`` int in {-1, 0, 1}, the direction chosen at each tick.
    """

    seed: int
    round: int
    trial: int
    cubes: tuple[int, ...]
    goal_a: int
    goal_b: int
    switch_tick: int
    path: np.ndarray
    buttons: np.ndarray

    @property
    def goals(self) -> np.ndarray:
        """``(G, 3)`` [m] centres of the cubes on the table."""
        from rtctl.config import PAPER_CUBES

        return np.array([PAPER_CUBES[i] for i in self.cubes], dtype=np.float64)

    def truth(self) -> np.ndarray:
        """``(T,)`` intended goal index per tick: A before the switch, B from it on."""
        t = np.full(len(self.path), self.goal_a)
        t[self.switch_tick :] = self.goal_b
        return t

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["cubes"] = list(self.cubes)
        d["path"] = self.path.tolist()
        d["buttons"] = self.buttons.astype(int).tolist()
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> Recording:
        return Recording(
            seed=int(d["seed"]),
            round=int(d["round"]),
            trial=int(d["trial"]),
            cubes=tuple(int(i) for i in d["cubes"]),
            goal_a=int(d["goal_a"]),
            goal_b=int(d["goal_b"]),
            switch_tick=int(d["switch_tick"]),
            path=np.array(d["path"], dtype=np.float64).reshape(-1, 3),
            buttons=np.array(d["buttons"], dtype=np.int64).reshape(-1, 3),
        )


def operator_config(seed: int):
    """The participant of ``seed`` (as ``hil.run`` draws it) with the spec's switch fraction."""
    from hil.operator import OperatorConfig

    return replace(
        OperatorConfig.draw(np.random.default_rng([seed, 1])), switch_fraction=SWITCH_FRACTION
    )


def recordings_from_run(
    res: dict, min_ticks: int = MIN_ZONE_TICKS
) -> tuple[list[Recording], dict[str, int]]:
    """The kept switch trials of one ``hil.run.run`` result, and counts of the dropped by reason.

    The cubes on the table are rebuilt per round: all four at the start, minus each earlier
    trial's ``grasped`` (the run removes the grasped cube, whichever it was)."""
    kept: list[Recording] = []
    dropped = {"no_switch": 0, "missed_goal_b": 0, "short_zone": 0}
    remaining: dict[int, list[int]] = {}
    for i, t in enumerate(res["trials"]):
        on_table = remaining.setdefault(t["round"], [0, 1, 2, 3])
        cubes = tuple(on_table)
        if t["grasped"] is not None:
            on_table.remove(t["grasped"])
        if t["switch_tick"] is None or t["switch_goal"] is None:
            dropped["no_switch"] += 1
            continue
        if t["grasped"] != t["switch_goal"]:
            dropped["missed_goal_b"] += 1
            continue
        s, n = int(t["switch_tick"]), len(t["path"])
        if s < min_ticks or n - s < min_ticks:
            dropped["short_zone"] += 1
            continue
        kept.append(
            Recording(
                seed=int(res["seed"]),
                round=int(t["round"]),
                trial=i,
                cubes=cubes,
                goal_a=cubes.index(t["goal"]),
                goal_b=cubes.index(t["switch_goal"]),
                switch_tick=s,
                path=np.round(np.array(t["path"], dtype=np.float64), POSITION_DECIMALS),
                buttons=np.array(t["buttons"], dtype=np.int64),
            )
        )
    return kept, dropped


def record(n: int, first_seed: int, desc: str, progress: bool = True) -> tuple[list, list, dict]:
    """Run teleop rounds with a switch, seed ``first_seed``, ``first_seed + 1``, ..., until ``n``
    trajectories are kept. Returns the recordings, the seeds used and the drop counts."""
    from hil.run import run
    from rtctl.progress import Progress

    recs: list[Recording] = []
    seeds: list[int] = []
    dropped = {"no_switch": 0, "missed_goal_b": 0, "short_zone": 0}
    bar = Progress(n, desc=desc, unit="traj") if progress else None
    seed = first_seed
    try:
        while len(recs) < n:
            if seed - first_seed > 4 * n + 10:
                raise RtctlError(f"only {len(recs)} of {n} switch trajectories after {seed} seeds")
            res = run(
                mode="teleop",
                model=None,
                rounds=1,
                seed=seed,
                switch=True,
                record_paths=True,
                progress=False,
                operator_cfg=operator_config(seed),
            )
            got, d = recordings_from_run(res)
            got = got[: n - len(recs)]
            recs += got
            seeds.append(seed)
            for k, v in d.items():
                dropped[k] += v
            if bar:
                bar.update(len(got))
            seed += 1
    finally:
        if bar:
            bar.close()
    return recs, seeds, dropped


def save_recordings(path: Path, sets: dict[str, tuple[list[Recording], list[int]]]) -> None:
    """Write the recordings (``{name: (recordings, seeds)}``) and their operators to JSON."""
    out = {
        name: {
            "seeds": seeds,
            "operators": {str(s): asdict(operator_config(s)) for s in seeds},
            "trajectories": [r.to_json() for r in recs],
        }
        for name, (recs, seeds) in sets.items()
    }
    out["units"] = "path [m] base frame, one row per 0.1 s tick; buttons in {-1,0,1} per tick"
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")


def load_recordings(path: str | Path, name: str = "reported") -> list[Recording]:
    """The recordings ``name`` ("reported" or "tuning") of a ``save_recordings`` file."""
    d = json.loads(Path(path).read_text())
    return [Recording.from_json(r) for r in d[name]["trajectories"]]


# -- estimators --------------------------------------------------------------------------------
def history_starts(path: np.ndarray, jump: float) -> np.ndarray:
    """``(T,)`` index of the oldest position in the controller's history at each tick: the last
    ``HISTORY_KEPT`` positions, the history cleared when a position is more than ``jump`` [m]
    from the previous one (``Controller._model_work``)."""
    from rtctl.controller import HISTORY_KEPT

    starts = np.zeros(len(path), dtype=np.int64)
    reset = 0
    for t in range(1, len(path)):
        if np.linalg.norm(path[t] - path[t - 1]) > jump:
            reset = t
        starts[t] = max(reset, t - HISTORY_KEPT + 1)
    return starts


def rt_scores(predictor, path: np.ndarray, goals: np.ndarray, cfg) -> np.ndarray:
    """RT's goal belief ``(T, G)`` at every tick of ``path (T, 3)`` [m] for ``goals (G, 3)`` [m].

    ``cfg``: the :class:`rtctl.ControllerConfig` whose ``goal_modes``, ``goal`` and
    ``history_reset_jump`` are used. Ticks with fewer than ``MIN_HISTORY`` positions keep the
    previous belief (the controller's initial 0.01/G at the start). The ticks' histories are
    encoded and decoded as one batch; each is the controller's ``encode`` / ``decode`` /
    ``goals_from_prediction`` of that history.
    """
    from rtctl.goals import goals_from_prediction
    from rtctl.predictor import MIN_HISTORY

    T, G = len(path), len(goals)
    out = np.full((T, G), 0.01 / G)
    starts = history_starts(path, cfg.history_reset_jump)
    ticks = [t for t in range(T) if t - starts[t] + 1 >= MIN_HISTORY]
    if ticks:
        states = np.stack([predictor.states(path[starts[t] : t + 1]) for t in ticks])
        batch = predictor.decode(predictor.encode_states(states), cfg.goal_modes)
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


def recording_stats(recs: list[Recording]) -> dict[str, float]:
    """What the position-fed MaxEnt works from, over the ticks before the switch: the per-tick
    displacement ``|x_{t+1} - x_t|`` [mm] (median and mean) and the shares of ticks with a
    non-zero displacement and with a button held."""
    steps, moved, pressed = [], 0, 0
    for r in recs:
        s = r.switch_tick
        d = np.linalg.norm(np.diff(r.path[: s + 1], axis=0), axis=1)
        steps.append(d)
        moved += int((d > 0).sum())
        pressed += int(np.any(r.buttons[:s] != 0, axis=1).sum())
    d = np.concatenate(steps) if steps else np.zeros(0)
    n = max(len(d), 1)
    return {
        "pre_switch_ticks": int(len(d)),
        "step_mm_median": round(1000 * float(np.median(d)), 3) if len(d) else 0.0,
        "step_mm_mean": round(1000 * float(d.mean()), 3) if len(d) else 0.0,
        "share_moving": round(moved / n, 4),
        "share_button_held": round(pressed / n, 4),
    }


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


# -- evaluation --------------------------------------------------------------------------------
@dataclass
class Counts:
    """Correct ticks per estimator.

    Attributes:
        robust: ``{name: (E, J, K)}`` correct ticks before the switch per eps, noise draw and
            trajectory.
        robust_ticks: ``(K,)`` ticks before the switch.
        adapt: ``{name: (K,)}`` correct ticks from the switch on (no noise).
        adapt_ticks: ``(K,)`` ticks from the switch on.
        robust_ties: ``{name: (K,)}`` ticks before the switch with a tie, without noise.
        adapt_ties: ``{name: (K,)}`` ticks from the switch on with a tie.
    """

    robust: dict[str, np.ndarray]
    robust_ticks: np.ndarray
    adapt: dict[str, np.ndarray]
    adapt_ticks: np.ndarray
    robust_ties: dict[str, np.ndarray]
    adapt_ties: dict[str, np.ndarray]

    def alias(self, name: str, source: str) -> None:
        """Make estimator ``name`` the same counts as ``source`` (e.g. ``rt_fused@0.6``)."""
        for d in (self.robust, self.adapt, self.robust_ties, self.adapt_ties):
            d[name] = d[source]


def noise_unit(rec: Recording, noise_seed: int, j: int) -> np.ndarray:
    """``(T, 3)`` i.i.d. U(-1, 1) draws for noise draw ``j`` of ``rec`` (scaled by eps)."""
    rng = np.random.default_rng([noise_seed, rec.seed, rec.round, rec.trial, j])
    return rng.uniform(-1.0, 1.0, rec.path.shape)


def _replay(
    predictor, cfg, rec: Recording, path: np.ndarray, lambdas, n: int | None = None
) -> dict[str, np.ndarray]:
    """Every estimator's ``(n, G)`` belief on the first ``n`` ticks (default all) of ``path``, a
    prefix of the recording, maybe noisy. Positions after ``n`` serve only as the successors
    position-fed MaxEnt needs (RT is causal and never sees them)."""
    from rtctl.intent import MaxEntConfig

    n = len(path) if n is None else n
    goals, buttons = rec.goals, rec.buttons[: len(path)]
    s = rt_scores(predictor, path[:n], goals, cfg)
    out = {"rt": s}
    for suffix, source in (("", "positions"), ("_buttons", "buttons")):
        for name, frozen in (("maxent", False), ("maxent_frozen", True)):
            mcfg = MaxEntConfig(frozen_state=frozen)
            p = maxent_probs(path, buttons, goals, mcfg, cfg.v_max, source=source)
            out[name + suffix] = p[:n]
    for lam in lambdas:
        out[f"rt_fused@{lam:g}"] = fuse(s, lam)
    return out


def evaluate(
    recs: list[Recording],
    predictor,
    cfg,
    epsilons,
    noise_draws: int,
    noise_seed: int,
    lambdas,
    desc: str = "replay",
    progress: bool = True,
) -> Counts:
    """Replay every recording into every estimator (module docstring, steps 2-4)."""
    from rtctl.progress import Progress

    E, J, K = len(epsilons), noise_draws, len(recs)
    robust: dict[str, np.ndarray] = {}
    adapt: dict[str, np.ndarray] = {}
    tied: dict[str, np.ndarray] = {}
    tied_after: dict[str, np.ndarray] = {}
    n_noisy = sum(1 for e in epsilons if e > 0)
    bar = Progress(K * (1 + n_noisy * J), desc=desc, unit="replay") if progress else None
    try:
        for k, rec in enumerate(recs):
            s, truth = rec.switch_tick, rec.truth()
            clean = _replay(predictor, cfg, rec, rec.path, lambdas)
            for name, p in clean.items():
                c = correct(p, truth)
                robust.setdefault(name, np.zeros((E, J, K)))
                adapt.setdefault(name, np.zeros(K))[k] = c[s:].sum()
                tied.setdefault(name, np.zeros(K))[k] = ties(p[:s]).sum()
                tied_after.setdefault(name, np.zeros(K))[k] = ties(p[s:]).sum()
                for e_i, e in enumerate(epsilons):
                    if e == 0:
                        robust[name][e_i, :, k] = c[:s].sum()
            if bar:
                bar.update()
            for j in range(J):
                # ticks 0..s-1 are scored; x_s is only the successor of tick s - 1 (noisy too)
                u = noise_unit(rec, noise_seed, j)[: s + 1]
                for e_i, e in enumerate(epsilons):
                    if e == 0:
                        continue
                    noisy = rec.path[: s + 1] + e * u
                    for name, p in _replay(predictor, cfg, rec, noisy, lambdas, n=s).items():
                        robust[name][e_i, j, k] = correct(p, truth[:s]).sum()
                    if bar:
                        bar.update()
    finally:
        if bar:
            bar.close()
    return Counts(
        robust=robust,
        robust_ticks=np.array([r.switch_tick for r in recs], dtype=np.float64),
        adapt=adapt,
        adapt_ticks=np.array([len(r.path) - r.switch_tick for r in recs], dtype=np.float64),
        robust_ties=tied,
        adapt_ties=tied_after,
    )


def _bootstrap(hits: np.ndarray, ticks: np.ndarray, n: int = 2000, seed: int = 0) -> list[float]:
    """95% percentile interval of the pooled accuracy ``sum(hits) / sum(ticks)`` when the
    trajectories (last axis of ``hits``, ``(K,)`` or ``(J, K)`` averaged over J) are resampled."""
    h = hits.mean(axis=0) if hits.ndim == 2 else hits
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(ticks), (n, len(ticks)))
    acc = h[idx].sum(axis=1) / ticks[idx].sum(axis=1)
    return [float(np.percentile(acc, 2.5)), float(np.percentile(acc, 97.5))]


def summarise(c: Counts, name: str, epsilons) -> dict[str, Any]:
    """Accuracy per eps (mean, sd over noise draws, sd over trajectories, 95% CI) and
    adaptability of estimator ``name``."""
    rob = []
    for e_i, e in enumerate(epsilons):
        h = c.robust[name][e_i]  # (J, K)
        pooled = h.sum(axis=1) / c.robust_ticks.sum()
        per_traj = h.mean(axis=0) / c.robust_ticks
        rob.append(
            {
                "epsilon_m": e,
                "mean": float(pooled.mean()),
                "sd_noise": float(pooled.std(ddof=1)) if len(pooled) > 1 else 0.0,
                "sd_traj": float(per_traj.std(ddof=1)) if len(per_traj) > 1 else 0.0,
                "ci95_traj": _bootstrap(h, c.robust_ticks),
            }
        )
    a = c.adapt[name]
    per_traj = a / c.adapt_ticks
    ada = {
        "mean": float(a.sum() / c.adapt_ticks.sum()),
        "sd_traj": float(per_traj.std(ddof=1)) if len(per_traj) > 1 else 0.0,
        "ci95_traj": _bootstrap(a, c.adapt_ticks),
    }
    return {
        "label": LABELS.get(name.split("@")[0], name),
        "robustness": rob,
        "adaptability": ada,
        "tie_share_before_switch_eps0": float(c.robust_ties[name].sum() / c.robust_ticks.sum()),
        "tie_share_after_switch": float(c.adapt_ties[name].sum() / c.adapt_ticks.sum()),
    }


def tuning_score(c: Counts, name: str, epsilons) -> float:
    """Selection criterion of the forgetting factor: robustness (mean over eps) and
    adaptability weighted equally, ``(mean_eps Acc(eps) + Ada) / 2``."""
    rob = [
        c.robust[name][e_i].sum(axis=1).mean() / c.robust_ticks.sum()
        for e_i in range(len(epsilons))
    ]
    return float((np.mean(rob) + c.adapt[name].sum() / c.adapt_ticks.sum()) / 2)


def _diff(c: Counts, a: str, b: str, e_i: int | None, seed: int = 0) -> dict[str, Any]:
    """Pooled accuracy of ``a`` minus ``b`` (paired over trajectories) with a 95% bootstrap CI;
    ``e_i`` None: adaptability."""
    if e_i is None:
        ha, hb, ticks = c.adapt[a], c.adapt[b], c.adapt_ticks
    else:
        ha, hb, ticks = c.robust[a][e_i].mean(0), c.robust[b][e_i].mean(0), c.robust_ticks
    d = ha - hb
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(ticks), (2000, len(ticks)))
    boot = d[idx].sum(axis=1) / ticks[idx].sum(axis=1)
    return {
        "diff": float(d.sum() / ticks.sum()),
        "ci95": [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))],
    }


def compare(c: Counts, epsilons, rt: str, maxents=MAXENT_INPUTS[DEFAULT_MAXENT_INPUT]) -> dict:
    """``rt`` against the better of the MaxEnt variants ``maxents`` at each eps and in
    adaptability (the better one chosen per eps)."""
    rows = []
    for e_i, e in enumerate(epsilons):
        best = max(maxents, key=lambda m: c.robust[m][e_i].sum() / c.robust_ticks.sum())
        rows.append({"epsilon_m": e, "vs": best, **_diff(c, rt, best, e_i)})
    best = max(maxents, key=lambda m: c.adapt[m].sum())
    return {
        "against": list(maxents),
        "robustness": rows,
        "adaptability": {"vs": best, **_diff(c, rt, best, None)},
        "met": all(r["diff"] >= 0 for r in rows),
    }


def claims(
    c: Counts,
    epsilons,
    rt: str = "rt",
    judged=MAXENT_INPUTS[DEFAULT_MAXENT_INPUT],
    maxents=ALL_MAXENT,
) -> list[dict[str, Any]]:
    """The paper's qualitative claims against ours, for each MaxEnt variant in ``maxents``.

    Ours is "RT > MaxEnt" (or the reverse) when the paired 95% bootstrap interval of RT minus
    MaxEnt lies above (below) zero at every eps of the claim, else "no clear difference".
    ``agrees`` is the verdict against the ``judged`` variants: the paper's claim holds against
    each of them."""
    out = []
    for cl in PAPER_CLAIMS:
        eis = [
            i for i, e in enumerate(epsilons) if any(math.isclose(e, x) for x in cl["epsilons_m"])
        ]
        if cl["zone"] == "robustness" and not eis:
            continue
        row = {"zone": cl["zone"], "epsilons_m": [epsilons[i] for i in eis], "paper": cl["paper"]}
        for m in maxents:
            ds = [_diff(c, rt, m, i) for i in eis] if eis else [_diff(c, rt, m, None)]
            if all(d["ci95"][0] > 0 for d in ds):
                ours = "RT > MaxEnt"
            elif all(d["ci95"][1] < 0 for d in ds):
                ours = "MaxEnt > RT"
            else:
                ours = "no clear difference"
            row[f"ours_vs_{m}"] = ours
            row[f"rt_minus_{m}"] = [round(d["diff"], 4) for d in ds]
            row[f"rt_minus_{m}_ci95"] = [[round(v, 4) for v in d["ci95"]] for d in ds]
            row[f"agrees_vs_{m}"] = ours == cl["paper"]
        row["judged_against"] = list(judged)
        row["agrees"] = all(row[f"agrees_vs_{m}"] for m in judged)
        out.append(row)
    return out


# -- report ------------------------------------------------------------------------------------
def figure(result: dict, out: Path) -> Path:
    """``study_intent.png``: accuracy vs eps per estimator (95% trajectory bootstrap bars) and
    the adaptability per estimator, like the paper's Fig. 8(b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eps = result["epsilons_m"]
    colours = {"rt": "tab:red", "rt_fused": "tab:purple", "maxent": "tab:blue"}
    colours |= {"maxent_frozen": "tab:cyan", "maxent_buttons": "tab:green"}
    colours["maxent_frozen_buttons"] = "tab:olive"
    n_est = len(ESTIMATORS)
    fig, (a, b) = plt.subplots(
        1, 2, figsize=(10.5, 4.2), gridspec_kw={"width_ratios": [3, 1.8]}, sharey=True
    )
    for i, name in enumerate(ESTIMATORS):
        r = result["estimators"][name]
        m = np.array([x["mean"] for x in r["robustness"]])
        lo = m - np.array([x["ci95_traj"][0] for x in r["robustness"]])
        hi = np.array([x["ci95_traj"][1] for x in r["robustness"]]) - m
        x = 1000 * np.array(eps) + (i - (n_est - 1) / 2) * 0.2
        a.errorbar(
            x,
            m,
            yerr=[lo, hi],
            marker="o",
            capsize=3,
            color=colours[name],
            label=r["label"],
            linestyle="--" if name.endswith("_buttons") else "-",
        )
        ada = r["adaptability"]
        b.bar(
            i,
            ada["mean"],
            yerr=[[ada["mean"] - ada["ci95_traj"][0]], [ada["ci95_traj"][1] - ada["mean"]]],
            color=colours[name],
            capsize=3,
            hatch="//" if name.endswith("_buttons") else None,
        )
    a.set_xlabel("position noise eps [mm] (U(-eps, eps) per axis)")
    a.set_ylabel("accuracy (argmax = intended goal)")
    a.set_title("Acc(eps): robustness zone (before the switch)")
    a.set_ylim(0, 1)
    a.grid(alpha=0.3)
    a.legend(fontsize=6, loc="lower left")
    ticks = ["RT", "RT+\nfus.", "ME\npos.", "ME fr.\npos.", "ME\nbtn.", "ME fr.\nbtn."]
    b.set_xticks(range(n_est), ticks, fontsize=7)
    b.set_title("Ada: after the switch")
    b.grid(alpha=0.3, axis="y")
    fig.suptitle(
        f"Change of intent, {result['n_trajectories']} simulated trajectories "
        f"(bars: 95% bootstrap over trajectories)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def _fmt(x: dict) -> str:
    return f"{x['mean']:.3f} ± {x['sd_noise']:.3f}" if "sd_noise" in x else f"{x['mean']:.3f}"


def markdown(result: dict) -> str:
    """``study_intent.md``: the table, the paper's claims beside ours and a short reading."""
    eps = result["epsilons_m"]
    est = result["estimators"]
    head = "| estimator | " + " | ".join(f"Acc({1000 * e:g} mm)" for e in eps) + " | Ada |"
    lines = [
        "# Change-of-intent study (paper Fig. 8(b))",
        "",
        f"{result['n_trajectories']} simulated six-button teleop trajectories (HIL, seeds "
        f"{result['seeds']['recording'][0]}-{result['seeds']['recording'][-1]}), each switching "
        f"from goal A to goal B; {result['n_noise_seeds']} noise draws per eps. Accuracy = "
        "share of ticks whose strict argmax is the intended goal, pooled over trajectories; "
        "mean ± sd over the noise draws (95% bootstrap intervals over trajectories in the JSON "
        "and the figure). " + result["protocol"]["tie_rule"],
        "",
        head,
        "|" + "---|" * (len(eps) + 2),
    ]
    for name in ESTIMATORS:
        r = est[name]
        cells = [_fmt(x) for x in r["robustness"]] + [f"{r['adaptability']['mean']:.3f}"]
        lines.append(f"| {r['label']} | " + " | ".join(cells) + " |")
    lam = result["remedy"]["lambda"]
    mi = result["maxent_input"]
    judged = mi["estimators"]
    order = judged + [m for m in ALL_MAXENT if m not in judged]
    short = {
        "maxent": "state-updating, pos.",
        "maxent_frozen": "as released, pos.",
        "maxent_buttons": "state-updating, btn.",
        "maxent_frozen_buttons": "as released, btn.",
    }
    st = result["recording_stats"]
    lines += [
        "",
        "MaxEnt 'pos.' (the spec's protocol, §3.3): u_t = 0.1·unit(x_{t+1} − x_t) m/s from the "
        "same noisy positions RT sees (×1.3 inside the predictor's update), updated on every "
        "tick with a non-zero displacement, none on the last tick (no successor); 'btn.': fed "
        f"the operator's recorded buttons instead. Before the switch the grasp point moves "
        f"{st['step_mm_median']:.1f} mm per tick (median); a button is held on "
        f"{100 * st['share_button_held']:.0f}% of the ticks and the noise-free displacement is "
        f"non-zero on {100 * st['share_moving']:.0f}% (the robot still coasts after a release).",
        "",
        f"RT + recursive fusion: forgetting factor λ = {lam:g} chosen on "
        f"{result['remedy']['selected_on']['n_trajectories']} recordings from seeds "
        f"{result['seeds']['tuning_recording'][0]}-{result['seeds']['tuning_recording'][-1]} "
        "(disjoint from the reported ones), by a criterion of RT + fusion alone (no MaxEnt in "
        "it, so not re-tuned for MaxEnt's input).",
        "",
        "## The paper's claims beside ours",
        "",
        "Ours: a side wins when the paired 95% bootstrap interval (over trajectories) of "
        "RT − MaxEnt excludes 0 at every eps of the row. " + mi["note"] + " A claim holds "
        "when it holds against both judged variants (marked *).",
        "",
        "| zone | paper | "
        + " | ".join(f"vs MaxEnt {short[m]}" + (" *" if m in judged else "") for m in order)
        + " | holds |",
        "|---|---|" + "---|" * len(order) + "---|",
    ]
    for cl in result["claims"]:
        zone = (
            "Ada"
            if cl["zone"] == "adaptability"
            else "Acc(" + ", ".join(f"{1000 * e:g}" for e in cl["epsilons_m"]) + " mm)"
        )
        cells = [
            f"{cl[f'ours_vs_{m}']} (" + ", ".join(f"{d:+.3f}" for d in cl[f"rt_minus_{m}"]) + ")"
            for m in order
        ]
        lines.append(
            f"| {zone} | {cl['paper']} | "
            + " | ".join(cells)
            + f" | {'yes' if cl['agrees'] else 'no'} |"
        )
    lines += ["", "(In brackets: RT − MaxEnt, pooled accuracy.)", "", "## Reading", ""]
    lines.append(reading(result))
    g = result["beyond_paper_goal"]
    other_key = next(k for k in g if k.startswith("vs_"))
    og = g[other_key]
    other_name = other_key[3:].replace("_fed", "")
    lines += [
        "",
        "## Beyond the paper: RT at least as accurate as MaxEnt at every eps",
        "",
        f"RT − the better MaxEnt variant [95% CI], MaxEnt fed '{mi['judged_against']}' (judged) "
        f"and, beside, fed '{other_name}'.",
        "",
        f"| eps [mm] | RT ({mi['judged_against']}) | RT+fusion ({mi['judged_against']}) | "
        f"RT ({other_name}) | RT+fusion ({other_name}) |",
        "|---|---|---|---|---|",
    ]

    def cell(r: dict) -> str:
        return f"{r['diff']:+.3f} [{r['ci95'][0]:+.3f}, {r['ci95'][1]:+.3f}]"

    rows = zip(
        g["rt"]["robustness"],
        g["rt_fused"]["robustness"],
        og["rt"]["robustness"],
        og["rt_fused"]["robustness"],
        strict=True,
    )
    for a, b, c, d in rows:
        lines.append(
            f"| {1000 * a['epsilon_m']:g} | {cell(a)} | {cell(b)} | {cell(c)} | {cell(d)} |"
        )
    lines.append(
        f"| Ada | {cell(g['rt']['adaptability'])} | {cell(g['rt_fused']['adaptability'])} | "
        f"{cell(og['rt']['adaptability'])} | {cell(og['rt_fused']['adaptability'])} |"
    )

    def yn(x: dict) -> str:
        return "yes" if x["met"] else "no"

    lines += [
        "",
        f"Met (against '{mi['judged_against']}'-fed MaxEnt) by plain RT: {yn(g['rt'])}; by "
        f"RT + fusion: {yn(g['rt_fused'])}. Against '{other_name}'-fed MaxEnt: plain RT "
        f"{yn(og['rt'])}, RT + fusion {yn(og['rt_fused'])}.",
    ]
    return "\n".join(lines)


def _span(v: list[float]) -> str:
    """``"0.65"`` or ``"0.64-0.66"``: the range of accuracies ``v`` at two decimals."""
    lo, hi = f"{min(v):.2f}", f"{max(v):.2f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _verdict(d: dict) -> str:
    """ "ahead" / "behind" / "level with" from a paired difference's 95% interval."""
    return "ahead of" if d["ci95"][0] > 0 else "behind" if d["ci95"][1] < 0 else "level with"


def _mm(eps) -> str:
    return ", ".join(f"{1000 * e:g}" for e in eps) + " mm"


def _claim_sentence(cl: dict) -> str:
    """One claim row: the paper's verdict, ours against the judged variants, held or not."""
    judged = cl["judged_against"]
    where = (
        "after the switch" if cl["zone"] == "adaptability" else f"at eps = {_mm(cl['epsilons_m'])}"
    )
    verdicts = [cl[f"ours_vs_{m}"] for m in judged]
    ours = verdicts[0] if len(set(verdicts)) == 1 else " / ".join(verdicts)
    diffs = "; ".join(", ".join(f"{d:+.2f}" for d in cl[f"rt_minus_{m}"]) for m in judged)
    return (
        f"{where} the paper has {cl['paper']}, we find {ours} (RT − MaxEnt {diffs} for "
        + " / ".join("state-updating" if "frozen" not in m else "as released" for m in judged)
        + f"): {'holds' if cl['agrees'] else 'does not hold'}"
    )


def reading(result: dict) -> str:
    """A few sentences on what differs from the paper and why, phrased from the measured
    numbers (every figure and every verdict below is read from ``result``)."""
    est = result["estimators"]
    eps = result["epsilons_m"]
    rob = {n: [x["mean"] for x in est[n]["robustness"]] for n in ESTIMATORS}
    ada = {n: est[n]["adaptability"]["mean"] for n in ESTIMATORS}
    tie = {n: est[n]["tie_share_before_switch_eps0"] for n in ESTIMATORS}
    tie_after = {n: est[n]["tie_share_after_switch"] for n in ESTIMATORS}
    e1 = 1000 * eps[-1]
    mi = result["maxent_input"]
    judged = mi["estimators"]
    others = [m for m in ALL_MAXENT if m not in judged]
    me = max(judged, key=lambda m: np.mean(rob[m]))
    me_ada = max(judged, key=lambda m: ada[m])
    st = result["recording_stats"]
    d_me, d_rt = rob[me][-1] - rob[me][0], rob["rt"][-1] - rob["rt"][0]
    s = []
    sd = {n: est[n]["robustness"][-1]["sd_noise"] for n in ESTIMATORS}
    if mi["judged_against"] == "positions":
        btn = max(others, key=lambda m: np.mean(rob[m]))
        s.append(
            f"Fed the spec's input (u_t from the same noisy positions), the better MaxEnt "
            f"({READ_NAMES[me]}) scores {rob[me][0]:.2f} without noise and {rob[me][-1]:.2f} at "
            f"eps = {e1:g} mm ({d_me:+.2f}; sd over the noise draws {sd[me]:.3f}, against "
            f"{max(sd[m] for m in others):.3f} fed the buttons, whose input the noise leaves "
            f"alone: {_span([v for m in others for v in rob[m]])} over all eps), plain RT "
            f"{rob['rt'][0]:.2f} and {rob['rt'][-1]:.2f} ({d_rt:+.2f}). Without noise it "
            f"differs from the button-fed one ({rob[me][0]:.2f} against {rob[btn][0]:.2f}): it "
            "takes the direction the robot moved, not the button pressed, and also updates while "
            f"the robot coasts ({100 * (st['share_moving'] - st['share_button_held']):.0f}% of "
            "the pre-switch ticks)."
        )
        if d_me > d_rt:
            cost = f"{-d_me:.2f}" if d_me < 0 else "nothing on average"
            s.append(
                f"So the noise reaches MaxEnt now, but costs it {cost} against RT's "
                f"{-d_rt:.2f}, although at {e1:g} mm the noise per axis exceeds the "
                f"operator's median step of {st['step_mm_median']:.1f} mm per tick: MaxEnt sums "
                "evidence over every tick since the start, so per-tick direction errors average "
                "out (and the noise of successive displacements x_(t+1) − x_t partly cancels, "
                "each noisy position entering one with + and the next with −), whereas RT reads "
                "its estimate from the shape of only the last 10 positions."
            )
        else:
            s.append(
                f"MaxEnt loses at least as much as RT: at {e1:g} mm the noise per axis exceeds "
                f"the operator's median step of {st['step_mm_median']:.1f} mm per tick, so "
                "u_t's direction is mostly noise."
            )
    else:
        s.append(
            f"Judged against the button-fed MaxEnt (not the spec's protocol), the better one "
            f"({READ_NAMES[me]}) scores {_span(rob[me])} over all eps: noise reaches it only "
            "through the positions it scores its commands at; plain RT goes from "
            f"{rob['rt'][0]:.2f} to {rob['rt'][-1]:.2f} at {e1:g} mm. The position-fed (spec) "
            f"MaxEnt spans {_span([v for m in others for v in rob[m]])}."
        )
    rows = result["claims"]
    held = sum(cl["agrees"] for cl in rows)
    s.append(
        f"Of the paper's {len(rows)} qualitative claims {held} "
        + ("holds" if held == 1 else "hold")
        + f" (judged against both variants fed '{mi['judged_against']}'): "
        + "; ".join(_claim_sentence(cl) for cl in rows)
        + "."
    )
    low = next(
        (cl for cl in rows if cl["zone"] == "robustness" and cl["paper"] == "RT > MaxEnt"), None
    )
    if low is not None and not low["agrees"]:
        gap = max(abs(d) for m in judged for d in low[f"rt_minus_{m}"])
        s.append(
            f"At low noise RT loses {100 * tie['rt']:.0f}% of the noise-free pre-switch ticks "
            "to ties alone (counted wrong: its most-likely trajectory does not cross the table "
            "plane, crosses it far from every cube, or RT has no history yet; the six-button "
            "operator moves along one or two axes at a time), "
            + ("more than" if tie["rt"] > gap else "against")
            + f" its largest gap to MaxEnt there ({gap:.2f}), while MaxEnt ties on "
            f"{100 * tie[me]:.0f}% and accumulates evidence from every tick."
        )
    ada_row = next((cl for cl in rows if cl["zone"] == "adaptability"), None)
    if ada_row is not None and not ada_row["agrees"]:
        s.append(
            f"After the switch RT ({ada['rt']:.2f}) is not clearly ahead of MaxEnt "
            f"({ada[me_ada]:.2f}): RT ties on {100 * tie_after['rt']:.0f}% of the post-switch "
            f"ticks (MaxEnt {100 * tie_after[me_ada]:.0f}%)."
        )
    goal = result["beyond_paper_goal"]
    behind = [r["epsilon_m"] for r in goal["rt_fused"]["robustness"] if r["ci95"][1] < 0]
    s.append(
        f"Fusing RT's per-tick maps over time (λ = {result['remedy']['lambda']:g}; it holds its "
        f"argmax through RT's ties: {100 * tie['rt_fused']:.0f}% / "
        f"{100 * tie_after['rt_fused']:.0f}% ties before / after the switch) gives "
        f"{rob['rt_fused'][0]:.2f} without noise, {rob['rt_fused'][-1]:.2f} at {e1:g} mm and "
        f"{ada['rt_fused']:.2f} after the switch "
        f"({_verdict(goal['rt_fused']['adaptability'])} MaxEnt there), and "
        + (
            "reaches the judged MaxEnt at every eps."
            if goal["rt_fused"]["met"]
            else "still stays below the judged MaxEnt at some eps"
            + (
                f" (95% interval below 0 at {_mm(behind)})."
                if behind
                else " (its 95% interval never below 0)."
            )
        )
    )
    return " ".join(s)


# -- CLI ---------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rtctl study intent",
        description=(
            "The paper's change-of-intent experiment (Fig. 8(b)): record simulated six-button "
            "teleop trajectories that switch from goal A to goal B (HIL, PyBullet Panda over a "
            "virtual CAN bus), replay them open loop at 10 Hz into RT, RT with recursive fusion "
            "and MaxEnt IOC (state-updating and as released; fed velocities derived from the "
            "replayed positions and, beside, the recorded buttons), and score the argmax goal: "
            "before "
            "the switch under U(-eps, eps) position noise (robustness) and after it "
            "(adaptability). Writes study_intent.json, .md, .png and "
            "study_intent_trajectories.json under --out."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--trajectories", type=int, default=None, help="reported trajectories (default 40; quick 3)"
    )
    p.add_argument(
        "--tune-trajectories",
        type=int,
        default=None,
        help="trajectories for choosing the fusion's forgetting factor (default 20; quick 2)",
    )
    p.add_argument(
        "--noise-seeds", type=int, default=None, help="noise draws per eps (default 20; quick 2)"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"first recording seed; noise seed; tuning seeds start at seed + {TUNE_SEED_OFFSET}",
    )
    p.add_argument("--model", default="models/rt-traj100k.onnx", help="exported RT model")
    p.add_argument("--out", default="results", help="output directory")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"a smoke run: 3 trajectories, 2 noise draws, eps {QUICK_EPSILONS} (< 1 min)",
    )
    p.add_argument(
        "--maxent-input",
        choices=tuple(MAXENT_INPUTS),
        default=DEFAULT_MAXENT_INPUT,
        help=(
            "which MaxEnt input the paper's claims and the beyond-the-paper goal are judged "
            "against: 'positions' (the spec's protocol: u_t = 0.1 unit(x_{t+1} - x_t) from the "
            "noisy positions) or 'buttons' (the operator's recorded buttons); both are reported"
        ),
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    """The run's sizes: explicit options, else the full or ``--quick`` defaults."""
    q = args.quick

    def pick(value: int | None, full: int, quick: int) -> int:
        return value if value is not None else (quick if q else full)

    s: dict[str, Any] = {
        "trajectories": pick(args.trajectories, 40, 3),
        "tune_trajectories": pick(args.tune_trajectories, 20, 2),
        "noise_seeds": pick(args.noise_seeds, 20, 2),
        "epsilons": QUICK_EPSILONS if q else EPSILONS,
    }
    for k in ("trajectories", "tune_trajectories", "noise_seeds"):
        if s[k] < 1:
            raise SystemExit(f"rtctl study intent: --{k.replace('_', '-')} must be >= 1")
    return s


def run_study(args: argparse.Namespace, argv: list[str], t0: float) -> dict[str, Any]:
    """Record, tune, replay and summarise; returns the JSON result (figure and files written)."""
    from rtctl import ControllerConfig, Predictor
    from studies._report import provenance, sha256

    st = _settings(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prog = not args.no_progress
    cfg = ControllerConfig(mode="rt", model=args.model)
    predictor = Predictor(args.model)
    recs, seeds, dropped = record(st["trajectories"], args.seed, "record", prog)
    tune_first = args.seed + TUNE_SEED_OFFSET
    tune, tune_seeds, _ = record(st["tune_trajectories"], tune_first, "record (tuning)", prog)
    if set(seeds) & set(tune_seeds):
        raise ConfigError("tuning and reported seeds overlap; use fewer --trajectories")
    save_recordings(
        out / "study_intent_trajectories.json",
        {"reported": (recs, seeds), "tuning": (tune, tune_seeds)},
    )
    eps = st["epsilons"]
    tune_draws = max(1, min(5, st["noise_seeds"]))
    ct = evaluate(tune, predictor, cfg, eps, tune_draws, tune_first, LAMBDAS, "tune", prog)
    scores = {lam: tuning_score(ct, f"rt_fused@{lam:g}", eps) for lam in LAMBDAS}
    lam = max(LAMBDAS, key=lambda x: (scores[x], -x))
    c = evaluate(recs, predictor, cfg, eps, st["noise_seeds"], args.seed, LAMBDAS, "replay", prog)
    c.alias("rt_fused", f"rt_fused@{lam:g}")
    judged = MAXENT_INPUTS[args.maxent_input]
    other_input = next(k for k in MAXENT_INPUTS if k != args.maxent_input)
    other = MAXENT_INPUTS[other_input]
    result: dict[str, Any] = {
        "study": "intent",
        "paper": {**PAPER, "claims": list(PAPER_CLAIMS)},
        "protocol": protocol(cfg),
        "quick": bool(args.quick),
        "epsilons_m": list(eps),
        "n_trajectories": len(recs),
        "n_noise_seeds": st["noise_seeds"],
        "ticks": {
            "robustness": int(c.robust_ticks.sum()),
            "adaptability": int(c.adapt_ticks.sum()),
        },
        "seeds": {
            "recording": seeds,
            "noise": args.seed,
            "tuning_recording": tune_seeds,
            "tuning_noise": tune_first,
        },
        "dropped_trials": dropped,
        "maxent_input": {
            "judged_against": args.maxent_input,
            "estimators": list(judged),
            "spec_protocol": DEFAULT_MAXENT_INPUT,
            "note": (
                f"The paper's claims and the beyond-the-paper goal are judged against the "
                f"MaxEnt variants fed '{args.maxent_input}' ({', '.join(judged)}; "
                f"--maxent-input); the '{other_input}'-fed ones ({', '.join(other)}) are "
                "reported beside. The spec's protocol (§3.3) is 'positions': the paper's "
                "recordings held positions only, so its MaxEnt saw the position noise too."
            ),
        },
        "recording_stats": recording_stats(recs),
        "estimators": {n: summarise(c, n, eps) for n in ESTIMATORS},
        "remedy": {
            "name": "rt_fused",
            "lambda": lam,
            "outlier": OUTLIER,
            "selected_on": {
                "seeds": tune_seeds,
                "n_trajectories": len(tune),
                "noise_draws": tune_draws,
                "criterion": (
                    "(mean over eps of Acc(eps) + Ada) / 2 of RT + fusion, largest; ties: smaller "
                    "lambda. It involves no MaxEnt estimator, so it does not depend on MaxEnt's "
                    "input (not re-tuned when that changed)"
                ),
                "scores": {f"{k:g}": round(v, 4) for k, v in scores.items()},
            },
            "sensitivity_on_reported": {
                f"{k:g}": round(tuning_score(c, f"rt_fused@{k:g}", eps), 4) for k in LAMBDAS
            },
        },
        "beyond_paper_goal": {
            "statement": (
                "RT at least as accurate as the better MaxEnt variant at every eps (MaxEnt fed "
                f"'{args.maxent_input}')"
            ),
            "rt": compare(c, eps, "rt", judged),
            "rt_fused": compare(c, eps, "rt_fused", judged),
            f"vs_{other_input}_fed": {
                "rt": compare(c, eps, "rt", other),
                "rt_fused": compare(c, eps, "rt_fused", other),
            },
        },
        "claims": claims(c, eps, "rt", judged),
        "claims_rt_fused": claims(c, eps, "rt_fused", judged),
        "model": {"path": str(args.model), "sha256": sha256(args.model)},
        "files": {
            "recordings": "study_intent_trajectories.json",
            "figure": "study_intent.png",
        },
    }
    figure(result, out / "study_intent.png")
    result["provenance"] = provenance("intent", argv, time.monotonic() - t0)
    return result


def protocol(cfg) -> dict[str, Any]:
    """The protocol's choices, as stored in the JSON."""
    return {
        "recording": (
            "hil.run.run(mode='teleop', switch=True, record_paths=True), one round per seed, "
            f"operator OperatorConfig.draw(seed) with switch_fraction {SWITCH_FRACTION}; kept: "
            f"switched, grasped B, >= {MIN_ZONE_TICKS} ticks before and after the switch"
        ),
        "rate_hz": 10,
        "rt": (
            "Predictor on the controller's history (last 10 positions, >= 3, reset after a "
            f"{cfg.history_reset_jump} m jump), decode(goal_modes={cfg.goal_modes!r}), "
            f"goals_from_prediction with {cfg.goal}; prediction at every tick (the controller: "
            "every 2nd); initial belief 0.01/G"
        ),
        "maxent": (
            "MaxEntPredictor(MaxEntConfig()) and MaxEntConfig(frozen_state=True), reset at the "
            "first (noisy) position; at tick t update(x_t, v_u) with v_u = "
            f"{cfg.v_max} unit(x_(t+1) - x_t) from the same (noisy) positions RT sees (spec "
            "§3.3); update() applies the command gain 1.3 itself (u = 1.3 v_u, not applied "
            "twice); updated on ticks with a non-zero displacement (with noise: all); the last "
            "replayed tick has no successor and no update; the robustness replay includes the "
            "noisy first post-switch position x_s as the successor of the last scored tick (not "
            "scored, not seen by RT)"
        ),
        "maxent_buttons": (
            "the same two predictors fed the recorded buttons instead, as the controller's "
            "maxent mode: updated on ticks with a button held with "
            f"user_velocity(buttons, {cfg.v_max}) at the (noisy) position"
        ),
        "rt_fused": (
            "log b_t = lambda log b_(t-1) + log((q_t + k) / (1 + G k)), q_t = RT's scores "
            f"normalised over goals (uniform if all 0), k = {OUTLIER}"
        ),
        "tie_rule": (
            "A tick counts as correct only if the intended goal is strictly the most probable; "
            f"ties (within relative {TIE_RTOL:g}) count as wrong, so ticks without an estimate "
            "yet (RT's first 2 ticks, MaxEnt before its first update, RT's grid map when no "
            "mode crosses the table plane) count as wrong. All ticks are scored."
        ),
        "noise": (
            "i.i.d. U(-eps, eps) per axis on every replayed position before the switch (common "
            "draws scaled by eps); the recorded buttons unchanged; eps = 0 replayed once"
        ),
        "accuracy": "correct ticks / ticks of the zone, pooled over trajectories",
        "positions_rounded_m": 10.0**-POSITION_DECIMALS,
    }


def main(argv: list[str] | None = None) -> int:
    """``rtctl study intent ARGS``: run the study and write the report under ``--out``."""
    from studies._report import write

    t0 = time.monotonic()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    result = run_study(args, argv, t0)
    j, m = write(args.out, "intent", result, markdown(result))
    sys.stdout.write(Path(m).read_text())
    sys.stdout.write(f"\nwrote {j}, {m}, {Path(args.out) / 'study_intent.png'}\n")
    return 0
