"""rtctl's MaxEnt predictor and both assistance blends match the authors' arithmetic to 1e-14.

The references below restate, one scalar step at a time, what the released code computes
(docs/sources.md#law):

- RT_ws ``SharedControlPybullet.py``: ``TrajectronExecute`` (the RT blend) and
  ``staticExecute`` (the MaxEnt blend, with the user's twist × 1.3 sent to the predictor),
  ``PotentialFunction2.getCATwist`` (``sum_i p_i (k_a / d_i) (g_i - x)``, rescaled by
  ``Utils.setTwist`` to v_max);
- the predictor_assistance package (``HuberAssistancePolicy``, ``AssistancePolicy`` with
  ACTION_APPLY_TIME 0.1, ``AssistancePolicyOneTarget`` with 0.01, ``GoalPredictorAssistance``
  with its log-sum-exp and its log-space 0.99 clip), whose robot state is never updated in
  RT_ws (``frozen_state=True``); the live variant is Javdani's, with the state updated.

They share no code with rtctl. RT's weight w_g is the authors' unclipped one
(``AssistConfig(w_g_max=None)``). Inputs are generic (no zero-length vectors: the authors'
``setTwist`` divides by zero there, where rtctl returns zeros by design).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtctl.assist import AssistConfig, maxent_blend, rt_blend, user_velocity
from rtctl.intent import MaxEntConfig, MaxEntPredictor

V_MAX = 0.1
K_A = 0.05  # attractive_gain (it cancels in setTwist)
TOL = 1e-14


def set_twist(t, vmax):
    """Utils.setTwist: the linear part rescaled to ``vmax`` (no zero guard)."""
    x, y, z = t[0], t[1], t[2]
    module = math.sqrt(x**2 + y**2 + z**2)
    return np.array([vmax * x / module, vmax * y / module, vmax * z / module])


def ca_twist(x, goals, probs, vmax):
    """PotentialFunction2.getCATwist with no obstacles and no escape points."""
    total = np.zeros(3)
    for g, p in zip(goals, probs, strict=True):
        d = np.linalg.norm(g - x)
        total += p * (K_A / d) * (g - x)
    return set_twist(total, vmax)


def authors_rt(x, command, goals, probs, traj, n_past, vmax):
    """One TrajectronExecute step: (final twist, k_g, k_g', k_tr, k_tr')."""
    u = set_twist(command, vmax)
    k_g = max(np.max(np.array(probs)) * 1.3, 0.1)
    ca = ca_twist(x, goals, probs, vmax)
    a_g = max((ca * u).sum() / vmax**2, 0)
    k_g_prime = np.sqrt(k_g * a_g)
    below = traj[traj[:, -1] < x[-1], :][:4]
    if len(below):
        tr = set_twist(below[-1] - x, vmax)
        a_tr = max((tr * u).sum() / vmax**2, 0)
        k_tr = min(max(0.1, traj.shape[0] / (n_past + traj.shape[0])), 0.7)
    else:  # the authors' IndexError branch
        tr, a_tr, k_tr = np.zeros(3), 0.0, 0.0
    k_tr_prime = np.sqrt(a_tr * k_tr)
    final = set_twist(
        ca * k_g_prime + u * (1 - k_g_prime) + (1 - k_g_prime) * k_tr_prime * tr, vmax
    )
    return final, k_g, k_g_prime, k_tr, k_tr_prime


def authors_maxent_blend(x, command, goals, probs, vmax):
    """One staticExecute step's twist: setTwist(twist_ca + twist_user)."""
    u = set_twist(command, vmax)
    return set_twist(ca_twist(x, goals, probs, vmax) + u, vmax)


class AuthorsMaxEnt:
    """The predictor_assistance chain, translation only, one goal at a time."""

    L, DELTA, C = 1.5, 0.10, 0.1  # TRANSLATION_LINEAR_MULTIPLIER, _DELTA_SWITCH, _CONSTANT_ADD
    TAU = 0.01  # AssistancePolicyOneTarget.ACTION_APPLY_TIME
    APPLY = 0.1  # AssistancePolicy.ACTION_APPLY_TIME
    MAX_P = 0.99

    def __init__(self, goals, ee):
        self.goals = [np.array(g, dtype=float) for g in goals]
        self.log = np.log((1.0 / len(goals)) * np.ones(len(goals)))
        self.ee = np.array(ee, dtype=float)
        self.total = self.L + self.C
        self.quad = self.L / self.DELTA
        self.quad_half = 0.5 * self.quad
        self.subtract = self.L * self.DELTA * 0.5

    def value(self, d):
        if d <= self.DELTA:
            return self.quad_half * d * d + self.C * d
        return 0.6 * (self.total * d - self.subtract)

    def cost(self, d):
        if d > self.DELTA:
            return self.TAU * self.total
        return self.TAU * (self.quad * d + self.C)

    def update(self, twist, ee=None):
        """``twist``: what the controller sends (1.3 × the user's); ``ee``: the live pose
        (None: RT_ws, whose state never updates)."""
        if ee is not None:
            self.ee = np.array(ee, dtype=float)
        after = self.ee.copy()
        if np.linalg.norm(twist) >= 1e-10:
            after += self.APPLY * twist
        v = np.array([self.value(np.linalg.norm(self.ee - g)) for g in self.goals])
        q = np.array(
            [
                self.cost(np.linalg.norm(self.ee - g)) + self.value(np.linalg.norm(after - g))
                for g in self.goals
            ]
        )
        self.log += 1.0 * (v - q)
        m = self.log.max()
        self.log = self.log - (m + np.log(np.sum(np.exp(self.log - m))))
        i = int(np.argmax(self.log))
        if len(self.log) > 1 and self.log[i] > np.log(self.MAX_P):
            diff = np.exp(self.log[i]) - self.MAX_P
            per = diff / (len(self.log) - 1.0)
            self.log += np.log(1.0 + per / np.exp(self.log))
            self.log[i] = np.log(self.MAX_P)
        return np.exp(self.log)


