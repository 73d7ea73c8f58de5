"""The simulated operator: reaches a cube in teleop, is seeded, can switch intent."""

import numpy as np
import pytest

from hil.operator import Operator, OperatorConfig
from rtctl import ConfigError, Controller, ControllerConfig
from rtctl.limits import Q_READY

CUBE = np.array([0.5871, -0.1281, 0.03])
OTHER = np.array([0.4119, 0.0356, 0.03])


def trial(ctl, op, seed, goal=CUBE, switch_to=None, max_s=30):
    rng = np.random.default_rng(seed)
    q, dq = np.array(Q_READY, float), np.zeros(7)
    ctl.reset(q)
    x = ctl.kin.ee_pose(q).position
    op.reset(goal, rng, x, switch_to)
    presses, xs = [], []
    b = np.zeros(3, int)
    for k in range(int(max_s * ctl.cfg.rate_hz)):
        if k % ctl.cfg.steps_per_tick == 0:
            b = op.tick(x)
            presses.append(b.copy())
            xs.append(x.copy())
        out = ctl.step(q, dq, b)
        q, dq = q + out.joint_velocity * ctl.dt, out.joint_velocity
        x = ctl.kin.ee_pose(q).position
        target = op.goal
        if np.linalg.norm(x[:2] - target[:2]) < 0.07 and x[2] < 0.1:
            return True, np.array(presses), np.array(xs)
    return False, np.array(presses), np.array(xs)


@pytest.fixture(scope="module")
def teleop():
    return Controller(ControllerConfig(mode="teleop"))


@pytest.mark.parametrize("policy", ["greedy", "multi", "boltzmann"])
def test_every_policy_reaches_the_cube_in_teleop(teleop, policy):
    ok, presses, _ = trial(teleop, Operator(OperatorConfig(policy=policy)), seed=1)
    assert ok
    assert set(np.unique(presses)) <= {-1, 0, 1}


def test_same_seed_same_presses(teleop):
    a = trial(teleop, Operator(), seed=5)[1]
    b = trial(teleop, Operator(), seed=5)[1]
    c = trial(teleop, Operator(), seed=6)[1]
    assert np.array_equal(a, b) and not (len(a) == len(c) and np.array_equal(a, c))


def test_intent_switch_is_recorded_and_the_new_goal_is_reached(teleop):
    op = Operator(OperatorConfig(switch_fraction=(0.3, 0.6)))
    ok, _, xs = trial(teleop, op, seed=2, goal=CUBE, switch_to=OTHER)
    assert ok and op.switch_tick is not None and 1 < op.switch_tick < len(xs)
    assert np.linalg.norm(xs[-1][:2] - OTHER[:2]) < np.linalg.norm(xs[-1][:2] - CUBE[:2])


def test_participants_differ_and_bad_policy_is_named():
    a = OperatorConfig.draw(np.random.default_rng(0))
    b = OperatorConfig.draw(np.random.default_rng(1))
    assert a != b
    with pytest.raises(ConfigError, match="policy='keyboard'"):
        OperatorConfig(policy="keyboard")
