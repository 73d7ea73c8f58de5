"""The experiment around the simulated robot: cubes, trials, rounds and their books.

One :class:`TrialSession` owns what happens on the table, in every runner (each drives it
through the trial loop, :class:`hil.run.loop.TrialLoop`): the lockstep run (``hil.run``, one
process, the loop tells every node what happens), the kinematic runner (no physics, no bus) and
the robot process (``python -m hil.robot``, which announces it in ``Scene`` frames); the arm it
runs on is an :class:`Arm`. A round places every cube
(``cubes``, ``(n, 3) [m]``) and runs one trial per cube, or fewer when the table is empty
earlier (a wrong grasp may take a cube a later trial was meant for). A trial:

1. :meth:`TrialSession.begin`: the round's cubes are placed (when the table is empty) and the
   arm is homed (:meth:`hil.nodes.robot.RobotNode.home`: the node falls back to ``DISABLED``, the
   driver resets and enables it);
2. :meth:`TrialSession.start`: the trial's books open at the arm's grasp point (a one-process
   runner first gives the arm the cycle in which it takes the enable; the robot process at
   once);
3. :meth:`TrialSession.cycle` every control cycle: the robot node's cycle, the grasp-point path,
   the grasp trigger (:func:`hil.nodes.trial.grasp_trigger`: within 7 cm of a cube in x-y and below
   10 cm, the XY-nearest cube is grasped) and the time limit;
4. :meth:`TrialSession.end` books the :class:`~hil.nodes.trial.Trial` (its ``robot_errors``: every
   error flag the robot raised since the books opened,
   :attr:`hil.nodes.robot.RobotNode.errors_seen`, so an e-stop or a fault cleared by a later reset
   stays in the record), takes the grasped cube off the table and moves on to the next trial,
   round, or the end of the session.

The books are what an observer of the bus and the world can measure: the time from the first
non-zero input frame the robot receives to the trigger, inputs (``Buttons`` frames with a
button held or non-zero ``Twist`` frames, one per 0.1 s operator tick), the grasp-point path
length, the grasped cube. What
the operator was told (its goal, an intent switch, its recorded path) comes from the operator
as an :class:`Instruction`: directly in the lockstep run, from its heartbeat as processes.

:class:`GoalOrder` is how the operator picks each trial's goal: a seeded random order of the
cubes per round, the next one of it still on the table.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import can
import numpy as np

from hil.bus import protocol as P
from hil.nodes.trial import Contacts, Trial, grasp_trigger
from rtctl.obstacles import Box


@runtime_checkable
class Table(Protocol):
    """What the session needs of the world: cubes placed and taken off, the grasp point."""

    def place_objects(self, cubes: np.ndarray, scale: float = 1.0) -> list[int]:
        """Put cubes ``(n, 3) [m]`` on the table; returns their body ids."""
        ...

    def remove_object(self, body: int) -> None:
        """Take body ``body`` off the table."""
        ...

    def grasp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The grasp point ``(3,) [m]`` and its quaternion ``(4,)`` (x, y, z, w), base frame."""
        ...

    def place_obstacles(self, boxes: Sequence[Box]) -> list[int]:
        """Put static boxes on the table (the scene's obstacles); returns their body ids."""
        ...

    def obstacle_contact(self) -> float | None:
        """The arm's deepest contact with an obstacle now [m] (0: touching), ``None``: none."""
        ...


@runtime_checkable
class Arm(Protocol):
    """What the session needs of the arm it runs trials on: the robot node
    (:class:`hil.nodes.robot.RobotNode`, in its :class:`~hil.world.panda.PandaWorld`) or the
    kinematic stand-in (:class:`hil.run.kinematic.KinematicArm`, its own table).

    ``world``: its table; ``rate_hz``: its control rate [Hz]; ``mode``: its
    :data:`hil.bus.protocol.MODE_NAMES` mode; ``errors_seen``: every error flag raised since
    :meth:`open_books`; ``on_other``: called with the bus frames not for the arm (the session
    sets it to watch the operator's presses)."""

    world: Table
    mode: int
    errors_seen: int
    on_other: Callable[[can.Message], None] | None

    @property
    def rate_hz(self) -> float:
        """Control rate [Hz]."""
        ...

    @property
    def cycles(self) -> int:
        """Control cycles run."""
        ...

    def home(self, q: np.ndarray) -> None:
        """Put the arm at ``q (7,) [rad]``, at rest."""
        ...

    def open_books(self) -> None:
        """A trial's books open: :attr:`errors_seen` restarts from the flags latched now."""
        ...

    def cycle(self) -> None:
        """One control cycle."""
        ...


