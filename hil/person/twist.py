"""The continuous-input operator's hand: a noisy twist like a joystick's or a SpaceMouse's.

:class:`hil.person.operator.Operator` with ``OperatorConfig(input="twist")`` looks and waits as the
six-button operator does (reaction delay, correlated perception noise, pauses, an intent
switch); instead of buttons it pushes the stick toward the aim point it perceives. Each 0.1 s
tick :meth:`TwistHand.push` turns the perceived error ``e (3,) [m]`` (aim point minus grasp
point, robot base frame) into a twist ``(3,) [m/s]``, base frame:

* zero within the operator's dead band ``deadband`` [m] of the aim point (a released stick);
* direction ``unit(unit(e) + noise * z)``, ``z`` a standardised 3-vector Ornstein-Uhlenbeck
  process with correlation time ``noise_tau_s`` [s] (a hand that drifts off the line and comes
  back, not a fresh draw every tick);
* speed ``speed * d / slow_radius`` with ``d = |e|``, clipped to ``[min_speed, speed]`` [m/s]:
  full deflection far away, falling linearly within ``slow_radius`` [m] of the aim point.

The driver passes it to ``Controller.step()`` as a float ``(3,)`` array: the direction is
assisted, the speed (capped at ``v_max`` = 0.1 m/s) kept. On the bus it is a ``Twist`` frame
(:func:`hil.bus.protocol.encode_twist`, 1e-5 m/s per count).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtctl.errors import ConfigError

#: The fastest twist the Twist frame carries per axis [m/s] (int16 x 1e-5 m/s), rounded down.
MAX_SPEED = 0.3


@dataclass(frozen=True)
class TwistConfig:
    """How a continuous-input operator moves the stick (module docstring).

    Units: ``speed``, ``min_speed`` [m/s]; ``slow_radius`` [m]; ``noise`` the sd of the
    direction error added to the unit direction (dimensionless, ~rad when small);
    ``noise_tau_s`` [s] its correlation time (0: white).
    """

    speed: float = 0.1
    min_speed: float = 0.01
    slow_radius: float = 0.05
    noise: float = 0.2
    noise_tau_s: float = 0.5

    def __post_init__(self) -> None:
        if not (0 < self.min_speed <= self.speed <= MAX_SPEED):
            raise ConfigError(
                f"TwistConfig speed={self.speed!r}, min_speed={self.min_speed!r}; expected "
                f"0 < min_speed <= speed <= {MAX_SPEED} m/s"
            )
        for name in ("slow_radius", "noise", "noise_tau_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0) or (name == "slow_radius" and v == 0):
                raise ConfigError(f"TwistConfig.{name}={v!r}; expected a finite value >= 0")


class TwistHand:
    """One trial's stick: the direction noise's state, drawn from ``rng`` (the operator's)."""

    def __init__(self, cfg: TwistConfig, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        # AR(1) factor of the standardised direction noise per 0.1 s tick (0: white noise)
        self.a = float(np.exp(-0.1 / cfg.noise_tau_s)) if cfg.noise_tau_s > 0 else 0.0
        self.z = rng.standard_normal(3) if self.a > 0 else np.zeros(3)

    def push(self, e: np.ndarray, deadband: float) -> np.ndarray:
        """The twist ``(3,) [m/s]`` (float64, base frame) for the perceived error
        ``e (3,) [m]``; zero within ``deadband`` [m]."""
        c, a = self.cfg, self.a
        self.z = a * self.z + math.sqrt(1.0 - a * a) * self.rng.standard_normal(3)
        d = float(np.linalg.norm(e))
        if d < deadband:
            return np.zeros(3)
        u = np.asarray(e, dtype=np.float64) / d + c.noise * self.z
        n = float(np.linalg.norm(u))
        if n == 0.0:
            return np.zeros(3)
        speed = min(max(c.speed * d / c.slow_radius, c.min_speed), c.speed)
        return (speed / n) * u