def random_goals(rng, n=4):
    return np.column_stack(
        (rng.uniform(0.35, 0.7, n), rng.uniform(-0.3, 0.3, n), rng.uniform(0.0, 0.06, n))
    )


def random_command(rng):
    while True:
        c = rng.integers(-1, 2, 3).astype(float)
        if c.any():
            return c


def test_rt_blend_is_the_authors_arithmetic():
    rng = np.random.default_rng(2024)
    cfg = AssistConfig(w_g_max=None)  # the authors' unclipped w_g
    over_one = 0
    for _ in range(1000):
        goals = random_goals(rng)
        x = np.array([rng.uniform(0.25, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.1, 0.5)])
        probs = rng.dirichlet(np.full(4, rng.choice([0.2, 1.0, 5.0])))
        command = random_command(rng)
        n = int(rng.integers(1, 40))
        traj = x + np.cumsum(rng.normal([0, 0, -0.004], 0.006, (n, 3)), 0)
        n_past = int(rng.integers(0, 60))
        ref, k_g, k_gp, k_tr, k_trp = authors_rt(x, command, goals, probs, traj, n_past, V_MAX)
        got, w = rt_blend(
            x, user_velocity(command, V_MAX), goals, probs, traj, n_past, n, V_MAX, cfg
        )
        np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)
        np.testing.assert_allclose(
            [w.w_g, w.w_g_prime, w.w_tr, w.w_tr_prime], [k_g, k_gp, k_tr, k_trp], rtol=0, atol=TOL
        )
        over_one += k_g > 1
    assert over_one > 10  # the unclipped w_g > 1 branch was exercised


def test_maxent_blend_is_the_authors_arithmetic():
    rng = np.random.default_rng(7)
    for _ in range(1000):
        goals = random_goals(rng)
        x = np.array([rng.uniform(0.25, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.1, 0.5)])
        probs = rng.dirichlet(np.ones(4))
        command = random_command(rng)
        ref = authors_maxent_blend(x, command, goals, probs, V_MAX)
        got = maxent_blend(x, user_velocity(command, V_MAX), goals, probs, V_MAX)
        np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


@pytest.mark.parametrize("frozen", [True, False], ids=["released-frozen", "javdani-live"])
def test_maxent_predictor_is_the_authors_arithmetic(frozen):
    """Whole reaches of 300 updates with random button presses, the belief compared at every
    step."""
    rng = np.random.default_rng(11 + frozen)
    for _ in range(5):
        goals = random_goals(rng)
        start = np.array([0.31, 0.0, 0.48])
        ours = MaxEntPredictor(goals, MaxEntConfig(frozen_state=frozen))
        ours.reset(start)
        ref = AuthorsMaxEnt(goals, start)
        x = start.copy()
        for _ in range(300):
            command = random_command(rng)
            v_u = user_velocity(command, V_MAX)
            p_ref = ref.update(set_twist(command, V_MAX) * 1.3, None if frozen else x)
            np.testing.assert_allclose(ours.update(x, v_u), p_ref, rtol=0, atol=TOL)
            x = x + 0.004 * v_u / V_MAX


def test_maxent_predictor_clip_is_the_authors_arithmetic():
    """Pressing straight at one of three goals (one ahead, two behind) for 400 updates takes
    the live belief to the 0.99 clip, whose excess is redistributed at every step after."""
    goals = np.array([[0.5, 0.25, 0.03], [0.5, -0.25, 0.03], [0.3, -0.2, 0.03]])
    start = np.array([0.5, 0.0, 0.05])
    ours = MaxEntPredictor(goals)
    ours.reset(start)
    ref = AuthorsMaxEnt(goals, start)
    x, command, clipped = start.copy(), np.array([0.0, 1.0, 0.0]), 0
    for _ in range(400):
        v_u = user_velocity(command, V_MAX)
        p_ref = ref.update(set_twist(command, V_MAX) * 1.3, x)
        p = ours.update(x, v_u)
        np.testing.assert_allclose(p, p_ref, rtol=0, atol=TOL)
        clipped += bool(p.max() >= 0.99 - 1e-15)
        x = x + 0.0005 * v_u / V_MAX
    assert clipped > 50, clipped
