"""A gamepad as the operator's input, through pygame's joystick events (the ``human`` extra).

The sticks drive the grasp point, base frame (the operator behind the robot, looking along
+x; :mod:`hil.human.axes`): with the default :data:`SOURCES` for an Xbox-style pad under SDL 2
on Linux (axes 0, 1: left stick x, y; 3, 4: right stick x, y; y is +1 when pulled back):

=================================  ===============
stick                              base frame
=================================  ===============
left stick forward / back          +x / -x
left stick left / right            +y / -y
right stick forward / back         +z / -z
=================================  ===============

``--gamepad-axes 1-,0-,4-`` changes it (``jstest`` or ``python -m pygame.examples.joystick``
show a pad's axis numbers). Dead band 0.15 of full deflection by default; ``output="buttons"``
turns the sticks into the six buttons. The pad's Start button (:attr:`GamepadConfig.quit_button`)
asks to end the session.

The device is read through pygame's event queue, as SDL delivers a real pad's changes: each
:meth:`Gamepad.read` takes the queued ``JOYAXISMOTION`` / ``JOYBUTTONDOWN`` /
``JOYDEVICEREMOVED`` events of its pad and keeps the last value per axis. No window is needed
(SDL's ``dummy`` video driver where there is no display; background joystick events are
allowed). A ``JOYDEVICEREMOVED`` of the pad (unplugged, its battery out) centres every axis and
makes the next read raise :class:`~hil.human.devices.DeviceLost`: the node's safe stop. Events
of other pads, axes beyond the pad's, and values that are not finite numbers are ignored and
counted (:attr:`Gamepad.ignored`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.human.axes import AxisMap
from hil.human.devices import DeviceLost, InputDeviceError

#: Base x, y, z from an Xbox-style pad's axes under SDL 2 (module docstring).
SOURCES: tuple[tuple[int | str, int], ...] = ((1, -1), (0, -1), (4, -1))


@dataclass(frozen=True)
class GamepadConfig:
    """Which pad and how its sticks map (module docstring).

    Attributes:
        index: the pad, in pygame's joystick numbering (0: the first).
        axes: :class:`~hil.human.axes.AxisMap` (its ``sources`` are axis numbers).
        quit_button: the button that asks to end the session (7: Start on an Xbox pad under SDL
            2), or ``None``.
    """

    index: int = 0
    axes: AxisMap = AxisMap(SOURCES)  # type: ignore[arg-type]
    quit_button: int | None = 7


def load_pygame() -> Any:
    """pygame, imported quietly and set up for a process without a window (its video driver
    ``dummy`` where there is no display, joystick events without focus).

    Raises:
        InputDeviceError: pygame is not installed.
    """
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        import pygame
    except ImportError:
        raise InputDeviceError("--input gamepad needs pygame: pip install 'rtctl[human]'") from None
    pygame.display.init()
    pygame.joystick.init()
    return pygame


class Gamepad:
    """A pad's sticks as the operator's command (module docstring).

    Args:
        cfg: which pad and its mapping.
        joystick: the pad; ``None``: open ``pygame.joystick.Joystick(cfg.index)``. Anything
            with ``get_instance_id()``, ``get_name()`` and ``get_numaxes()`` will do (tests
            stand in for a pad and post its events to pygame's queue).

    Raises:
        InputDeviceError: pygame is missing, or there is no pad ``cfg.index``.
    """

    def __init__(self, cfg: GamepadConfig = GamepadConfig(), joystick: Any = None) -> None:
        self.pg = load_pygame()
        if joystick is None:
            n = self.pg.joystick.get_count()
            if not 0 <= cfg.index < n:
                raise InputDeviceError(
                    f"--input gamepad: no gamepad {cfg.index} (pygame sees {n}); plug one in, "
                    "or pick another with --device-index"
                )
            joystick = self.pg.joystick.Joystick(cfg.index)
        self.cfg, self.joystick = cfg, joystick
        self.id = joystick.get_instance_id()
        self.n_axes = int(joystick.get_numaxes())
        self.name = f"gamepad {cfg.index} {joystick.get_name()!r}"
        self.kind = cfg.axes.output
        self.axes: dict[int | str, float] = {}
        self.lost: str | None = None
        self.quit_requested = False
        self.ignored = 0  # events of this pad that made no sense (module docstring)
        pg = self.pg
        self._types = (pg.JOYAXISMOTION, pg.JOYBUTTONDOWN, pg.JOYDEVICEREMOVED)

    def handle(self, ev: Any) -> None:
        """Take one pygame event (those of other pads and types pass by)."""
        if ev.type not in self._types or getattr(ev, "instance_id", None) != self.id:
            return
        if ev.type == self.pg.JOYDEVICEREMOVED:
            self.axes.clear()
            self.lost = "unplugged"
            return
        if ev.type == self.pg.JOYBUTTONDOWN:
            if (
                self.cfg.quit_button is not None
                and getattr(ev, "button", None) == self.cfg.quit_button
            ):
                self.quit_requested = True
            return
        axis, value = getattr(ev, "axis", None), getattr(ev, "value", None)
        ok_axis = isinstance(axis, int) and not isinstance(axis, bool) and 0 <= axis < self.n_axes
        ok_value = isinstance(value, int | float) and math.isfinite(value)
        if not (ok_axis and ok_value):
            self.ignored += 1
            return
        self.axes[int(axis)] = float(value)  # type: ignore[arg-type]

    def read(self) -> np.ndarray:
        """Take the queued events, then the command (:class:`~hil.human.axes.AxisMap`)."""
        if self.lost is None:
            try:
                events = self.pg.event.get()
            except self.pg.error as e:  # SDL shut down under us
                self.lost = f"pygame failed ({e})"
                events = []
            for ev in events:
                self.handle(ev)
        if self.lost is not None:
            self.axes.clear()
            raise DeviceLost(f"{self.name}: {self.lost}")
        return self.cfg.axes.command(self.axes)

    def close(self) -> None:
        self.axes.clear()
        try:
            self.pg.joystick.quit()
        except Exception:  # noqa: BLE001 - letting go of a pad must not fail a run's end
            pass
