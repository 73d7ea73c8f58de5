"""What a node acts on of the robot's ``Scene`` frames: one check for the driver and the operator.

A ``Scene`` frame tells a node process that a trial starts (``RUNNING`` with a new trial), ends
(``TRIAL_OVER``) or that the session is over (``DONE``), and which cubes are on the table. Both
the driver (it resets its controller on the cubes present) and the operator (it picks its goal
among them) index their own list of the scene's cubes with what the frame says, so a frame that
names a cube the node does not have, or that is not the robot's next frame, is refused and
counted, never acted on (:meth:`SceneFollower.check`'s reasons):

* ``scene_phase``: a phase that is none of ``RUNNING``, ``TRIAL_OVER``, ``DONE``;
* ``scene_cubes``: a cube present, or the cube grasped, beyond the node's ``n_cubes`` (a spoofed
  frame, or genuine nodes started with different ``--cubes``);
* ``scene_trial``: a ``RUNNING`` frame announcing a trial other than the current or the next;
* ``scene_repeated``, ``scene_counter``: its counter does not advance as the robot's
  (:class:`hil.bus.protocol.RollingCounter`).

The counter and the trial number guard against faults and careless spoofing; a sender that
behaves exactly as the robot is told apart only in the authenticated mode (``hil.bus.secoc``,
where ``Scene`` is protected).
"""

from __future__ import annotations

from hil.bus import protocol as P

#: How far past the cycles since the last Scene its counter may jump (one more than the driver's
#: state SLACK: the robot also sends a Scene at every trial's start and end).
SCENE_SLACK = 3
PHASES = (P.RUNNING, P.TRIAL_OVER, P.DONE)
#: How long the robot must stay silent after a ``Scene(DONE)`` before a node process ends its
#: session [s]: the robot's own DONE is the last thing it sends, so a ``JointState`` after it
#: refutes it (a spoofed DONE in plain mode; counted as ``scene_done_refuted``, the session goes
#: on).
DONE_QUIET_S = 0.2


class SceneFollower:
    """The receiving side of the robot's ``Scene`` frames for a node with ``n_cubes`` cubes, at
    control rate ``rate_hz`` [Hz] (its clock: the cycles or states counted by the node)."""

    def __init__(self, n_cubes: int, rate_hz: float) -> None:
        if not 1 <= n_cubes <= 8:
            raise ValueError(f"n_cubes={n_cubes}: a Scene frame names 1 to 8 cubes")
        self.n_cubes = n_cubes
        self._rx = P.RollingCounter(P.every(P.SCENE, rate_hz), SCENE_SLACK)
        self.trial: int | None = None  # the trial the last RUNNING frame taken announced

    def check(self, sc: P.SceneFrame, now: int) -> str | None:
        """``None`` when the node may act on ``sc`` at its cycle ``now`` (a new trial is then
        :attr:`trial`), else why not (module docstring). A refused frame changes nothing."""
        if sc.phase not in PHASES:
            return "scene_phase"
        if sc.present >> self.n_cubes or (sc.grasped != P.NO_CUBE and sc.grasped >= self.n_cubes):
            return "scene_cubes"
        new = self.is_new(sc)
        if new and self.trial is not None and sc.trial != (self.trial + 1) & 0xFFFF:
            return "scene_trial"
        why = self._rx.check(sc.counter, now)
        if why is not None:
            return f"scene_{why}"
        if new:
            self.trial = sc.trial
        return None

    def is_new(self, sc: P.SceneFrame) -> bool:
        """Whether ``sc`` announces a trial other than the one last taken."""
        return sc.phase == P.RUNNING and sc.trial != self.trial
