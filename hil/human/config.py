"""What a person's session asks for: :class:`HumanConfig`, the ``human`` field of
:class:`hil.run.config.RunConfig` (``python -m hil.run --operator human``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hil.human.axes import parse_sources
from hil.human.spacemouse import AXES
from hil.human.terminal import HOLD_S, REPEAT_HOLD_S
from rtctl.errors import ConfigError

#: ``HumanConfig.input`` values: where the person's commands come from.
INPUTS = ("keyboard", "browser", "gamepad", "spacemouse")


@dataclass(frozen=True)
class HumanConfig:
    """A person at the controls (README "Drive it yourself").

    Attributes:
        input: ``"keyboard"`` (the terminal's keys; with the live view, the page's keys too),
            ``"browser"`` (the live view's page only), ``"gamepad"`` or ``"spacemouse"``.
        output: what an analogue device sends: ``"twist"`` (``Twist`` frames, [m/s]) or
            ``"buttons"`` (six buttons); ``None``: twist for the gamepad and the SpaceMouse,
            buttons for the keys (which can only send buttons).
        deadband: an analogue device's dead band, a fraction of full deflection in [0, 1);
            ``None``: the device's default (gamepad 0.15, SpaceMouse 0.1).
        speed: an analogue device's twist at full deflection [m/s] (0.1: the controller's
            ``v_max``).
        axes: an analogue device's axis map, e.g. ``"1-,0-,4-"`` (gamepad axis numbers) or
            ``"y+,x-,z+"`` (SpaceMouse axes) for base x, y, z; ``None``: the device's default.
        device_index: which gamepad or SpaceMouse (0: the first).
        key_hold_s, key_repeat_hold_s: the terminal's release rule [s]
            (:mod:`hil.human.terminal`).
        record: write the session here in the operator-data format (:mod:`hil.human.recorder`),
            or ``None``.
        status_s: how often the terminal's status line is redrawn [s].
    """

    input: str = "keyboard"
    output: str | None = None
    deadband: float | None = None
    speed: float = 0.1
    axes: str | None = None
    device_index: int = 0
    key_hold_s: float = HOLD_S
    key_repeat_hold_s: float = REPEAT_HOLD_S
    record: str | None = None
    status_s: float = 0.2

    def __post_init__(self) -> None:
        def fail(name: str, expected: str) -> ConfigError:
            return ConfigError(f"HumanConfig.{name}={getattr(self, name)!r}; expected {expected}")

        if self.input not in INPUTS:
            raise fail("input", f"one of {', '.join(INPUTS)}")
        keys = self.input in ("keyboard", "browser")
        if self.output not in (None, "twist", "buttons") or (keys and self.output == "twist"):
            raise fail("output", "twist or buttons (keys send buttons only)")
        if self.deadband is not None and not (
            math.isfinite(self.deadband) and 0 <= self.deadband < 1
        ):
            raise fail("deadband", "a fraction 0 <= band < 1")
        for name in ("speed", "key_hold_s", "key_repeat_hold_s", "status_s"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v > 0)
            ):
                raise fail(name, "a finite number > 0")
        if (
            isinstance(self.device_index, bool)
            or not isinstance(self.device_index, int)
            or (self.device_index < 0)
        ):
            raise fail("device_index", "an index >= 0")
        if self.axes is not None:
            parse_sources(self.axes, AXES if self.input == "spacemouse" else None)

    @property
    def sends(self) -> str:
        """The frames the session sends: ``"buttons"`` or ``"twist"``."""
        if self.input in ("keyboard", "browser"):
            return "buttons"
        return self.output or "twist"
