"""RunConfig refuses what it cannot run, naming the field; RunReport has one shape."""

import dataclasses

import pytest

from hil.nodes.trial import Trial
from hil.run.config import RunConfig
from hil.run.report import RunReport
from rtctl.config import PAPER_CUBES
from rtctl.errors import ConfigError
from rtctl.intent import MaxEntConfig


@pytest.mark.parametrize(
    "field, value, expected",
    [
        ("mode", "auto", "one of rt, maxent, teleop"),
        ("model", None, "onnx model for mode 'rt'"),
        ("rounds", 0, "at least 1"),
        ("rounds", 1.5, "an integer"),
        ("seed", -1, ">= 0"),
        ("rate_hz", 0.0, "> 0"),
        ("rate_hz", 255.0, "whole number"),
        ("max_trial_s", float("nan"), "> 0"),
        ("max_trial_s", 1e-4, "at least one control cycle"),
        ("max_wall_s", -3.0, "> 0"),
        ("interface", "serial", "one of socketcan, virtual, local"),
        ("rt_priority", 100, "1..99"),
        ("spin_us", -1.0, ">= 0"),
        ("realtime", "yes", "True or False"),
        ("catch_up", 1, "True or False"),
        ("robot_cpu", -1, "a CPU number >= 0"),
        ("robot_cpu", True, "a CPU number >= 0"),
        ("operator", {"policy": "greedy"}, "OperatorConfig"),
        ("faults", "drop=2", "probability"),
        ("cubes", ((0.5, 0.1),), "(x, y, z)"),
        ("cubes", (), "1 to 8"),
        ("belief", "perfect", "one of own, oracle, uniform"),
    ],
)
def test_a_bad_value_is_refused_naming_the_field_the_value_and_what_was_expected(
    field, value, expected
):
    with pytest.raises(ConfigError, match=f"RunConfig.{field}") as e:
        RunConfig(**{field: value})
    assert expected in str(e.value)


def test_controller_overrides_are_ControllerConfig_fields_and_not_the_runs_own():
    with pytest.raises(ConfigError, match="unknown: gama, vmax"):
        RunConfig(controller={"vmax": 0.1, "gama": 1.0})
    with pytest.raises(ConfigError, match=r"no goals, mode \(set RunConfig.cubes, RunConfig.mode"):
        RunConfig(controller={"mode": "rt", "goals": ()})


def test_the_controller_gets_the_scenes_cubes_as_goals_and_the_overrides():
    cubes = ((0.5, 0.1, 0.03), (0.45, -0.1, 0.03))
    frozen = {"maxent": MaxEntConfig(frozen_state=True)}
    cfg = RunConfig(mode="maxent", cubes=cubes, controller=frozen)
    c = cfg.controller_config()
    assert c.goals == cubes and c.mode == "maxent" and c.model is None and c.maxent.frozen_state
    assert RunConfig().controller_config().goals == PAPER_CUBES
    assert RunConfig(controller=None).controller == {}
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 3  # type: ignore[misc]


def test_the_operator_is_drawn_from_the_seed_and_switches_when_asked():
    import numpy as np

    from hil.person.operator import OperatorConfig

    cfg = RunConfig(seed=7)
    assert cfg.operator_config() == OperatorConfig.draw(np.random.default_rng([7, 1]))
    assert RunConfig(seed=7, switch=True).operator_config().switch_fraction == (0.2, 0.8)
    mine = OperatorConfig(policy="multi")
    assert RunConfig(operator=mine).operator_config() is mine


def test_the_report_keeps_the_json_shape_the_readers_use():
    trial = Trial(0, 1, 1, True, 2.0, 12, 0.4, 0.3, 500, "ENABLED", 0)
    robot = {"mode": "ENABLED", "accepted": 9, "rejected": 1, "rejected_by_reason": {}}
    robot |= {"late_commands": 0, "frames_sent": 20}
    driver = {"driver": {"tx_command": 10, "rx_state": 10, "rx_buttons": 2}}
    driver |= {"driver_log_steps": 10, "step_latency_us": {"p50": 1.0, "p99": 2.0, "max": 3.0}}
    rep = RunReport.build(RunConfig(mode="teleop"), "ch", [trial], robot, driver, 2, cycles=10)
    d = rep.to_dict()
    assert list(d) == [
        "mode", "model", "seed", "rate_hz", "interface", "channel", "trials", "summary",
        "robot", "driver", "driver_log_steps", "cycles", "faults", "logged_frames", "frames",
        "realtime", "step_latency_us", "processes", "nodes", "auth", "human",
    ]  # fmt: skip
    own = dataclasses.asdict(trial)
    assert own.pop("contacts") is None  # an open table's record has no contacts: as before
    assert d["model"] is None and d["trials"] == [own]
    assert d["summary"]["success"] == 1 and d["frames"]["robot_received"] == 10
    assert d["frames"]["driver_received"] == 12 and d["frames"]["operator_sent"] == 2
    assert "frames_sent" not in d["robot"]


def test_a_bound_needs_a_belief_to_replace():
    with pytest.raises(ConfigError, match="RunConfig.belief='oracle'; expected 'own' in mode"):
        RunConfig(mode="teleop", belief="oracle")
    assert RunConfig(mode="maxent", belief="uniform").belief == "uniform"
