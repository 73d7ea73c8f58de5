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
        """Release every key (a trial starts with none held: press again)."""
        for s in self.states:
            s.release_all()

    def close(self) -> None:
        self.release()
        if self.reader is not None:
            self.reader.close()


def open_device(cfg, page_keys: KeyState | None = None) -> InputDevice:
    """The input device a :class:`hil.human.config.HumanConfig` asks for, opened (a terminal's
    reader started); ``page_keys``: the live view page's key state (``--input browser``, and
    added to the terminal's keys with ``--input keyboard``).

    Raises:
        InputDeviceError: the device is absent or cannot be opened (one line, naming it).
    """
    from hil.human.axes import AxisMap, parse_sources

    if cfg.input == "browser":
        if page_keys is None:
            raise InputDeviceError("--input browser takes its keys from the live view: add --view")
        return KeyboardInput([page_keys], "keyboard (browser page)")
    if cfg.input == "keyboard":
        from hil.human.terminal import terminal_keyboard

        extra = () if page_keys is None else (page_keys,)
        return terminal_keyboard(cfg.key_hold_s, cfg.key_repeat_hold_s, extra)

    def axis_map(default: AxisMap, names: tuple[str, ...] | None) -> AxisMap:
        sources = default.sources if cfg.axes is None else parse_sources(cfg.axes, names)
        band = default.deadband if cfg.deadband is None else cfg.deadband
        return AxisMap(sources, band, cfg.speed, cfg.sends)

    if cfg.input == "gamepad":
        from hil.human.gamepad import Gamepad, GamepadConfig

        g = GamepadConfig()
        return Gamepad(GamepadConfig(cfg.device_index, axis_map(g.axes, None), g.quit_button))
    from hil.human.spacemouse import AXES, SpaceMouse, SpaceMouseConfig

    m = SpaceMouseConfig()
    return SpaceMouse(SpaceMouseConfig(cfg.device_index, axis_map(m.axes, AXES), m.quit_button))
