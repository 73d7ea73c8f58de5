"""The simulated operator on the bus: each trial's goal, an optional intent switch, one input
frame per 0.1 s tick and a heartbeat that says its target.

:class:`OperatorNode` puts a :class:`hil.person.operator.Operator` on a bus: it picks each trial's
goal (:class:`hil.nodes.session.GoalOrder`), optionally an intent switch, and sends one
``Buttons`` frame (``Twist`` with ``input="twist"``) per 0.1 s tick. As its own process
(``python -m hil.operator``) it follows the robot's ``Scene`` frames and sees the arm through the
``JointState`` frames (:mod:`hil.operator`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hil.bus import protocol as P
from hil.nodes.session import GoalOrder, Instruction
from hil.person.operator import Operator
from rtctl.features import steps_per_tick


class OperatorNode:
    """An :class:`Operator` on a bus, for a scene of ``cubes (n, 3) [m]``.

    Call :meth:`begin_trial` when a trial starts and :meth:`tick` every ``every`` control cycles
    (one operator tick, 0.1 s: :func:`rtctl.features.steps_per_tick`); each tick sends one
    ``Buttons`` frame (``Twist`` with ``input="twist"``). All draws (the goal order, the switch
    target, the operator's own) come
    from ``rng``. ``switch``: in every trial with another cube on the table the operator changes
    its mind once, to a cube drawn from ``rng`` (the operator's ``switch_fraction`` says
    when). ``record``: keep the grasp point and the input of every tick (:meth:`instruction`;
    int buttons, or the twist [m/s] as floats, exactly as sent).
    """

    def __init__(
        self,
        bus,
        operator: Operator,
        cubes: np.ndarray,
        rng: np.random.Generator,
        rate_hz: float,
        switch: bool = False,
        record: bool = False,
    ) -> None:
        self.bus, self.op, self.rng = bus, operator, rng
        self.cubes = np.asarray(cubes, dtype=float)
        self.order = GoalOrder(len(self.cubes), rng)
        self.every = steps_per_tick(rate_hz)
        self.naps = 0  # the process loop's sleeps between ticks (nap_s)
        self.switch, self.record = switch, record
        self.goal: int | None = None
        self.target: int | None = None
        self.active = False
        self.inputs = 0  # ticks with a non-zero input (a button held, the stick pushed)
        self.twist = operator.cfg.input == "twist"
        self.frames_sent = 0
        #: frames the process refused, by reason (``extended_id``, the protocol's and
        #: :mod:`hil.nodes.scene`'s reasons; :mod:`hil.operator`)
        self.counts: dict[str, int] = {}
        self._tx: dict[int, int] = {}
        self._switched = False
        self._path: list[list[float]] = []
        self._pressed: list[list] = []  # int buttons or float twists, per tick

    def refuse(self, why: str) -> None:
        """Count a refused frame under ``why``."""
        self.counts[why] = self.counts.get(why, 0) + 1

    def send(self, fid: int, data_of: Callable[[int], bytes]) -> None:
        """Send frame ``fid`` with the bytes ``data_of(counter)`` (a rolling counter per ID)."""
        c = self._tx.get(fid, 0)
        self._tx[fid] = (c + 1) & 0xFF
        self.bus.send(P.frame(fid, data_of(c)))
        self.frames_sent += 1

    def begin_trial(self, round_: int, present: list[int], x: np.ndarray) -> int | None:
        """A trial of round ``round_`` starts with ``present`` cubes on the table and the grasp
        point at ``x (3,) [m]``: pick the goal (and a switch target), reset the operator.
        Returns the goal (``None``: the table is empty, nothing to do)."""
        g = self.order.next(round_, present)
        self.goal, self.target, self._switched = g, g, False
        self._path, self._pressed = [], []
        self.active = g is not None
        if g is None:
            return None
        switch_to = None
        if self.switch and len(present) > 1:
            others = [i for i in present if i != g]
            self.target = others[int(self.rng.integers(len(others)))]
            switch_to = self.cubes[self.target]
            self._switched = True
        self.op.reset(self.cubes[g], self.rng, x, switch_to=switch_to)
        return g

    def tick(self, x: np.ndarray) -> np.ndarray:
        """One operator tick: look at the grasp point ``x (3,) [m]``, press, send the input; returns
        what is held for the next 0.1 s (zero outside a trial): the direction ``(3,)`` in {-1, 0,
        1}, or the twist ``(3,) [m/s]`` as the Twist frame carries it (``quantize_twist``)."""
        if self.active:
            if self.record:
                self._path.append([float(v) for v in x])
            b = self.op.tick(x)
            if self.twist:
                b = P.quantize_twist(b)
            if self.record:
                self._pressed.append([float(v) if self.twist else int(v) for v in b])
        else:
            b = np.zeros(3, dtype=float if self.twist else int)
        self.inputs += int(b.any())
        self._send_input(b)
        return b

    def _send_input(self, b: np.ndarray) -> None:
        fid = P.TWIST if self.twist else P.BUTTONS
        self.send(fid, lambda c: P.encode_input(fid, b, c))

    def end_trial(self) -> None:
        """The trial is over: release every button (centre the stick)."""
        self.active = False
        self._send_input(np.zeros(3, dtype=float if self.twist else int))

    def heartbeat(self) -> None:
        """Say we are here, and which cube we aim for (``NO_CUBE``: none)."""
        state = P.NO_CUBE if self.target is None else self.target
        self.send(P.HEARTBEAT["operator"], lambda c: P.encode_heartbeat("operator", state, c))

    def instruction(self) -> Instruction:
        """What the operator was told in the current trial
        (:class:`hil.nodes.session.Instruction`)."""
        tick = self.op.switch_tick if self.goal is not None else None
        return Instruction(
            goal=self.goal,
            target=self.target,
            switch_goal=self.target if self._switched else None,
            switch_tick=None if tick is None else tick - 1,
            path=self._path if self.record else None,
            buttons=self._pressed if self.record else None,
        )
