"""The trigger guard (rtctl.trigger_guard): the assisted hand never enters a grasp trigger the
user's own command does not claim, and the descent onto a claimed cube is untouched."""

from dataclasses import replace

import numpy as np
import pytest

from rtctl import trigger_guard as tg
from rtctl.assist import AssistConfig, rt_blend, user_velocity
from rtctl.config import SHIPPED_ASSIST
from rtctl.errors import ConfigError

V = 0.1  # v_max [m/s]
GUARDED = SHIPPED_ASSIST  # the trigger guard at the HIL's trigger, 7 cm below 0.10 m
FREE = replace(SHIPPED_ASSIST, trigger_radius=None)
A, B = [0.25, 0.35, 0.03], [0.70, 0.30, 0.03]


def fires(x, cubes):
    """The HIL's trigger: the x-y nearest cube within 7 cm, below 0.10 m (or None)."""
    d = np.linalg.norm(np.asarray(cubes)[:, :2] - x[:2], axis=1)
    return int(np.argmin(d)) if x[2] < 0.10 and d.min() < 0.07 else None


def drive(x0, buttons, goals, probs, cfg, seconds=8.0, dt=0.004):
    """Integrate the RT blend's velocity, guarded as the controller guards it at ``1 / dt``, from
    ``x0`` under a held command; returns the cube the trigger takes (or None) and the path."""
    x, g = np.array(x0, float), np.array(goals, float)
    v_u = user_velocity(np.array(buttons), V)
    guard = tg.TriggerGuard(cfg, 1 / dt) if cfg.trigger_radius is not None else None
    path = [x.copy()]
    for _ in range(int(seconds / dt)):
        v, _ = rt_blend(x, v_u, g, np.array(probs, float), None, 0, 0, V, cfg)
        if guard is not None:
            v = guard(x, v_u, v, g, V)
        x = x + v * dt
        path.append(x.copy())
        hit = fires(x, goals)
        if hit is not None:
            return hit, np.array(path)
    return None, np.array(path)


def test_over_a_cube_with_no_lateral_command_it_lets_go():
    assert tg.min_vz(0.25, 0.35, 0.11, 0.0, 0.0, [A, B], 0.07, 0.10, 0.02, 5.0, 0, 0, V) is None
    # a joystick's tremor (a small lateral part of a descent), even one the hand does not follow
    ux, uy, _ = user_velocity(np.array([0.01, -0.02, -0.06]), V)
    assert tg.min_vz(0.25, 0.35, 0.11, ux, uy, [A, B], 0.07, 0.10, 0.02, 5.0, 0, 0, V) is None
    ux, uy, _ = user_velocity(np.array([0.06, 0.0, -0.06]), V)  # a heading: +x, away from A
    assert tg.min_vz(0.25, 0.35, 0.11, ux, uy, [A, B], 0.07, 0.10, 0.02, 5.0, 0, 0, V) is not None


def test_a_command_leading_away_from_the_nearest_cube_keeps_the_floor():
    # 5 cm from A, the user presses +x, away from it (A lies at -x)
    low = tg.min_vz(0.30, 0.35, 0.14, V, 0.0, [A, B], 0.07, 0.10, 0.02, 5.0, V, 0.0, V)
    assert low == pytest.approx(5.0 * (0.12 - 0.14))
    below = tg.min_vz(0.30, 0.35, 0.11, V, 0.0, [A, B], 0.07, 0.10, 0.02, 5.0, V, 0.0, V)
    assert below == pytest.approx(5.0 * 0.01)  # under the floor: lifted back to it


def test_a_cube_on_the_way_to_another_is_not_claimed():
    near, far = [0.40, 0.0, 0.03], [0.50, 0.0, 0.03]
    args = (0.33, 0.0, 0.13, V, 0.0)
    assert not tg.claims([near, far], 0, 0.33, 0.0, V, 0.0, 0.02, 0.07, V, 0.0, V)
    assert tg.min_vz(*args, [near, far], 0.07, 0.10, 0.02, 5.0, V, 0.0, V) is not None
    assert tg.claims([near], 0, 0.33, 0.0, V, 0.0, 0.02, 0.07, V, 0.0, V)  # alone: claimed
    assert tg.min_vz(*args, [near], 0.07, 0.10, 0.02, 5.0, V, 0.0, V) is None


def test_a_press_the_hand_does_not_follow_claims_nothing():
    # the user presses +x toward the cube 5 cm ahead, but the hand is carried -x
    goals = [[0.40, 0.0, 0.03]]
    assert tg.claims(goals, 0, 0.35, 0.0, V, 0.0, 0.02, 0.07, V, 0.0, V)
    assert not tg.claims(goals, 0, 0.35, 0.0, V, 0.0, 0.02, 0.07, -0.05, 0.0, V)
    assert not tg.claims(goals, 0, 0.35, 0.0, V, 0.0, 0.02, 0.07, 0.005, 0.0, V)


