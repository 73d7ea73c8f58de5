"""The benchmark's operator styles (hil/person/styles.py): seeded, each its own mechanism, each
completes a lockstep teleop trial."""

from dataclasses import replace

import numpy as np
import pytest

from hil.person.operator import OperatorConfig
from hil.person.styles import STYLES, style_config
from rtctl.errors import ConfigError
from studies.styles.tuning import summarize_style, trial_figures

#: One cube, close to home: a short trial per style (the tuning command runs the full scene).
ONE_CUBE = ((0.5871, -0.1281, 0.03),)


def test_the_styles_in_the_benchmarks_order():
    assert STYLES == (
        "six_button",
        "continuous",
        "noisy",
        "laggy",
        "single_axis",
        "hesitant",
        "switch",
        "reddy_laggy",
        "reddy_noisy",
        "single_dof",
        "mode_switch",
    )
    from rtctl.vocab import DATA_STYLES

    assert DATA_STYLES == STYLES[:7]  # operator data keeps its seven unless asked


@pytest.mark.parametrize("seed", [0, 7, 1003, 3000])
def test_six_button_is_the_calibrated_draw_of_the_seed(seed):
    assert style_config("six_button", seed) == OperatorConfig.draw(np.random.default_rng([seed, 1]))


@pytest.mark.parametrize("style", STYLES)
def test_each_style_is_deterministic_per_seed_and_varies_between_participants(style):
    a, b = style_config(style, 11), style_config(style, 11)
    assert a == b and a != style_config(style, 12)


def test_each_style_sets_its_own_mechanism_on_the_seeds_participant():
    base = style_config("six_button", 5)
    got = {s: style_config(s, 5) for s in STYLES}
    assert got["continuous"].input == "twist" and base.input == "buttons"
    assert got["noisy"].policy == "boltzmann" and got["noisy"].beta < 5 < base.beta
    assert 0.5 < got["laggy"].p_repeat < 0.9 and base.p_repeat == 0
    assert got["single_axis"] == replace(base, multi_prob=0.0)
    assert got["hesitant"].p_hesitate >= 0.5 and base.p_hesitate == 0
    assert got["switch"].switch_fraction == (0.2, 0.8) and base.switch_fraction is None
    assert got["reddy_laggy"] == replace(base, p_repeat=0.8)  # the field's, exactly
    assert got["reddy_noisy"] == replace(base, p_random=0.5)
    assert got["single_dof"] == replace(base, single_dof_ticks=5)
    assert got["mode_switch"] == replace(base, mode_ticks=20)
    # the same person in every style: the six-button draw's dead band is kept
    assert all(c.deadband == base.deadband for c in got.values())
    # and every style is a different participant config
    assert len({repr(c) for c in got.values()}) == len(STYLES)


def test_an_unknown_style_names_itself_and_the_valid_ones():
    with pytest.raises(ConfigError, match=r"'keyboard'.*six_button.*switch"):
        style_config("keyboard", 0)


def test_trial_figures_count_time_and_inputs_from_the_recorded_ticks():
    t = {"success": True, "steps": 1000, "path_m": 0.6, "straight_m": 0.5}
    t["buttons"] = [[0, 0, 0], [0, 0, 0], [0.05, 0, 0], [0, 0, 0], [0, -0.01, 0]]
    f = trial_figures(t, every=25, rate_hz=250.0)
    assert f["inputs"] == 2 and f["time_s"] == (1000 - 2 * 25) / 250.0
    s = summarize_style([f, f | {"success": False, "time_s": 3.0}], max_trial_s=40.0)
    assert s["success_rate"] == 0.5 and s["time_s_mean"] == f["time_s"]
    assert s["time_s_mean_failure_as_timeout"] == (f["time_s"] + 40.0) / 2
    assert s["path_over_straight"] == pytest.approx(1.2)


