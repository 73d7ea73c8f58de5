"""The seams between hil's parts that the layers keep apart: the person's inputs and the bus's
frames for them, the session's arm and what stands in for it."""

import pytest

pytest.importorskip("pybullet")

from hil.bus import protocol as P  # noqa: E402
from hil.nodes.robot import RobotNode  # noqa: E402
from hil.nodes.session import Arm, Table  # noqa: E402
from hil.person.operator import INPUTS  # noqa: E402
from hil.run.kinematic import KinematicArm  # noqa: E402


def test_the_bus_has_a_frame_for_each_input_a_person_can_hold():
    assert tuple(P.USER_INPUT) == INPUTS


def test_the_robot_node_and_the_kinematic_arm_are_arms_on_tables():
    from hil.bus.transport import make_bus
    from hil.world.panda import PandaWorld, WorldConfig

    (bus,), _ = make_bus("virtual", None, 1)
    world = PandaWorld(WorldConfig(physics_dt=0.001, steps_per_tick=4))
    try:
        robot = RobotNode(bus, world)
        assert isinstance(robot, Arm) and isinstance(robot.world, Table)
        assert robot.rate_hz == robot.cfg.rate_hz
    finally:
        world.close()
        bus.shutdown()
    arm = KinematicArm(100.0)
    assert isinstance(arm, Arm) and isinstance(arm.world, Table) and arm.rate_hz == 100.0


def test_something_missing_a_part_of_the_arm_is_not_one():
    class Half:
        world = None
        mode = errors_seen = 0
        on_other = None
        rate_hz = cycles = 1

        def home(self, q): ...

        def cycle(self): ...

    assert not isinstance(Half(), Arm)  # no open_books
