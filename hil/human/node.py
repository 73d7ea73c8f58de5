"""The operator node a person drives: the simulated operator's place on the bus, a human's input.

:class:`HumanOperatorNode` has :class:`hil.person.operator.OperatorNode`'s interface, so the
lockstep runner (:mod:`hil.run`) drives it the same way: :meth:`begin_trial` when a trial starts
(the goal comes from the same seeded :class:`hil.nodes.session.GoalOrder`, and the person is told
it), :meth:`tick` every 0.1 s operator tick (read the device, send one ``Buttons`` or ``Twist``
frame), :meth:`end_trial`, :meth:`instruction`. Its ``Twist`` frames carry
:func:`hil.bus.protocol.quantize_twist` of the device's command (speeds beyond the frame's range
are clipped to :data:`hil.person.twist.MAX_SPEED` first), exactly what the driver decodes.

What the person sees in the terminal (``console``, a text stream): the trial's instruction
(which cube, where it is from the grasp point), then a status line redrawn every
``status_s``: the grasp point [m], the way to the cube's grasp zone, the command held. A
trial ends with the grasp trigger (within 7 cm of a cube in x-y and below 10 cm) or after
``--max-trial-s``.

Safety: a device that fails to read (:class:`~hil.human.devices.DeviceLost`) or an input that
is not a valid command (the wrong shape, not finite) makes the node send a zero input at once
(the controller never moves the arm without one) and set :attr:`HumanOperatorNode.halt`, on
which the runner ends the session (the trial in progress is dropped; what was recorded stays).
The person's own request to end (``q``) sets it too.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

import numpy as np

from hil.bus import protocol as P
from hil.human.devices import InputDevice, InputDeviceError
from hil.nodes.session import GoalOrder, Instruction
from hil.person.twist import MAX_SPEED
from rtctl.features import steps_per_tick

#: The grasp trigger's zone (hil.nodes.trial.grasp_trigger): within this of a cube's centre in x-y
#: [m] and below this height [m].
GRASP_RADIUS, GRASP_HEIGHT = 0.07, 0.1


def describe(delta: np.ndarray) -> str:
    """``(3,) [m]`` from the grasp point to a cube in the operator's words (the operator behind
    the robot, looking along +x): ``0.29 m ahead, 0.13 m right``."""
    words = []
    for v, pos, neg in ((delta[0], "ahead", "back"), (delta[1], "left", "right")):
        if abs(v) >= 0.005:
            words.append(f"{abs(v):.2f} m {pos if v > 0 else neg}")
    return ", ".join(words) or "right below"


class HumanOperatorNode:
    """A person's input device on a bus, for a scene of ``cubes (n, 3) [m]`` (module doc).

    Args:
        bus: the operator's bus (python-can ``BusABC`` or anything with ``send``).
        device: the person's input device (:class:`~hil.human.devices.InputDevice`).
        cubes: the scene's cube centres ``(n, 3) [m]``, base frame.
        rng: the goal order's generator (``default_rng(seed)``, as the simulated operator's).
        rate_hz: the control rate [Hz] (one operator tick every ``steps_per_tick`` cycles).
        record: keep the grasp point and the input of every tick (:meth:`instruction`).
        console: where the person reads the instructions (``None``: stdout).
        status_s: redraw the status line this often [s] (wall clock).
        clock: the wall clock for the status line [s].
    """

    op = None  # no simulated participant: an oracle bound cannot read a person's mind

    def __init__(
        self,
        bus,
        device: InputDevice,
        cubes: np.ndarray,
        rng: np.random.Generator,
        rate_hz: float,
        record: bool = False,
        console: TextIO | None = None,
        status_s: float = 0.5,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.bus, self.device, self.rng = bus, device, rng
        self.cubes = np.asarray(cubes, dtype=float)
        self.order = GoalOrder(len(self.cubes), rng)
        self.every = steps_per_tick(rate_hz)
        self.record = record
        self.console = console if console is not None else sys.stdout
        self.status_s, self.clock = status_s, clock
        self.twist = device.kind == "twist"
        self.goal: int | None = None
        self.target: int | None = None
        self.active = False
        self.inputs = 0  # ticks with a non-zero input
        self.frames_sent = 0
        self.halt: str | None = None  # why the session must end now ("quit" or a failure)
        self.failed = False  # the halt is a failure (a lost device, a bad input)
        self.held = self._zero()  # the input sent last, held until the next tick
        self.trials_told = 0
        self._tx: dict[int, int] = {}
        self._path: list[list[float]] = []
        self._pressed: list[list] = []
        self._last_status = -1e9
        self._tty = bool(getattr(self.console, "isatty", lambda: False)())

    def _zero(self) -> np.ndarray:
        return np.zeros(3, dtype=np.float64 if self.twist else np.int64)

    # -- what the person is told --------------------------------------------------------------
    def say(self, text: str) -> None:
        """A line for the person (after the status line, if one is drawn)."""
        self.console.write(("\r\x1b[K" if self._tty else "") + text + "\n")
        self.console.flush()

    def _status(self, x: np.ndarray) -> None:
        now = self.clock()
        if now - self._last_status < self.status_s or self.goal is None:
            return
        self._last_status = now
        c = self.cubes[self.goal]
        d = c - x
        down = max(0.0, float(x[2]) - GRASP_HEIGHT)
        cmd = " ".join(f"{v:+.2f}" if self.twist else f"{int(v):+d}" for v in self.held)
        line = (
            f"grasp point x {x[0]:+.3f} y {x[1]:+.3f} z {x[2]:+.3f} m | cube {self.goal}: "
            f"dx {d[0]:+.3f} dy {d[1]:+.3f}, {down:.3f} m to descend | input {cmd}"
        )
        if self._tty:
            self.console.write("\r\x1b[K" + line)
        else:
            self.console.write(line + "\n")
        self.console.flush()

    # -- trials --------------------------------------------------------------------------------
    def begin_trial(self, round_: int, present: list[int], x: np.ndarray) -> int | None:
        """A trial of round ``round_`` starts with ``present`` cubes on the table and the grasp
        point at ``x (3,) [m]``: pick the goal, tell the person. Returns the goal (``None``: the
        table is empty)."""
        g = self.order.next(round_, present)
        self.goal, self.target = g, g
        self._path, self._pressed = [], []
        self.active = g is not None
        self.held = self._zero()
        release = getattr(self.device, "release", None)
        if release is not None:  # keys held over from the last trial do not move the new one
            release()
        if g is None:
            return None
        self.trials_told += 1
        c = self.cubes[g]
        self.say(
            f"trial {self.trials_told}, round {round_ + 1}: grasp cube {g} at x {c[0]:.2f} y "
            f"{c[1]:+.2f} m ({describe(c - np.asarray(x))} of the gripper): bring the gripper "
            f"within {100 * GRASP_RADIUS:.0f} cm of it and below {100 * GRASP_HEIGHT:.0f} cm"
        )
        self._last_status = -1e9
        return g

    def _stop(self, why: str, failed: bool) -> np.ndarray:
        if self.halt is None:
            self.halt, self.failed = why, failed
        return self._zero()

    def _read(self) -> np.ndarray:
        """The device's command, checked; a zero and :attr:`halt` when it cannot be had."""
        try:
            b = self.device.read()
        except InputDeviceError as e:
            return self._stop(str(e), True)
        b = np.asarray(b)
        numeric = b.dtype.kind in "biuf"
        if b.shape != (3,) or not numeric or not np.isfinite(b.astype(np.float64)).all():
            return self._stop(f"{self.device.name}: not a command: {b!r}", True)
        if self.device.quit_requested:
            return self._stop("quit", False)
        if self.twist:
            return P.quantize_twist(np.clip(b.astype(np.float64), -MAX_SPEED, MAX_SPEED))
        return np.clip(b, -1, 1).astype(np.int64)

    def tick(self, x: np.ndarray) -> np.ndarray:
        """One operator tick: read the device, send the input; returns what is held for the
        next 0.1 s (zero outside a trial and once :attr:`halt` is set)."""
        b = self._read() if self.active and self.halt is None else self._zero()
        if self.active and self.record:
            self._path.append([float(v) for v in x])
            self._pressed.append([float(v) if self.twist else int(v) for v in b])
        self.held = b
        self.inputs += int(b.any())
        self._send_input(b)
        if self.active:
            self._status(np.asarray(x, dtype=float))
        return b

    def send(self, fid: int, data_of: Callable[[int], bytes]) -> None:
        """Send frame ``fid`` with the bytes ``data_of(counter)`` (a rolling counter per ID)."""
        c = self._tx.get(fid, 0)
        self._tx[fid] = (c + 1) & 0xFF
        self.bus.send(P.frame(fid, data_of(c)))
        self.frames_sent += 1

    def _send_input(self, b: np.ndarray) -> None:
        fid = P.TWIST if self.twist else P.BUTTONS
        self.send(fid, lambda c: P.encode_input(fid, b, c))

    def end_trial(self) -> None:
        """The trial is over: release everything."""
        self.active = False
        self.held = self._zero()
        self._send_input(self.held)

    def heartbeat(self) -> None:
        """Say we are here, and which cube the person was asked for."""
        state = P.NO_CUBE if self.target is None else self.target
        self.send(P.HEARTBEAT["operator"], lambda c: P.encode_heartbeat("operator", state, c))

    def instruction(self) -> Instruction:
        """What the person was told in the current trial (no intent switch is asked of a
        person)."""
        return Instruction(
            goal=self.goal,
            target=self.target,
            path=self._path if self.record else None,
            buttons=self._pressed if self.record else None,
        )

    def close(self) -> None:
        """Let go of the device (the terminal gets its settings back)."""
        self.device.close()
        if self._tty:
            self.console.write("\n")
            self.console.flush()
