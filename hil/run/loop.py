"""The trial loop: one spelling of a trial for every runner.

A trial is the same in the lockstep run (:mod:`hil.run.lockstep`), the kinematic runner
(:mod:`hil.run.kinematic`) and the robot's process (:mod:`hil.robot`)::

    session.begin()              the round's cubes placed, the arm homed
      trial_begins               e.g. the driver resets the controller on the cubes present
    arm.cycle()                  the cycle in which the arm takes the reset and the enable
                                 (``enable_cycle``; a robot process takes them off the bus)
    session.start()              the books open at the grasp point
      trial_starts               e.g. the operator picks its goal; the robot announces the trial
    every control cycle:
      before_cycle               pacing, the operator's tick, the controller's step
      session.cycle()            the arm's cycle, the path, the grasp trigger, the time limit
      after_cycle                the bus log, a trace, a live view, limits on the session
    (the trigger or the time limit ended it)
      trial_over                 the last cycle ran; the trial is not yet booked
    session.end(told())          booked
      trial_booked               e.g. the robot announces TRIAL_OVER

What differs between runners is only which :class:`Listener` objects are attached, in which
order (the order they are called in). A ``before_cycle`` or ``after_cycle`` that returns
``True`` stops the session at once: the trial in progress is dropped (it is not booked) and
:meth:`TrialLoop.run` returns ``False``; the listener itself says, by calling
:meth:`~hil.nodes.session.TrialSession.finish` or not, whether the session counts as done.

The loop holds no clock and draws nothing: a runner is deterministic when its listeners are.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hil.nodes.operator import OperatorNode
from hil.nodes.session import Instruction, TrialSession
from hil.nodes.trial import Trial

__all__ = ["HOOKS", "Listener", "OperatorPart", "TrialLoop"]

#: The points of a trial at which the loop calls its listeners, in the order they come.
HOOKS = (
    "trial_begins",
    "trial_starts",
    "before_cycle",
    "after_cycle",
    "trial_over",
    "trial_booked",
)


class Listener:
    """A part of a run the trial loop calls (module docstring). Override the hooks you need;
    the loop calls only those a listener overrides."""

    def trial_begins(self, s: TrialSession) -> None:
        """The cubes are placed and the arm homed (:meth:`TrialSession.begin`)."""

    def trial_starts(self, s: TrialSession) -> None:
        """The trial's books opened (:meth:`TrialSession.start`)."""

    def before_cycle(self, s: TrialSession) -> bool | None:
        """Before the arm's cycle ``s.k``; ``True``: stop the session now."""

    def after_cycle(self, s: TrialSession) -> bool | None:
        """After the arm's cycle (``s.k`` counts it); ``True``: stop the session now."""

    def trial_over(self, s: TrialSession) -> None:
        """The trial's last cycle ran (:attr:`TrialSession.grasped` says what ended it)."""

    def trial_booked(self, s: TrialSession, trial: Trial) -> None:
        """``trial`` was booked (:meth:`TrialSession.end`)."""


def _overrides(listener: Listener, hook: str) -> bool:
    return getattr(type(listener), hook) is not getattr(Listener, hook)


class TrialLoop:
    """Run a :class:`~hil.nodes.session.TrialSession`'s trials with ``listeners`` attached
    (module docstring).

    ``enable_cycle``: run one cycle of the arm between the trial's begin and start (one process
    holds the driver and the arm: the arm takes the driver's reset and enable in it).
    ``told``: what the operator was told in the trial just ended
    (:class:`~hil.nodes.session.Instruction`); default: what its heartbeat announced.
    """

    def __init__(
        self,
        session: TrialSession,
        listeners: Sequence[Listener],
        *,
        enable_cycle: bool = True,
        told: Callable[[], Instruction] | None = None,
    ) -> None:
        self.session = session
        self.listeners = tuple(listeners)
        self.enable_cycle = enable_cycle
        self.told = told
        hooks = {h: [getattr(x, h) for x in self.listeners if _overrides(x, h)] for h in HOOKS}
        self._begins, self._starts = hooks["trial_begins"], hooks["trial_starts"]
        self._before, self._after = hooks["before_cycle"], hooks["after_cycle"]
        self._over, self._booked = hooks["trial_over"], hooks["trial_booked"]

    def trial(self) -> Trial | None:
        """One trial (module docstring); ``None``: a listener stopped the session."""
        s = self.session
        s.begin()
        for f in self._begins:
            f(s)
        if self.enable_cycle:
            s.robot.cycle()
        s.start()
        for f in self._starts:
            f(s)
        before, after = self._before, self._after
        going = True
        while going:
            for g in before:
                if g(s):
                    return None
            going = s.cycle()
            for g in after:
                if g(s):
                    return None
        for f in self._over:
            f(s)
        trial = s.end(None if self.told is None else self.told())
        for h in self._booked:
            h(s, trial)
        return trial

    def run(self) -> bool:
        """Trials until the session is done; ``False``: a listener stopped it first."""
        while not self.session.done:
            if self.trial() is None:
                return False
        return True


class OperatorPart(Listener):
    """The simulated operator's node in a one-process run: it is told of each trial as it
    starts and ticks every ``node.every`` cycles at the grasp point; :attr:`user` is what it
    holds (the direction ``(3,)`` in {-1, 0, 1}, or the twist ``(3,) [m/s]``)."""

    def __init__(self, node: OperatorNode) -> None:
        self.node = node
        self.user = np.zeros(3)

    def trial_starts(self, s: TrialSession) -> None:
        o = self.node
        o.begin_trial(s.round, list(s.present), s.x)
        self.user = np.zeros(3, dtype=float if o.twist else np.int64)

    def before_cycle(self, s: TrialSession) -> None:
        if s.k % self.node.every == 0:
            self.user = self.node.tick(s.x)