@dataclass(frozen=True)
class Instruction:
    """What the operator was told in a trial: the ``goal`` cube, the ``target`` it ended up
    aiming at (another cube after an intent switch), ``switch_goal`` (the new goal, or ``None``:
    no switch), ``switch_tick`` (index of the first 0.1 s tick aimed at it) and, when recorded,
    its ``path`` (grasp point [m] per tick) and ``buttons`` (direction per tick)."""

    goal: int | None
    target: int | None
    switch_goal: int | None = None
    switch_tick: int | None = None
    path: list[list[float]] | None = None
    buttons: list[list[float]] | None = None


class GoalOrder:
    """The order in which the operator is asked for the cubes: a random permutation of the
    ``n`` cubes per round, drawn from ``rng`` when the round starts; each trial's goal is the
    first cube of the order still on the table (any cube present when none of it is left)."""

    def __init__(self, n: int, rng: np.random.Generator) -> None:
        self.n, self.rng = n, rng
        self.order: list[int] = []
        self.round: int | None = None

    def next(self, round_: int, present: list[int]) -> int | None:
        """The goal of the next trial of round ``round_`` with ``present`` cubes on the table
        (``None``: the table is empty)."""
        if round_ != self.round:
            self.round = round_
            self.order = [int(i) for i in self.rng.permutation(self.n)]
        pending = [i for i in self.order if i in present] or list(present)
        if not pending:
            return None
        goal = pending[0]
        if goal in self.order:
            self.order.remove(goal)
        return goal


