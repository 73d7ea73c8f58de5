"""The history buffer and the goal-belief seam of the controller."""

import numpy as np
import pytest

from rtctl import ConfigError, Controller, ControllerConfig
from rtctl.config import PAPER_CUBES
from rtctl.features import HISTORY_KEPT, MIN_HISTORY
from rtctl.history import HistoryBuffer
from rtctl.limits import Q_READY


def test_history_keeps_the_last_ten_and_counts_every_sample():
    h = HistoryBuffer(reset_jump=0.2)
    for i in range(14):
        h.push(np.array([0.3 + 0.01 * i, 0.0, 0.4]), active=i % 2 == 0)
    assert len(h) == HISTORY_KEPT == 10
    assert h.samples == 14 and h.active_samples == 7
    assert np.allclose(h.positions()[0], [0.34, 0.0, 0.4])  # oldest kept first
    assert np.allclose(h.positions()[-1], [0.43, 0.0, 0.4])


def test_history_starts_over_after_a_jump_but_keeps_counting():
    h = HistoryBuffer(reset_jump=0.2)
    for i in range(5):
        h.push(np.array([0.3, 0.01 * i, 0.4]))
    assert h.ready
    assert h.push(np.array([0.3, 0.5, 0.4])) is True  # 0.46 m away: a new start
    assert len(h) == 1 and not h.ready and h.samples == 6
    for _ in range(MIN_HISTORY - 1):
        assert h.push(np.array([0.3, 0.5, 0.4])) is False
    assert h.ready
    h.clear()
    assert len(h) == 0 and h.samples == 0 and h.active_samples == 0


@pytest.mark.parametrize("kw", [{"reset_jump": 0.0}, {"reset_jump": float("nan")}, {"keep": 2}])
def test_history_refuses_bad_settings(kw):
    with pytest.raises(ConfigError, match="HistoryBuffer"):
        HistoryBuffer(**kw)


class CertainBelief:
    """An oracle: the goal is known from the start (a benchmark's upper bound)."""

    prediction = None
    n_pred = 0

    def __init__(self, index: int) -> None:
        self.index = index
        self.steps = 0

    def reset(self, x0, goals):
        self.probs = np.eye(len(goals))[self.index]

    def set_goals(self, goals):
        self.probs = np.eye(len(goals))[min(self.index, len(goals) - 1)]

    def step(self, x, v_u, active, tick, sampled, history):
        self.steps += 1


def test_a_custom_belief_plugs_in_without_touching_step():
    cfg = ControllerConfig(mode="maxent", goals=PAPER_CUBES)
    oracle = CertainBelief(2)
    ctl = Controller(cfg, belief=oracle)
    plain = Controller(cfg)
    q = np.array(Q_READY, dtype=float)
    ctl.reset(q)
    plain.reset(q)
    oracle.steps = 0
    down = np.array([0, 0, -1])
    out = ctl.step(q, np.zeros(7), down)
    ref = plain.step(q, np.zeros(7), down)
    assert oracle.steps == 1
    assert out.goal_index == 2 and np.array_equal(out.goal_probs, np.eye(4)[2])
    # the MaxEnt law pulls toward the believed cube: the twist turns toward cube 2, not the mean
    to_goal = np.asarray(PAPER_CUBES[2]) - ctl.kin.ee_pose(q).position
    cos = lambda a, b: a @ b / np.linalg.norm(a) / np.linalg.norm(b)  # noqa: E731
    assert cos(out.twist, to_goal) > cos(ref.twist, to_goal)


def test_a_lone_goal_is_certain_in_rt(rt_onnx):
    """Issue 14, defect 3: with one cube left MaxEnt's belief is 1, RT's grid score was ~0.18
    (w_g ~0.23, near its floor): a lone goal is certain in both."""
    cube = PAPER_CUBES[2]
    for mode in ("rt", "maxent"):
        ctl = Controller(ControllerConfig(mode=mode, model=str(rt_onnx), goals=(cube,)))
        q, dq = np.array(Q_READY, dtype=float), np.zeros(7)
        ctl.reset(q)
        out = None
        for _ in range(300):  # 1.2 s: several predictions take effect
            out = ctl.step(q, dq, np.array([1, -1, -1]))
            q, dq = q + out.joint_velocity * ctl.dt, out.joint_velocity
            assert np.array_equal(out.goal_probs, [1.0]), mode
        if mode == "rt":
            assert out.weights.w_g == 1.0  # gamma * 1, clipped at w_g_max
