"""Analogue axes to the operator's command: the dead band and the mapping to the base frame.

A gamepad's sticks and a SpaceMouse's cap report deflections in [-1, 1] per device axis. An
:class:`AxisMap` picks, for each of the robot's base axes x, y, z (x away from the base, y to
its left, z up; the operator stands behind the robot, looking along +x, as for the keyboard),
one device axis and a sign. Each value then goes through the dead band (:func:`dead_band`:
zero within ``deadband`` of the centre, rescaled to reach 1 at full deflection, so the command
is continuous at the band's edge) and becomes the command:

* ``output="twist"``: ``speed * value`` per axis [m/s] (0.1 m/s at full deflection by default,
  the controller's ``v_max``, which also caps the speed), sent as a ``Twist`` frame;
* ``output="buttons"``: the sign of each value outside the band, in {-1, 0, 1}: the six-button
  pad of the paper's real robot, sent as a ``Buttons`` frame.

A value that is not a finite number (a garbled event) counts as centred, and a value beyond
full deflection as full deflection: no device report can command more than ``speed`` per axis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hil.person.twist import MAX_SPEED
from rtctl.errors import ConfigError

OUTPUTS = ("twist", "buttons")


def dead_band(v: np.ndarray, band: float) -> np.ndarray:
    """``v`` (any shape, deflections) with the dead band ``band`` in [0, 1) applied: 0 where
    ``|v| <= band``, else ``sign(v) (|v| - band) / (1 - band)``; non-finite values give 0, and
    the result is clipped to [-1, 1]."""
    x = np.asarray(v, dtype=np.float64)
    x = np.where(np.isfinite(x), x, 0.0)
    x = np.clip(x, -1.0, 1.0)
    mag = np.maximum(np.abs(x) - band, 0.0) / (1.0 - band)
    return np.sign(x) * mag


@dataclass(frozen=True)
class AxisMap:
    """Device axes to a base-frame command (module docstring).

    Attributes:
        sources: for base x, y, z: ``(device axis, sign)``, the axis a device's index or name
            (a gamepad's axis number, a SpaceMouse's ``"x"``...), sign +1 or -1.
        deadband: the dead band, a fraction of full deflection in [0, 1).
        speed: the twist at full deflection [m/s] (``output="twist"``).
        output: ``"twist"`` or ``"buttons"``.
    """

    sources: tuple[tuple[int | str, int], tuple[int | str, int], tuple[int | str, int]]
    deadband: float = 0.15
    speed: float = 0.1
    output: str = "twist"

    def __post_init__(self) -> None:
        if len(self.sources) != 3 or any(s not in (-1, 1) for _, s in self.sources):
            raise ConfigError(
                f"AxisMap.sources={self.sources!r}; expected (axis, +-1) for each of x, y, z"
            )
        if not (math.isfinite(self.deadband) and 0 <= self.deadband < 1):
            raise ConfigError(f"AxisMap.deadband={self.deadband!r}; expected 0 <= band < 1")
        if not (math.isfinite(self.speed) and 0 < self.speed <= MAX_SPEED):
            raise ConfigError(f"AxisMap.speed={self.speed!r}; expected 0 < speed <= {MAX_SPEED}")
        if self.output not in OUTPUTS:
            raise ConfigError(f"AxisMap.output={self.output!r}; expected twist or buttons")

    def command(self, axes: Mapping[int | str, float]) -> np.ndarray:
        """The command for the device's deflections ``axes`` (axis -> value in [-1, 1]; a
        missing axis is centred): float64 ``(3,)`` [m/s] or int64 ``(3,)`` in {-1, 0, 1}."""
        raw = np.array([sign * _number(axes.get(a, 0.0)) for a, sign in self.sources])
        v = dead_band(raw, self.deadband)
        if self.output == "buttons":
            return np.sign(v).astype(np.int64)
        return self.speed * v


def _number(v: object) -> float:
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return 0.0


def parse_sources(text: str, names: tuple[str, ...] | None = None):
    """``"1-,0-,4-"`` (gamepad axis numbers) or ``"y+,x-,z+"`` (SpaceMouse axis names), each
    with its sign, for base x, y, z, as :attr:`AxisMap.sources`.

    Raises:
        ConfigError: not three ``AXIS+`` / ``AXIS-`` items, or an unknown axis name.
    """
    items = [t.strip() for t in text.split(",")]
    out: list[tuple[int | str, int]] = []
    for t in items:
        if len(t) < 2 or t[-1] not in "+-":
            raise ConfigError(f"axis map {text!r}: expected 3 items like 1- or y+ (x, y, z)")
        a, s = t[:-1], 1 if t[-1] == "+" else -1
        if names is None:
            if not a.isdigit():
                raise ConfigError(f"axis map {text!r}: {a!r} is no axis number")
            out.append((int(a), s))
        else:
            if a not in names:
                raise ConfigError(f"axis map {text!r}: {a!r}; expected one of {', '.join(names)}")
            out.append((a, s))
    if len(out) != 3:
        raise ConfigError(f"axis map {text!r}: expected 3 items (x, y, z)")
    return tuple(out)
