"""The trial session (hil.nodes.session): the goal order, rounds, the books, on a stand-in robot."""

import numpy as np
import pytest

from hil.bus import protocol as P
from hil.nodes.session import GoalOrder, Instruction, TrialSession

CUBES = np.array([[0.5, 0.1, 0.03], [0.5, -0.1, 0.03], [0.4, 0.1, 0.03], [0.4, -0.1, 0.03]])


class World:
    """What a session needs of ``hil.world.panda.PandaWorld``: the grasp point follows ``path``."""

    def __init__(self, path):
        self.path, self.i, self.bodies = path, 0, []

    def place_objects(self, centres, scale=1.0):
        self.bodies = [100 + i for i in range(len(centres))]
        return list(self.bodies)

    def remove_object(self, body):
        self.bodies.remove(body)

    def grasp_pose(self):
        return np.array(self.path(self.i)), None


class Robot:
    """A stand-in :class:`hil.nodes.robot.RobotNode`: each cycle moves the world one step on."""

    rate_hz = 10.0

    def __init__(self, world):
        self.world, self.mode, self.errors, self.homed = world, P.ENABLED, 5, 0
        self.errors_seen = self.errors
        self.on_other = None

    @property
    def cycles(self):
        return self.world.i

    def open_books(self):
        self.errors_seen = self.errors

    def home(self, q):
        self.mode, self.errors, self.homed = P.DISABLED, 0, self.homed + 1

    def cycle(self):
        self.world.i += 1


def above(i):
    """A path straight down onto cube ``i`` that triggers the grasp at its 3rd step."""
    zs = (0.3, 0.2, 0.15, 0.05)
    return lambda k: [*CUBES[i, :2], zs[min(k, 3)]]


def test_the_goal_is_the_next_of_the_rounds_order_still_on_the_table():
    order = GoalOrder(4, np.random.default_rng(0))
    first = order.next(0, [0, 1, 2, 3])
    perm = [int(i) for i in np.random.default_rng(0).permutation(4)]
    assert first == perm[0] and order.order == perm[1:]
    # the next cube of the order was taken by a wrong grasp: the one after it
    assert order.next(0, [c for c in range(4) if c not in (perm[0], perm[1])]) == perm[2]
    assert order.next(0, [perm[1]]) == perm[1]  # none of the order left: any cube present
    assert order.next(0, []) is None
    again = order.next(1, [0, 1, 2, 3])  # a new round draws a new order
    assert again in range(4) and len(order.order) == 3


def test_a_continuous_operators_twist_frames_count_as_inputs_from_the_first_non_zero_one():
    s = TrialSession(Robot(World(above(2))), CUBES, np.zeros(7), rounds=1, max_trial_s=2.0)
    s.begin()
    s.start()
    s.observe(P.frame(P.TWIST, P.encode_twist(np.zeros(3), 0)))  # a still stick: not an input
    while s.cycle():  # the operator's counter advances with every frame
        s.observe(P.frame(P.TWIST, P.encode_twist(np.array([0.0, 0.05, -0.02]), s.k)))
    t = s.end(Instruction(goal=2, target=2))
    assert t.inputs == 2 and t.time_s == pytest.approx((3 - 1) / 10)


def test_a_trial_is_booked_and_its_cube_leaves_the_table():
    world = World(above(2))
    robot = Robot(world)
    s = TrialSession(robot, CUBES, np.zeros(7), rounds=1, max_trial_s=2.0)
    s.begin()
    assert s.present == [0, 1, 2, 3] and robot.mode == P.DISABLED and robot.homed == 1
    s.start()
    s.observe(P.frame(P.BUTTONS, P.encode_byte(P.BUTTONS, 0, 0)))  # none held: not an input
    while s.cycle():
        s.observe(P.frame(P.BUTTONS, P.encode_byte(P.BUTTONS, 0b10, s.k)))
        s.observe(P.frame(P.BUTTONS, P.encode_byte(P.BUTTONS, 0b10, s.k)))  # a repeat: no input
    t = s.end(Instruction(goal=2, target=2))
    assert (t.grasped, t.success, t.steps, t.inputs) == (2, True, 3, 2)
    assert t.time_s == pytest.approx((3 - 1) / 10) and t.path_m == pytest.approx(0.25)
    assert s.present == [0, 1, 3] and world.bodies == [100, 101, 103]
    assert s.frame(P.TRIAL_OVER) == P.SceneFrame(1, 0, 0b1011, 2, P.TRIAL_OVER)


def test_a_round_ends_after_one_trial_per_cube_or_an_empty_table():
    world = World(above(0))
    s = TrialSession(Robot(world), CUBES[:2], np.zeros(7), rounds=2, max_trial_s=0.5)
    for _ in range(2):  # round 0: the arm never reaches cube 1, so both trials time out...
        s.begin()
        s.start()
        world.path = lambda k: [0.0, 0.0, 0.5]
        while s.cycle():
            pass
        s.end()
    assert [t.steps for t in s.trials] == [5, 5] and s.round == 1 and not s.done
    assert s.trials[0].goal is None and np.isnan(s.trials[0].straight_m)  # no heartbeat heard
    s.begin()  # round 1: every cube placed again
    assert s.present == [0, 1]
    s.start()
    world.path = above(0)
    world.i = 0
    while s.cycle():
        pass
    s.end(Instruction(goal=1, target=1))  # told cube 1, grasped cube 0: a miss
    assert not s.trials[-1].success and s.present == [1] and not s.done
    s.begin()
    s.start()
    world.path, world.i = above(1), 0
    while s.cycle():
        pass
    s.end(Instruction(goal=1, target=1))
    assert s.done and s.round == 2 and len(s.trials) == 4


def test_the_operators_heartbeat_names_the_target():
    s = TrialSession(Robot(World(above(3))), CUBES, np.zeros(7))
    s.begin()
    s.start()
    s.observe(P.frame(P.HEARTBEAT["operator"], P.encode_heartbeat("operator", 3, 0)))
    while s.cycle():
        pass
    t = s.end()
    assert (t.goal, t.grasped, t.success) == (3, 3, True)
