"""The lockstep run's listeners on the trial loop (:class:`hil.run.loop.Listener`), one concern
each: the driver's step, the fault clock, the bus time and its log, a progress bar, the round
figure's trace, the wall-clock limit, the live view, a person's halt and recording, pacing.

Each reads the rig (:class:`hil.run.lockstep.Rig`: the nodes, the world, the bus log) and is
attached by :func:`hil.run.lockstep.trial_loop` only when the run asks for it, so the loop's body
has no ``if`` for any of them. Their order on the loop is the order a lockstep cycle has always
had: pace, operator, (a person's halt and sample), fault clock, driver | robot | bus time,
progress, log, trace, wall limit, view, (a person's rest).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hil.human.runner import at_rest, outcome, sample
from hil.nodes.session import TrialSession
from hil.nodes.trial import Trial
from hil.run.loop import Listener
from hil.run.pacing import Pacer, gc_checkpoint

#: The cycles between a progress bar's redraws and between looks at the wall clock.
EVERY = 250


class Pace(Listener):
    """Wait for each cycle's deadline (``--realtime``, :class:`hil.run.pacing.Pacer`); with
    ``freeze_gc`` collect and freeze the garbage once per trial, before its first cycle."""

    def __init__(self, pacer: Pacer, freeze_gc: bool) -> None:
        self.pacer, self.freeze_gc = pacer, freeze_gc

    def trial_starts(self, s: TrialSession) -> None:
        if self.freeze_gc:
            gc_checkpoint()

    def before_cycle(self, s: TrialSession) -> None:
        self.pacer.wait()


class DriverStep(Listener):
    """The driver node in the lockstep: reset on the cubes present at a trial's begin (it
    resets and enables the robot), one :meth:`~hil.nodes.driver.DriverNode.cycle` a cycle
    (:attr:`rec`: its step's record)."""

    def __init__(self, rig: Any) -> None:
        self.rig = rig
        self.rec: Any = None

    def trial_begins(self, s: TrialSession) -> None:
        self.rig.driver.begin_trial(s.home, [self.rig.cfg.cubes[i] for i in s.present])

    def before_cycle(self, s: TrialSession) -> None:
        self.rec = self.rig.driver.cycle()


class FaultClock(Listener):
    """The fault injector's clock (``--faults``): bus time before each driver cycle."""

    def __init__(self, rig: Any) -> None:
        self.rig = rig

    def before_cycle(self, s: TrialSession) -> None:
        self.rig.fbus.advance(self.rig.cycles / self.rig.cfg.rate_hz)


class BusTime(Listener):
    """The lockstep's bus time (:attr:`~hil.run.lockstep.Rig.cycles`, the clock of the
    authenticated mode's freshness) after each cycle."""

    def __init__(self, rig: Any) -> None:
        self.rig = rig

    def after_cycle(self, s: TrialSession) -> None:
        self.rig.cycles += 1


class BusLog(Listener):
    """The frames on the bus written to ``--log`` after each cycle, stamped with bus time."""

    def __init__(self, rig: Any) -> None:
        self.rig = rig

    def after_cycle(self, s: TrialSession) -> None:
        self.rig.drain_log()


class ProgressBar(Listener):
    """A progress bar over trials, redrawn every :data:`EVERY` cycles with the trial's bus
    time."""

    def __init__(self, bar: Any, rate_hz: float) -> None:
        self.bar, self.rate_hz = bar, rate_hz

    def after_cycle(self, s: TrialSession) -> None:
        if s.k % EVERY == 0:
            self.bar.update(0, extra=f"trial {len(s.trials) + 1}: {s.k / self.rate_hz:.0f} s")

    def trial_booked(self, s: TrialSession, trial: Trial) -> None:
        self.bar.update()


class Trace(Listener):
    """The first round's trace for the round figure (:func:`hil.run.figures.round_figure`):
    grasp point, blend weights, input, goal belief, robot mode and controller status per
    cycle; :attr:`traces` one per booked trial."""

    KEYS = ("x", "probs", "weights", "buttons", "robot_mode", "status")

    def __init__(self, rig: Any, driver: DriverStep) -> None:
        self.rig, self.driver = rig, driver
        self.traces: list[dict] = []
        self.cur: dict[str, list] | None = None

    def trial_begins(self, s: TrialSession) -> None:
        self.cur = {k: [] for k in self.KEYS} if s.round == 0 else None

    def after_cycle(self, s: TrialSession) -> None:
        tr = self.cur
        if tr is None:
            return
        rec = self.driver.rec
        tr["x"].append(s.x.copy())
        w = rec.weights
        tr["weights"].append((w.w_g, w.w_g_prime, w.w_tr, w.w_tr_prime))
        tr["buttons"].append(rec.user)
        probs = np.zeros(len(s.cubes))
        if rec.goal_probs is not None:
            probs[s.present] = rec.goal_probs[: len(s.present)]
        tr["probs"].append(probs)
        tr["robot_mode"].append(self.rig.robot.mode)
        tr["status"].append(rec.status)

    def trial_booked(self, s: TrialSession, trial: Trial) -> None:
        if self.cur is not None:
            goal = self.rig.operator.goal
            self.traces.append({"goal": goal, **{k: np.array(v) for k, v in self.cur.items()}})


class WallLimit(Listener):
    """``--max-wall-s``: the session ends, its trial in progress dropped, once the run has
    taken this long (looked at every :data:`EVERY` cycles)."""

    def __init__(self, limit_s: float, t0: float) -> None:
        self.limit_s, self.t0 = limit_s, t0

    def after_cycle(self, s: TrialSession) -> bool:
        if s.k % EVERY == 0 and time.monotonic() - self.t0 > self.limit_s:
            s.finish()
            return True
        return False


class View(Listener):
    """The live view (``--view``, :class:`hil.view.LiveView`), offered the rig every cycle."""

    def __init__(self, rig: Any, view: Any) -> None:
        self.rig, self.view = rig, view

    def after_cycle(self, s: TrialSession) -> None:
        self.view.offer(self.rig)


class Person(Listener):
    """A person at the controls (``--operator human``): the cycle the node halted at (``q``, a
    lost device; seen at a tick), from which its input is zero; the recording's trial in
    progress dropped. Attach it right after the operator's part (it reads the tick the operator
    just took), and :class:`PersonRest` last."""

    def __init__(self, rig: Any) -> None:
        self.rig = rig
        self.halted_at: int | None = None

    def before_cycle(self, s: TrialSession) -> None:
        o = self.rig.operator
        if self.halted_at is None and s.k % o.every == 0 and o.halt is not None:
            self.halted_at = s.k  # the input is zero from now on: bring the arm to rest
            if self.rig.recorder is not None:
                self.rig.recorder.drop_trial()


class PersonRest(Listener):
    """After a person's halt (:class:`Person`) the session ends once the arm is at rest or a
    second has passed (or the trial ended), the trial in progress dropped; each booked trial is
    told to the person."""

    def __init__(self, person: Person) -> None:
        self.person, self.rig = person, person.rig

    def after_cycle(self, s: TrialSession) -> bool:
        h = self.person.halted_at
        if h is None:
            return False
        if not s.running or at_rest(self.rig) or s.k - h >= self.rig.cfg.rate_hz:
            s.finish()
            return True
        return False

    def trial_booked(self, s: TrialSession, trial: Trial) -> None:
        self.rig.operator.say(outcome(trial))


class Recording(Listener):
    """``--record``: the person's session sampled every cycle (the state before the cycle's
    step, the input held) until a halt, each trial written when it ends."""

    def __init__(self, rig: Any, person: Person) -> None:
        self.rig, self.person = rig, person

    def trial_starts(self, s: TrialSession) -> None:
        self.rig.recorder.begin_trial(s.round, list(s.present), self.rig.operator.goal)

    def before_cycle(self, s: TrialSession) -> None:
        if self.person.halted_at is None:
            sample(self.rig)

    def trial_over(self, s: TrialSession) -> None:
        sample(self.rig)
        self.rig.recorder.end_trial(s.grasped)
