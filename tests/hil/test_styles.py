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
    )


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