@pytest.mark.parametrize("style", STYLES)
def test_each_style_completes_a_short_lockstep_teleop_trial(style):
    from hil.run import RunConfig, run
    from rtctl.features import steps_per_tick

    cubes = ONE_CUBE if style != "switch" else ONE_CUBE + ((0.4119, 0.0356, 0.03),)
    cfg = RunConfig(
        mode="teleop",
        model=None,
        operator=style_config(style, 3000),
        switch=style == "switch",
        seed=3000,
        max_trial_s=25.0,
        record_paths=True,
        cubes=cubes,
    )
    res = run(cfg)
    t = res.trials[0]
    assert t.success, (style, t)
    ticks = np.array(t.buttons)
    twist = style == "continuous"
    assert ticks.dtype == (np.float64 if twist else np.int64)
    assert (res.driver["rx_twist"] > 0) == twist
    f = trial_figures(res.to_dict()["trials"][0], steps_per_tick(cfg.rate_hz), cfg.rate_hz)
    # the trial books count non-zero Buttons and Twist frames: the same figures
    assert f["inputs"] > 0 and (f["inputs"], f["time_s"]) == (t.inputs, t.time_s)
    if style == "switch":
        assert t.switch_goal is not None and t.grasped == t.switch_goal


def _ticks_of(op, n=200, seed=5, start=(0.3, 0.0, 0.4), goal=(0.6, 0.15, 0.03)):
    """``n`` ticks of operator ``op`` from ``start``, the grasp point held still there (what it
    presses depends only on where it sees itself)."""
    op.reset(np.array(goal), np.random.default_rng(seed), np.array(start))
    return np.array([op.tick(np.array(start)) for _ in range(n)])


def _ticks(style, n=200, seed=5, **kw):
    from hil.person.operator import Operator

    return _ticks_of(Operator(style_config(style, seed)), n, seed, **kw)


def test_the_fields_laggy_pilot_repeats_its_last_command_eight_times_in_ten():
    from hil.person.operator import Operator

    cfg = style_config("reddy_laggy", 5)
    op = Operator(cfg)
    op.reset(np.array([0.6, 0.15, 0.03]), np.random.default_rng(1), np.array([0.3, 0.0, 0.4]))
    rng_draws = []
    held = 0
    x = np.array([0.3, 0.0, 0.4])
    for _ in range(3000):  # moving toward the goal so that its decisions change
        before = op.buttons.copy()
        b = op.tick(x)
        x = x + 0.01 * b
        rng_draws.append(np.array_equal(b, before))
        held += 1
    assert 0.8 <= np.mean(rng_draws) <= 0.95  # 0.8 repeats, plus decisions that repeat


def test_the_fields_noisy_pilot_takes_a_random_action_half_the_time():
    from hil.person.operator import Operator

    # a participant without slips, pauses or perception noise, held still far from its goal:
    # its own decision is the same every tick, so the random actions show
    exact = dict(p_slip=0.0, p_pause=0.0, sigma0=0.0, sigma_gain=0.0, multi_prob=1.0)
    own = _ticks_of(Operator(replace(style_config("six_button", 5), **exact)), n=50)
    assert len({tuple(r) for r in own[5:]}) == 1
    a = _ticks_of(Operator(replace(style_config("reddy_noisy", 5), **exact)), n=4000)
    agree = (a == own[-1]).all(axis=1).mean()
    assert 0.5 < agree < 0.56  # its own half, plus 1/27 of the random half by chance
    assert len({tuple(r) for r in a}) == 27  # every state, none included


def test_the_single_dof_user_presses_one_axis_the_largest_error_five_ticks_at_a_time():
    a = _ticks("single_dof", n=100, start=(0.3, 0.0, 0.6), goal=(0.6, 0.05, 0.03))
    assert (np.abs(a).sum(axis=1) <= 1).all()  # one button at most
    assert (a[:, 2] == -1).all()  # z: 0.53 m to the aim height, x 0.3 m: the largest
    b = _ticks("single_dof", n=100, start=(0.3, 0.0, 0.12), goal=(0.6, 0.05, 0.03))
    assert (b[:, 0] == 1).all()  # x now the largest
    # a decision every 5 ticks: where the two errors are close, the axis changes only on them
    c = _ticks("single_dof", n=200, start=(0.3, 0.0, 0.4), goal=(0.6, 0.05, 0.03))
    changes = np.flatnonzero((c[1:] != c[:-1]).any(axis=1)) + 1
    assert len(changes) and (changes % 5 == 0).all()


def test_the_mode_switching_user_moves_x_y_then_z_twenty_ticks_each():
    a = _ticks("mode_switch", n=80, start=(0.3, 0.0, 0.4), goal=(0.6, 0.15, 0.03))
    mode = (np.arange(80) // 20) % 2  # 0: x-y, 1: z
    assert not a[mode == 0, 2].any() and not a[mode == 1, :2].any()
    assert a[mode == 0, :2].any() and a[mode == 1, 2].any()
