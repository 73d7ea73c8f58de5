"""The experiment around the simulated robot when the HIL nodes run as separate processes.

In one process (``hil.run``) the loop owns everything and tells each node what happens. As
separate processes the nodes only share the bus, so the scene announces itself there, in the
``Scene`` frame (``hil/franka.dbc``): the robot process owns the world, so it owns the cubes,
the grasp trigger (shared-control spec §1.8: grasp point within 7 cm of a cube in x-y and below
10 cm; the XY-nearest cube is grasped and removed), the trial and round counters and the trial
metrics. A trial:

1. the arm is put at home, the robot node falls back to ``DISABLED`` (the driver must re-enable
   it, as after a homing motion on a real arm) and ``Scene(trial, RUNNING)`` goes out;
2. the driver resets its controller on the new trial and enables the robot; the operator picks
   its next target among the cubes present and starts pressing;
3. the trial ends at the grasp trigger or after ``max_trial_s``: ``Scene(TRIAL_OVER, grasped)``;
   after the last trial of the last round, ``Scene(DONE)`` and every node exits.

Metrics are what an observer of the bus and the world can measure: time from the first
non-zero ``Buttons`` frame to the trigger, inputs (``Buttons`` frames with a button held, one per
0.1 s operator tick), grasp-point path length, the operator's instructed target (its heartbeat's
``state``) and the grasped cube.
"""

from __future__ import annotations

import can
import numpy as np

from hil import protocol as P
from hil.robot import RobotNode
from hil.trial import Trial, grasp_trigger


class Scene:
    """Cubes, trials and rounds around a :class:`~hil.robot.RobotNode` (module docstring).

    ``cubes``: ``(4, 3) [m]`` cube centres; ``home``: ``(7,) [rad]`` start pose of every trial.
    Call :meth:`begin` once, then :meth:`cycle` every control cycle until :attr:`done`.
    """

    def __init__(
        self,
        bus: can.BusABC,
        robot: RobotNode,
        cubes: np.ndarray,
        home: np.ndarray,
        rounds: int = 1,
        max_trial_s: float = 40.0,
    ) -> None:
        self.bus, self.robot, self.world = bus, robot, robot.world
        self.cubes = np.asarray(cubes, dtype=float)
        self.home = np.asarray(home, dtype=float)
        self.rounds, self.max_steps = rounds, int(max_trial_s * robot.cfg.rate_hz)
        self.rate_hz = robot.cfg.rate_hz
        self.trials: list[Trial] = []
        self.round, self.trial, self.done = 0, 0, False
        self.present: list[int] = []
        self._bodies: list[int] = []
        self._tx = 0
        self._last_grasped = P.NO_CUBE
        self.target: int | None = None
        robot.on_other = self._observe

    # -- bus --------------------------------------------------------------------------------------
    def _observe(self, msg: can.Message) -> None:
        fid, data = msg.arbitration_id, bytes(msg.data)
        try:
            if fid == P.BUTTONS:
                bits, _ = P.decode_byte(fid, data)
                if bits:
                    self._inputs += 1
                    if self._first is None:
                        self._first = self._k
            elif fid == P.HEARTBEAT["operator"]:
                _, state, _ = P.decode_heartbeat(fid, data)
                self.target = None if state == P.NO_CUBE else int(state)
        except P.ProtocolError:
            pass  # the robot node counts nothing it does not act on

    def announce(self, phase: int) -> None:
        bits = sum(1 << i for i in self.present)
        sc = P.Scene(self.trial & 0xFFFF, self.round, bits, self._last_grasped, phase)
        self.bus.send(
            can.Message(
                arbitration_id=P.SCENE,
                data=P.encode_scene(sc, self._tx),
                is_extended_id=False,
                is_fd=True,
            )
        )
        self._tx = (self._tx + 1) & 0xFF

    # -- trials -----------------------------------------------------------------------------------
    def begin(self) -> None:
        """Place the round's cubes (when the table is empty) and start a trial from home."""
        if not self.present:
            self._bodies = self.world.place_objects(self.cubes, scale=1.0)
            self.present = list(range(len(self.cubes)))
        self.world.reset_arm(self.home)
        self.robot.mode, self.robot.errors = P.DISABLED, 0
        self._k, self._first, self._inputs, self._path = 0, None, 0, 0.0
        self.target = None
        self._x = self.world.grasp_pose()[0]
        self._start = self._x.copy()
        self.announce(P.RUNNING)

    def cycle(self) -> None:
        """One control cycle: the robot node's, then the trigger, the metrics, the announcements."""
        if self.done:
            return
        self.robot.cycle()
        self._k += 1
        x = self.world.grasp_pose()[0]
        self._path += float(np.linalg.norm(x - self._x))
        self._x = x
        if self._k % max(1, round(self.rate_hz / 10)) == 0:
            self.announce(P.RUNNING)
        grasped = grasp_trigger(x, self.cubes, self.present)
        if grasped is None and self._k < self.max_steps:
            return
        self._end(grasped)

    def _end(self, grasped: int | None) -> None:
        target = self.target
        straight = (
            float(np.linalg.norm(np.array([*self.cubes[target, :2], 0.095]) - self._start))
            if target is not None
            else float("nan")
        )
        self.trials.append(
            Trial(
                round=self.round,
                goal=target,
                grasped=grasped,
                success=grasped is not None and grasped == target,
                time_s=(self._k - (self._first or 0)) / self.rate_hz,
                inputs=self._inputs,
                path_m=self._path,
                straight_m=straight,
                steps=self._k,
                robot_mode_end=P.MODE_NAMES[self.robot.mode],
                robot_errors=self.robot.errors,
            )
        )
        self._last_grasped = P.NO_CUBE if grasped is None else grasped
        if grasped is not None:
            self.world.remove_object(self._bodies[grasped])
            self.present.remove(grasped)
        self.announce(P.TRIAL_OVER)
        self.trial += 1
        if len(self.trials) % len(self.cubes) == 0:  # a round is 4 trials, as in hil.run
            self.round += 1
            for i in self.present:  # the next round re-places every cube
                self.world.remove_object(self._bodies[i])
            self.present = []
        if self.round >= self.rounds:
            self.finish()
            return
        self.begin()

    def finish(self) -> None:
        """End the session now (an unfinished trial is dropped): ``Scene(DONE)``."""
        self.done = True
        for _ in range(3):  # frames can be lost: say it more than once
            self.announce(P.DONE)
