"""The assistance laws, the MaxEnt predictor and the command limiter."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtctl.assist import (
    AssistConfig,
    AssistWeights,
    goal_direction,
    maxent_blend,
    rt_blend,
    trajectory_target,
    trajectory_weight,
    user_velocity,
)
from rtctl.errors import ConfigError
from rtctl.intent import MaxEntConfig, MaxEntPredictor
from rtctl.limits import PANDA, JointCommandLimiter
from rtctl.trigger_guard import TriggerGuard

GOALS = np.array([[0.6, 0.04, 0.03], [0.59, -0.13, 0.03], [0.41, -0.13, 0.03], [0.41, 0.04, 0.03]])
X = np.array([0.307, 0.0, 0.485])


def test_user_velocity_is_exactly_v_max_or_zero():
    assert np.allclose(np.linalg.norm(user_velocity(np.array([1, -1, 1]), 0.1)), 0.1)
    assert np.array_equal(user_velocity(np.zeros(3), 0.1), np.zeros(3))


def goal_weight(probs: np.ndarray, cfg: AssistConfig) -> float:
    """Reference ``w_g`` (vectorised): 0 when the probabilities are all zero or not finite."""
    p = np.asarray(probs, dtype=np.float64)
    if not (p.size and np.isfinite(p).all() and p.max() > 0):
        return 0.0
    g = cfg.gamma * float(p.max())
    w = max(g, cfg.w_g_floor) if cfg.w_g_rule == "max" else min(g, cfg.w_g_floor)
    return min(w, cfg.w_g_max) if cfg.w_g_max is not None else w


def _on_the_way(x, xy, i, cfg):
    """Whether another goal lies within the clearance of the x-y way from ``x`` to goal ``i``."""
    d = xy[i] - x
    t = np.clip(((xy - x) @ d) / (d @ d), 0.0, 1.0)
    gap = np.linalg.norm(x + t[:, None] * d - xy, axis=1)
    gap[i] = np.inf
    return bool((gap < cfg.approach_clearance).any())


def reference_rt_blend(x, v_u, goals, probs, predicted, n_past, n_pred, v_max, cfg):
    """The RT law of rtctl/assist.py's docstring in numpy, rule by rule (the scalar
    ``rt_blend`` is the fast version of this)."""
    if not float(v_u @ v_u) > 0:
        return np.zeros(3), AssistWeights()
    usable = probs is not None and np.isfinite(probs.sum()) and probs.max() > 0
    h = cfg.approach_height
    top_guarded = True
    if h is not None:  # the approach guard: goals not yet under the hand raised, never above x
        hold = min(h, x[2])
        far = ((goals[:, :2] - x[:2]) ** 2).sum(axis=1) > cfg.approach_radius**2
        if cfg.approach_clearance is not None:  # ... with another goal on the way there
            far &= np.array([_on_the_way(x[:2], goals[:, :2], i, cfg) for i in range(len(goals))])
        if usable:
            top_guarded = bool(far[int(np.argmax(probs))])
        goals = goals.copy()
        goals[far, 2] = np.maximum(goals[far, 2], hold)
    v_g = (
        np.zeros(3) if probs is None else goal_direction(x, goals, probs, v_max, cfg.goal_direction)
    )
    w_g = goal_weight(probs, cfg) if probs is not None and v_g.any() else 0.0
    target = trajectory_target(x, predicted, cfg.tff_point)
    if h is not None and target is not None and target[2] < min(h, x[2]) and top_guarded:
        target = np.array([target[0], target[1], min(h, x[2])])
    v_tr = np.zeros(3)
    if target is not None:
        d = target - x
        v_tr = v_max * d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-12 else np.zeros(3)
    w_tr = trajectory_weight(n_past, n_pred, cfg) if v_tr.any() else 0.0
    a_g = max(float(v_u @ v_g) / v_max**2, 0.0)
    a_tr = max(float(v_u @ v_tr) / v_max**2, 0.0)
    wg, wtr = np.sqrt(w_g * a_g), np.sqrt(w_tr * a_tr)
    blend = (1 - wg) * (v_u + wtr * v_tr) + wg * v_g
    n = np.linalg.norm(blend)
    v = v_max * blend / n if n > 1e-12 else v_u.copy()
    d = cfg.descent_height
    if d is not None and x[2] <= d:  # the final descent is the user's: never below min(u_z, 0)
        v[2] = max(v[2], min(v_u[2], 0.0))
    return v, AssistWeights(w_g, wg, w_tr, wtr, a_g, a_tr)


@settings(max_examples=300, deadline=None)
@given(
    x=st.tuples(*[st.floats(-0.6, 0.9)] * 3),
    v=st.tuples(*[st.floats(-1, 1)] * 3),
    p=st.lists(st.floats(0, 1), min_size=4, max_size=4),
    pred=st.lists(st.tuples(*[st.floats(-0.5, 0.9)] * 3), min_size=0, max_size=14),
    n_past=st.integers(0, 40),
    n_pred=st.integers(0, 30),
    switches=st.tuples(
        st.sampled_from(("max", "min")),
        st.sampled_from((1.0, None)),
        st.sampled_from(("weighted", "argmax")),
        st.integers(1, 5),
        st.sampled_from(("clip", "max")),
        st.sampled_from((None, 0.12, 0.3)),
        st.sampled_from((None, 0.08, 0.5)),
        st.sampled_from((None, 0.12, 0.5)),
    ),
    none_probs=st.booleans(),
)
def test_scalar_rt_blend_agrees_with_the_vectorised_rules(
    x, v, p, pred, n_past, n_pred, switches, none_probs
):
    w_g_rule, w_g_max, direction, tff, w_tr_rule, approach, clearance, descent = switches
    cfg = AssistConfig(
        w_g_rule=w_g_rule, w_g_max=w_g_max, goal_direction=direction, tff_point=tff,
        w_tr_rule=w_tr_rule, approach_height=approach, approach_radius=0.3,
        approach_clearance=clearance, descent_height=descent,
    )  # fmt: skip
    x, v_u = np.array(x), user_velocity(np.array(v), 0.1)
    probs = None if none_probs else np.array(p)
    predicted = np.array(pred).reshape(-1, 3) if pred else None
    got, gw = rt_blend(x, v_u, GOALS, probs, predicted, n_past, n_pred, 0.1, cfg)
    ref, rw = reference_rt_blend(x, v_u, GOALS, probs, predicted, n_past, n_pred, 0.1, cfg)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        [gw.w_g, gw.w_g_prime, gw.w_tr, gw.w_tr_prime, gw.a_g, gw.a_tr],
        [rw.w_g, rw.w_g_prime, rw.w_tr, rw.w_tr_prime, rw.a_g, rw.a_tr],
        rtol=0,
        atol=1e-12,
    )


def test_goal_weight_code_floor_paper_cap_and_clip():
    p = np.array([0.7, 0.1, 0.1, 0.1])
    assert goal_weight(p, AssistConfig(w_g_max=None)) == pytest.approx(0.91)
    assert goal_weight(np.full(4, 0.01), AssistConfig()) == pytest.approx(0.1)  # floor
    assert goal_weight(p, AssistConfig(w_g_rule="min")) == pytest.approx(0.1)  # paper's cap
    assert goal_weight(np.array([0.95, 0.05]), AssistConfig()) == 1.0  # our clip
    assert goal_weight(np.array([0.95, 0.05]), AssistConfig(w_g_max=None)) > 1.0
    assert goal_weight(np.zeros(4), AssistConfig()) == 0.0
    assert goal_weight(np.array([np.nan, 1.0]), AssistConfig()) == 0.0


def test_goal_direction_weighted_vs_argmax():
    p = np.array([0.0, 0.0, 0.6, 0.4])
    w = goal_direction(X, GOALS, p, 0.1, "weighted")
    a = goal_direction(X, GOALS, p, 0.1, "argmax")
    to2 = (GOALS[2] - X) / np.linalg.norm(GOALS[2] - X)
    assert np.allclose(a, 0.1 * to2) and not np.allclose(w, a)
    assert np.isclose(np.linalg.norm(w), 0.1)
    assert np.array_equal(goal_direction(X, GOALS, np.zeros(4), 0.1), np.zeros(3))


def test_trajectory_target_kth_point_below_and_first_point():
    pred = X + np.outer(np.arange(1, 8), [0.01, 0.0, -0.01])
    pred[0, 2] = X[2] + 0.01  # the first point is above the hand: skipped
    assert np.allclose(trajectory_target(X, pred, 4), pred[4])
    assert np.allclose(trajectory_target(X, pred, 1), pred[1])
    assert np.allclose(trajectory_target(X, pred[:3], 4), pred[2])  # fewer than 4: the last
    assert trajectory_target(X, pred + [0, 0, 1], 4) is None
    assert trajectory_target(X, None, 4) is None


def test_trajectory_weight_clip_and_paper_max():
    assert trajectory_weight(0, 30, AssistConfig()) == 0.7
    assert trajectory_weight(300, 30, AssistConfig()) == 0.1
    assert trajectory_weight(30, 30, AssistConfig()) == 0.5
    assert trajectory_weight(300, 30, AssistConfig(w_tr_rule="max")) == 0.7
    assert trajectory_weight(5, 0, AssistConfig()) == 0.0


def test_rt_blend_pulls_toward_the_believed_goal_and_keeps_speed():
    v_u = user_velocity(np.array([1, 0, -1]), 0.1)
    p = np.array([0.9, 0.05, 0.03, 0.02])
    v, w = rt_blend(X, v_u, GOALS, p, None, 0, 0, 0.1, AssistConfig())
    to0 = (GOALS[0] - X) / np.linalg.norm(GOALS[0] - X)
    assert np.isclose(np.linalg.norm(v), 0.1)
    assert v @ to0 > v_u @ to0  # turned toward the goal
    assert w.w_g == 1.0 and w.w_tr == 0.0
    # disagreement switches the goal field off: pressing away from every goal
    v2, w2 = rt_blend(
        X, user_velocity(np.array([-1, 0, 1]), 0.1), GOALS, p, None, 0, 0, 0.1, AssistConfig()
    )
    assert w2.w_g_prime == 0.0 and np.allclose(v2, user_velocity(np.array([-1, 0, 1]), 0.1))
    # no input: no motion
    v3, _ = rt_blend(X, np.zeros(3), GOALS, p, None, 0, 0, 0.1, AssistConfig())
    assert np.array_equal(v3, np.zeros(3))


@pytest.mark.slow
@settings(max_examples=2000, deadline=None)
@given(
    x=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    c=st.lists(st.integers(-1, 1), min_size=3, max_size=3),
    p=st.lists(st.floats(0, 1), min_size=4, max_size=4),
    n_past=st.integers(0, 500),
    n_pred=st.integers(0, 60),
    direction=st.sampled_from(["weighted", "argmax"]),
    rule=st.sampled_from(["max", "min"]),
    trigger=st.sampled_from([None, 0.07]),
)
def test_blends_are_finite_and_never_faster_than_v_max(
    x, c, p, n_past, n_pred, direction, rule, trigger
):
    x = np.array(x)
    v_u = user_velocity(np.array(c), 0.1)
    pred = x + np.outer(np.arange(1, 13), [0.0, 0.0, -0.01]) if n_pred else None
    cfg = AssistConfig(
        goal_direction=direction, w_g_rule=rule, w_g_max=None, trigger_radius=trigger
    )
    v, w = rt_blend(x, v_u, GOALS, np.array(p), pred, n_past, n_pred, 0.1, cfg)
    if trigger is not None and any(c):
        v = TriggerGuard(cfg, 250.0)(x, v_u, v, GOALS, 0.1)
    assert np.all(np.isfinite(v)) and np.linalg.norm(v) <= 0.1 + 1e-12
    assert np.isfinite([w.w_g, w.w_g_prime, w.w_tr, w.w_tr_prime]).all()
    m = maxent_blend(x, v_u, GOALS, np.array(p), 0.1)
    assert np.all(np.isfinite(m)) and np.linalg.norm(m) <= 0.1 + 1e-12
    if not any(c):
        assert not v.any() and not m.any()


def test_maxent_constants_and_frozen_state():
    me = MaxEntPredictor(GOALS)
    d = np.array([0.05, 0.1, 0.2])
    assert np.allclose(me.value(d), [7.5 * 0.0025 + 0.005, 0.075 + 0.01, 0.6 * (1.6 * 0.2 - 0.075)])
    assert np.allclose(me.cost(np.array([0.05, 0.2])), [0.01 * (15 * 0.05 + 0.1), 0.016])
    # pressing toward goal 0 from near it makes it the most probable
    x = GOALS[0] + [-0.15, 0.0, 0.1]
    v_u = 0.1 * (GOALS[0] - x) / np.linalg.norm(GOALS[0] - x)
    live = MaxEntPredictor(GOALS)
    frozen = MaxEntPredictor(GOALS, MaxEntConfig(frozen_state=True))
    frozen.reset(np.array([0.307, 0.0, 0.485]))
    for _ in range(30):
        pl = live.update(x, v_u)
        pf = frozen.update(x, v_u)
        x = x + 0.1 * v_u * 0.3
    assert np.argmax(pl) == 0 and pl.max() > 0.28  # MaxEnt learns slowly (~0.01 nat/step)
    assert pf.max() < pl.max()  # the released (frozen) variant barely moves
    assert abs(pl.sum() - 1) < 1e-9 and pl.max() <= 0.99 + 1e-12


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_limiter_keeps_velocity_acceleration_jerk_and_position(seed):
    rng = np.random.default_rng(seed)
    L = PANDA.with_margin().joint
    dt = 0.004
    lim = JointCommandLimiter(L, dt)
    q = rng.uniform(L.q_min + 0.1, L.q_max - 0.1)
    v_prev, a_prev = np.zeros(7), np.zeros(7)
    for _ in range(200):
        des = rng.normal(0, 3, 7) * rng.integers(0, 2)
        v = lim(q, des)
        a = (v - v_prev) / dt
        assert np.all(np.abs(v) <= L.dq_max + 1e-12)
        assert np.all(np.abs(a) <= L.ddq_max + 1e-6)
        assert np.all(np.abs(a - a_prev) / dt <= L.dddq_max * (1 + 1e-6) + 1e-6)
        q = q + v * dt
        assert np.all(q >= PANDA.joint.q_min) and np.all(q <= PANDA.joint.q_max)
        v_prev, a_prev = v, a


def test_the_approach_guard_comes_down_onto_the_goal_not_onto_a_cube_on_the_way():
    """Above a neighbour 8 cm short of the goal, at the HIL trigger's 0.10 m, the unguarded
    law pulls down (the straight line to the goal's centre); the guarded one holds the height
    until the hand is within 4 cm of the goal in x-y, then lets the goal pull it down."""
    goals = np.array([[0.55, 0.05, 0.03], [0.63, 0.05, 0.03]])
    p = np.array([0.0, 1.0])
    x = np.array([0.55, 0.05, 0.10])
    v_u = user_velocity(np.array([1, 0, 0]), 0.1)  # pressing on toward the goal, level
    free, _ = rt_blend(x, v_u, goals, p, None, 0, 0, 0.1, AssistConfig())
    guarded_cfg = AssistConfig(approach_height=0.12)
    held, _ = rt_blend(x, v_u, goals, p, None, 0, 0, 0.1, guarded_cfg)
    assert free[2] < -0.01 and held[2] == pytest.approx(0.0, abs=1e-12)  # level, not up
    over = np.array([0.61, 0.05, 0.15])  # 2 cm short of the goal: within the radius
    down, _ = rt_blend(over, v_u, goals, p, None, 0, 0, 0.1, guarded_cfg)
    assert down[2] < -0.01
    high = np.array([0.40, 0.05, 0.30])  # far and high: it pulls toward the point above
    v, _ = rt_blend(high, v_u, goals, p, None, 0, 0, 0.1, guarded_cfg)
    above = goals.copy()
    above[:, 2] = 0.12
    ref, _ = rt_blend(high, v_u, above, p, None, 0, 0, 0.1, AssistConfig())
    np.testing.assert_allclose(v, ref, atol=1e-15)
    with pytest.raises(ConfigError, match="approach"):
        AssistConfig(approach_height=float("nan"))


def test_with_a_clearance_only_a_goal_with_a_cube_on_the_way_is_approached_from_above():
    goals = np.array([[0.55, 0.05, 0.03], [0.63, 0.05, 0.03], [0.40, -0.30, 0.03]])
    x = np.array([0.45, 0.05, 0.20])
    v_u = user_velocity(np.array([1, 0, -1]), 0.1)
    cfg = AssistConfig(approach_height=0.12, approach_clearance=0.08)
    for goal, guarded in ((1, True), (2, False)):  # cube 0 lies on the way to 1, none to 2
        p = np.eye(3)[goal]
        got, _ = rt_blend(x, v_u, goals, p, None, 0, 0, 0.1, cfg)
        free, _ = rt_blend(x, v_u, goals, p, None, 0, 0, 0.1, AssistConfig())
        always, _ = rt_blend(x, v_u, goals, p, None, 0, 0, 0.1, AssistConfig(approach_height=0.12))
        np.testing.assert_allclose(got, always if guarded else free, atol=1e-15)
        assert not np.allclose(always, free)  # without a clearance both would be raised


def test_the_shipped_law_guards_the_approach_and_the_papers_does_not():
    from rtctl.config import SHIPPED_ASSIST, ControllerConfig

    shipped = ControllerConfig(mode="teleop").assist
    assert shipped == SHIPPED_ASSIST and shipped.w_g_rule == "confidence"
    assert (shipped.approach_height, shipped.approach_clearance) == (0.12, 0.08)
    assert (shipped.trigger_radius, shipped.trigger_height) == (0.07, 0.10)
    paper = ControllerConfig.paper(mode="teleop").assist
    assert paper.approach_height is None and paper.trigger_radius is None


def test_below_the_descent_height_the_assistance_never_descends_faster_than_the_user():
    """A belief still on the cube the user left, right under the hand: without the rule the
    assistance takes the hand down onto it while the user presses sideways; with it the hand
    stays level, and once the user presses down it follows at the user's rate, not faster."""
    goals = np.array([[0.5, 0.0, 0.03], [0.5, 0.2, 0.03]])
    p = np.array([0.98, 0.02])
    x = np.array([0.47, 0.0, 0.115])  # under the approach height, by the old cube
    sideways = user_velocity(np.array([1.0, 0.0, 0.0]), 0.1)
    free = AssistConfig(w_g_rule="confidence", approach_height=0.12)
    gated = replace(free, descent_height=0.12)
    v_free, _ = rt_blend(x, sideways, goals, p, None, 0, 0, 0.1, free)
    v_gated, _ = rt_blend(x, sideways, goals, p, None, 0, 0, 0.1, gated)
    assert v_free[2] < -0.01  # the attraction pulls the hand down onto the old cube
    assert v_gated[2] == 0.0 and v_gated[0] > 0  # level, and still the user's way
    down = user_velocity(np.array([1.0, 0.0, -1.0]), 0.1)
    v_down, _ = rt_blend(x, down, goals, p, None, 0, 0, 0.1, gated)
    assert min(down[2], 0.0) <= v_down[2] < 0.0
    # above the height the rule does nothing
    high = np.array([0.47, 0.0, 0.2])
    assert np.array_equal(
        rt_blend(high, sideways, goals, p, None, 0, 0, 0.1, free)[0],
        rt_blend(high, sideways, goals, p, None, 0, 0, 0.1, gated)[0],
    )
    with pytest.raises(ConfigError, match="descent_height"):
        AssistConfig(descent_height=float("inf"))