class TrialSession:
    """Cubes, trials and rounds around an :class:`Arm` (module docstring).

    ``cubes``: ``(n, 3) [m]`` cube centres; ``home``: ``(7,) [rad]`` start pose of every trial;
    ``rounds`` rounds of at most ``n`` trials; a trial ends unfinished after ``max_trial_s``;
    ``obstacles``: the boxes on the table (placed once, for the whole session; each trial books
    the arm's contacts with them, :class:`~hil.nodes.trial.Contacts`). The session watches the
    robot's bus (``robot.on_other``) for the operator's buttons and heartbeat.
    """

    def __init__(
        self,
        robot: Arm,
        cubes: np.ndarray,
        home: np.ndarray,
        rounds: int = 1,
        max_trial_s: float = 40.0,
        obstacles: Sequence[Box] = (),
    ) -> None:
        self.robot, self.world = robot, robot.world
        self.obstacles = tuple(obstacles)
        if self.obstacles:
            self.world.place_obstacles(self.obstacles)
        self.contacts: Contacts | None = None  # the current trial's, on a table with obstacles
        self._touching = False
        self.cubes = np.asarray(cubes, dtype=float)
        self.home = np.asarray(home, dtype=float)
        self.rounds = rounds
        self.rate_hz = robot.rate_hz
        self.max_steps = int(max_trial_s * self.rate_hz)
        self.trials: list[Trial] = []
        self.round, self.trial, self.in_round = 0, 0, 0
        self.done, self.running = False, False
        self.present: list[int] = []  # cubes on the table, ascending
        self.last_grasped: int | None = None
        self.target: int | None = None  # the operator's target, as its heartbeat says
        self._bodies: list[int] = []
        # the current trial's books (start() opens them)
        self.k = 0  # control cycles into the trial
        self.x = np.zeros(3)  # grasp point now [m]
        self.grasped: int | None = None
        self._start = np.zeros(3)
        self._first: int | None = None
        self._inputs = 0
        self._path = 0.0
        # the operator's input counters (hil.bus.protocol.RollingCounter, by frame ID): a spoofed
        # input frame that does not advance them counts no press
        every = P.every(P.BUTTONS, self.rate_hz)
        self._inputs_rx = {fid: P.RollingCounter(every) for fid in (P.BUTTONS, P.TWIST)}
        self._heartbeat_rx = P.RollingCounter(P.every(P.HEARTBEAT["operator"], self.rate_hz))
        #: the operator's frames not taken, by reason (``extended_id``, the protocol's,
        #: ``input_repeated``/``input_counter``, ``heartbeat_repeated``/``heartbeat_counter``,
        #: ``heartbeat_target``: a cube the session does not have)
        self.refused: dict[str, int] = {}
        robot.on_other = self.observe

    # -- the bus ----------------------------------------------------------------------------------
    def observe(self, msg: can.Message) -> None:
        """Count the operator's presses and read its target off its heartbeat. Not taken
        (counted in :attr:`refused`): an extended ID, a bad length or CRC, a counter that does
        not advance as the operator's (:class:`hil.bus.protocol.RollingCounter`), a heartbeat
        naming a cube the session does not have. (A plain frame that behaves exactly as the
        operator's is taken: in the authenticated mode the operator's heartbeat is protected.)"""
        if msg.is_extended_id:
            self._refuse("extended_id")
            return
        fid, data = msg.arbitration_id, bytes(msg.data)
        try:
            if fid in (P.BUTTONS, P.TWIST):
                if fid == P.BUTTONS:
                    bits, counter = P.decode_byte(fid, data)
                    pressed = bool(bits)
                else:
                    v, counter = P.decode_twist(data)
                    pressed = bool(v.any())
                why = self._inputs_rx[fid].check(counter, self.robot.cycles)
                if why is not None:
                    self._refuse(f"input_{why}")
                    return
                if pressed and self.running:
                    self._inputs += 1
                    if self._first is None:
                        self._first = self.k
            elif fid == P.HEARTBEAT["operator"]:
                _, state, counter = P.decode_heartbeat(fid, data)
                if state != P.NO_CUBE and state >= len(self.cubes):
                    self._refuse("heartbeat_target")
                    return
                why = self._heartbeat_rx.check(counter, self.robot.cycles)
                if why is not None:
                    self._refuse(f"heartbeat_{why}")
                    return
                self.target = None if state == P.NO_CUBE else int(state)
        except P.ProtocolError as e:
            self._refuse(e.reason.value)  # the robot node acts on none of these

    def _refuse(self, why: str) -> None:
        self.refused[why] = self.refused.get(why, 0) + 1

    def frame(self, phase: int) -> P.SceneFrame:
        """The ``Scene`` frame that announces the session now in ``phase``."""
        bits = sum(1 << i for i in self.present)
        grasped = P.NO_CUBE if self.last_grasped is None else self.last_grasped
        return P.SceneFrame(self.trial & 0xFFFF, self.round & 0xFF, bits, grasped, phase)

    # -- trials -----------------------------------------------------------------------------------
    def begin(self) -> None:
        """Place the round's cubes (when the table is empty) and home the arm."""
        if not self.present:
            self._bodies = self.world.place_objects(self.cubes, scale=1.0)
            self.present = list(range(len(self.cubes)))
            self.in_round = 0
        self.robot.home(self.home)
        self.target = None

    def start(self) -> None:
        """Open the trial's books at the arm's grasp point now."""
        self.k, self._first, self._inputs, self._path = 0, None, 0, 0.0
        self.x = self.world.grasp_pose()[0]
        self._start = self.x.copy()
        self.running = True
        self.robot.open_books()
        self.contacts = Contacts() if self.obstacles else None
        self._touching = False

    def cycle(self) -> bool:
        """One control cycle: the robot node's, then the path, the trigger and the time limit;
        returns whether the trial goes on (else :attr:`grasped` says what ended it)."""
        self.robot.cycle()
        self.k += 1
        x = self.world.grasp_pose()[0]
        self._path += float(np.linalg.norm(x - self.x))
        self.x = x
        if self.contacts is not None:
            self._book_contact(self.contacts, self.world.obstacle_contact())
        self.grasped = grasp_trigger(x, self.cubes, self.present)
        if self.grasped is not None or self.k >= self.max_steps:
            self.running = False
        return self.running

    def _book_contact(self, books: Contacts, depth: float | None) -> None:
        """Add this cycle's contact (its depth [m], ``None``: none) to the trial's books."""
        touching = depth is not None
        if touching:
            books.cycles += 1
            books.max_penetration_m = max(books.max_penetration_m, float(depth))  # type: ignore[arg-type]
            if not self._touching:
                books.episodes += 1
                if books.first_s is None:
                    books.first_s = self.k / self.rate_hz
        self._touching = touching

    def end(self, told: Instruction | None = None) -> Trial:
        """Book the trial that just ended, told ``told`` (default: the target the operator's
        heartbeat announced); clear the grasped cube; move on (:attr:`done` after the last)."""
        if told is None:
            told = Instruction(goal=self.target, target=self.target)
        grasped, target = self.grasped, told.target
        if target is not None and not 0 <= target < len(self.cubes):
            target = None  # never a cube the session lacks (observe() refuses them)
        straight = (
            float(np.linalg.norm(np.array([*self.cubes[target, :2], 0.095]) - self._start))
            if target is not None
            else float("nan")
        )
        trial = Trial(
            round=self.round,
            goal=told.goal,
            grasped=grasped,
            success=grasped is not None and grasped == target,
            time_s=(self.k - (self._first or 0)) / self.rate_hz,
            inputs=self._inputs,
            path_m=self._path,
            straight_m=straight,
            steps=self.k,
            robot_mode_end=P.MODE_NAMES[self.robot.mode],
            robot_errors=self.robot.errors_seen,
            switch_goal=told.switch_goal,
            switch_tick=told.switch_tick,
            path=told.path,
            buttons=told.buttons,
            contacts=self.contacts,
        )
        self.trials.append(trial)
        self.last_grasped = grasped
        if grasped is not None:
            self.world.remove_object(self._bodies[grasped])
            self.present.remove(grasped)
        self.trial += 1
        self.in_round += 1
        if self.in_round == len(self.cubes) or not self.present:
            self.round += 1
            self.present = []  # the next round places every cube afresh
        self.done = self.round >= self.rounds
        return trial

    def finish(self) -> None:
        """End the session now; an unfinished trial is dropped."""
        self.done, self.running = True, False