def test_a_raised_z_velocity_keeps_the_speed_within_v_max():
    vx, vy, vz = tg.apply((0.08, 0.0, -0.06), 0.05, V)
    assert vz == 0.05 and np.hypot(np.hypot(vx, vy), vz) <= V + 1e-15 and vx > 0
    assert tg.apply((0.08, 0.0, -0.06), None, V) == (0.08, 0.0, -0.06)
    assert tg.apply((0.0, 0.0, -0.06), 1.0, V) == (0.0, 0.0, V)  # a lift is capped at v_max


def test_a_belief_that_lags_a_change_of_mind_cannot_take_the_hand_into_the_cube_it_left():
    """The belief is certain of A; the user presses toward B (+x, +y, down) from near A. The
    law alone pulls the hand down onto A (the trigger fires on it); guarded, it never does."""
    start, presses, probs = [0.265, 0.25, 0.20], (1, 1, -1), [1.0, 0.0]
    hit, _ = drive(start, presses, [A, B], probs, FREE)
    assert hit == 0  # the attack works on the unguarded law
    hit, path = drive(start, presses, [A, B], probs, GUARDED)
    assert hit is None
    near_a = np.linalg.norm(path[:, :2] - np.array(A[:2]), axis=1) < 0.07
    assert near_a.any() and path[near_a, 2].min() >= 0.10


def test_passing_low_over_one_cube_toward_the_next_does_not_grasp_it():
    near, far = [0.40, 0.0, 0.03], [0.52, 0.0, 0.03]
    hit, _ = drive([0.25, 0.0, 0.14], (1, 0, -1), [near, far], [0.5, 0.5], GUARDED, seconds=4)
    assert hit != 0
    free, _ = drive([0.25, 0.0, 0.14], (1, 0, -1), [near, far], [0.5, 0.5], FREE, 4)
    assert free == 0  # unguarded, the descent pressed on the way takes the first cube


def test_the_descent_onto_a_claimed_cube_is_the_same_as_without_the_guard():
    for start, presses in (([0.25, 0.35, 0.3], (0, 0, -1)), ([0.25, 0.29, 0.2], (0, 1, -1))):
        hit, path = drive(start, presses, [A, B], [0.9, 0.1], GUARDED)
        ref, ref_path = drive(start, presses, [A, B], [0.9, 0.1], FREE)
        assert hit == ref == 0 and np.array_equal(path, ref_path)


def test_a_claim_holds_its_hold_time_and_no_longer():
    """Over A the user presses down (a claim), then sideways away from A: released for
    ``trigger_hold`` (0.15 s: 37 steps at 250 Hz), then the floor."""
    guard = tg.TriggerGuard(GUARDED, 250.0)
    x, g, v = np.array([0.25, 0.35, 0.115]), np.array([A, B]), np.array([0.0, 0.0, -0.1])
    down, away = user_velocity(np.array([0, 0, -1]), V), user_velocity(np.array([1, 0, -1]), V)
    assert np.array_equal(guard(x, down, v, g, V), v)
    seen = [guard(x, away, np.array([0.07, 0.0, -0.07]), g, V)[2] for _ in range(45)]
    held = round(GUARDED.trigger_hold * 250)
    assert all(z == -0.07 for z in seen[:held]) and all(z > 0 for z in seen[held:])
    guard.reset()  # a new reach: nothing claimed
    assert guard(x, away, np.array([0.07, 0.0, -0.07]), g, V)[2] > 0


def test_with_no_hold_the_guard_is_the_memoryless_rule():
    guard = tg.TriggerGuard(replace(GUARDED, trigger_hold=0.0), 250.0)
    rng = np.random.default_rng(5)
    g = np.array([A, B, [0.5, 0.0, 0.03]])
    for _ in range(2000):
        x = np.array([rng.uniform(0.2, 0.75), rng.uniform(-0.1, 0.4), rng.uniform(0.05, 0.2)])
        v_u = user_velocity(rng.integers(-1, 2, 3), V)
        v = rng.uniform(-0.06, 0.06, 3)
        low = tg.min_vz(*x, v_u[0], v_u[1], g.tolist(), 0.07, 0.10, 0.02, 5.0, v[0], v[1], V)
        assert np.array_equal(guard(x, v_u, v, g, V), np.array(tg.apply(tuple(v), low, V)))


@pytest.mark.parametrize(
    "field, value",
    [
        ("trigger_radius", 0.0),
        ("trigger_radius", float("nan")),
        ("trigger_height", float("inf")),
        ("trigger_margin", -0.01),
        ("trigger_rate", 0.0),
        ("trigger_hold", -0.1),
    ],
)
def test_a_bad_guard_is_refused_by_name(field, value):
    kw = {"trigger_radius": 0.07, field: value}
    with pytest.raises(ConfigError, match=f"{field}={value!r}"):
        AssistConfig(**kw)
