"""What every input device of a person offers the operator node, and how a device fails.

An input device is read once per 0.1 s operator tick, from the control loop's thread
(:meth:`InputDevice.read`), and gives the operator's command in the robot base frame: the six
buttons' direction, int64 ``(3,)`` in {-1, 0, 1} (``kind == "buttons"``), or a twist, float64
``(3,)`` [m/s] (``kind == "twist"``). Reading never blocks.

Failure is one of two kinds, both :class:`InputDeviceError` (an :class:`rtctl.errors.RtctlError`,
so ``hil.run`` prints it in one line):

* the device is absent or cannot be opened: raised by the device's constructor, before the run
  builds anything;
* the device is lost mid-run (unplugged, the terminal closed): :class:`DeviceLost` from
  :meth:`InputDevice.read`. The operator node then sends a zero input at once (the controller
  never moves the arm without an input) and the run ends the session, keeping what was
  recorded (:mod:`hil.human.node`).

A device also says when its person asks to end the session (:attr:`InputDevice.quit_requested`:
``q`` or Ctrl-C in the terminal).

:class:`KeyboardInput` is the keyboard as a device: one or more :class:`~hil.human.keys.KeyState`
(the terminal's and the browser page's), whose directions are added and clipped, so keys held
in either count and opposite keys cancel.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hil.human.keys import KeyState
from rtctl.errors import RtctlError


class InputDeviceError(RtctlError):
    """An input device is absent, cannot be opened, or was lost (module docstring)."""


class DeviceLost(InputDeviceError):
    """A device that worked stopped mid-run (unplugged, its terminal closed)."""


class InputDevice(Protocol):
    """A person's input device (module docstring)."""

    #: ``"buttons"``: :meth:`read` gives int64 (3,) in {-1, 0, 1}; ``"twist"``: float64 (3,) [m/s].
    kind: str
    #: what to call it in messages, e.g. ``"keyboard (terminal)"``, ``"gamepad 0 'Xbox 360 pad'"``.
    name: str

    #: the person asked to end the session (settable: Ctrl-C asks it too)
    quit_requested: bool

    def read(self) -> np.ndarray:
        """The command now, base frame (module docstring); :class:`DeviceLost` when lost."""
        ...

    def close(self) -> None:
        """Let go of the device (idempotent)."""
        ...


class KeyboardInput:
    """The keyboard's six buttons from one or more key states (module docstring).

    Args:
        states: the key states to add up (e.g. the terminal's and the browser page's).
        name: what to call it in messages.
        reader: the thread that feeds a state, if any (:class:`hil.human.terminal.TerminalKeys`):
            its ``quit_requested``, ``lost`` (why it stopped, or ``None``) and ``close()``.
    """

    kind = "buttons"

    def __init__(self, states: list[KeyState], name: str = "keyboard", reader=None) -> None:
        self.states, self.name, self.reader = list(states), name, reader
        self._quit = False

    @property
    def quit_requested(self) -> bool:
        """``q`` in the terminal or on the page, Ctrl-C, or :attr:`quit_requested` set."""
        reader = self.reader is not None and self.reader.quit_requested
        return bool(self._quit or reader or any(s.quits for s in self.states))

    @quit_requested.setter
    def quit_requested(self, value: bool) -> None:
        self._quit = bool(value)

    def read(self) -> np.ndarray:
        """The direction of the keys held now, int64 ``(3,)`` in {-1, 0, 1}."""
        if self.reader is not None and self.reader.lost is not None:
            for s in self.states:
                s.release_all()
            raise DeviceLost(f"{self.name}: {self.reader.lost}")
        d = np.zeros(3, dtype=np.int64)
        for s in self.states:
            d += s.direction()
        return np.clip(d, -1, 1)

    def release(self) -> None:
        """Release every key (a trial starts with none held: press again; a key still
        repeating from the last trial stays up until it is let go, ``KeyState.release_all``)."""
        for s in self.states:
            s.release_all(mute=True)

    def close(self) -> None:
        self.release()
        if self.reader is not None:
            self.reader.close()
