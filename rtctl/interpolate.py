"""Run a controller's joint-velocity commands on a robot that is faster than the controller.

A 250 Hz :class:`rtctl.Controller` under libfranka's 1 kHz loop must send a command every
millisecond. Holding each command for 4 ms keeps the velocity limit, but at 1 kHz the held
sequence jumps: the step between two commands becomes one 1 ms change, up to 4x the
acceleration limit, and the jerk up to 8x (the controller's limiter bounds them at *its* rate).
:class:`Interpolator` sits between the two:

* every controller command ``update(dq)`` becomes a target ramp: the robot cycles between two
  commands move linearly from the previous command to the new one (so the target arrives one
  controller period late, 4 ms at 250 Hz, and its acceleration is the controller's);
* every robot cycle ``step(q)`` sends that ramp through a :class:`rtctl.limits.JointCommandLimiter`
  at the *robot's* period, which holds position (braking distance to the limits), velocity,
  acceleration and jerk at that rate whatever the targets do (the ramp's corners are where the
  jerk would exceed the limit; the limiter rounds them), with the targets kept
  :func:`rtctl.limits.jerk_safe_band` below the velocity limit (about 3 % on the wrist).

If the controller misses an update, the target stays at the last command; the limiter keeps the
output smooth. Deterministic, no clock; ``step`` costs one limiter call (~8 us).

::

    ip = Interpolator(controller_hz=250, robot_hz=1000)
    ip.reset()                                   # at rest, as libfranka starts
    # every 1 ms, in the robot's callback:
    if tick % 4 == 0:
        ip.update(ctl.step(q, dq, user).joint_velocity)
    send(ip.step(q))                             # (7,) [rad/s] within the limits at 1 kHz
"""

from __future__ import annotations

import math

import numpy as np

from rtctl.errors import ConfigError
from rtctl.limits import PANDA, JointCommandLimiter, JointLimits, jerk_safe_band


class Interpolator:
    """Joint-velocity commands of a ``controller_hz`` controller at ``robot_hz`` (module doc).

    Args:
        controller_hz: the controller's rate [Hz].
        robot_hz: the robot's rate [Hz] (libfranka: 1000); ``robot_hz / controller_hz`` must
            be a whole number >= 1.
        limits: enforced at the robot's rate; default the Panda's with libfranka's margins.

    Raises:
        ConfigError: the rates are not positive or their ratio is not a whole number.
    """

    def __init__(
        self,
        controller_hz: float = 250.0,
        robot_hz: float = 1000.0,
        limits: JointLimits | None = None,
    ) -> None:
        if not (controller_hz > 0 and robot_hz > 0 and math.isfinite(robot_hz / controller_hz)):
            raise ConfigError(
                f"Interpolator: rates {controller_hz}, {robot_hz} Hz; expected positive rates"
            )
        ratio = robot_hz / controller_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"Interpolator: robot_hz / controller_hz = {ratio:g}; expected a whole number >= 1"
            )
        #: robot cycles per controller command
        self.ratio = int(round(ratio))
        self.dt = 1.0 / robot_hz
        L = limits if limits is not None else PANDA.with_margin().joint
        self.limiter = JointCommandLimiter(L, self.dt, velocity_band=jerk_safe_band(L, self.dt))
        self.reset()

    def reset(self, dq: np.ndarray | None = None) -> None:
        """Start from velocity ``dq (7,)`` [rad/s] (default rest) and zero acceleration; the
        target holds it until the first :meth:`update`."""
        self.limiter.reset(dq)
        v = self.limiter.v.copy()
        self._prev = v
        self._cur = v
        self._k = self.ratio

    def update(self, dq: np.ndarray) -> None:
        """A new controller command ``dq (7,)`` [rad/s]: the target ramps to it over the next
        ``ratio`` robot cycles, from where the last ramp had got to."""
        self._prev = self._target()
        self._cur = np.array(dq, dtype=np.float64).reshape(7)
        self._k = 0

    def _target(self) -> np.ndarray:
        if self._k >= self.ratio:
            return self._cur
        return self._prev + (self._cur - self._prev) * (self._k / self.ratio)

    def step(self, q: np.ndarray) -> np.ndarray:
        """The command ``(7,)`` [rad/s] for this robot cycle, at measured joints ``q (7,)``
        [rad]: within position, velocity, acceleration and jerk limits at the robot's rate."""
        if self._k < self.ratio:
            self._k += 1
        return self.limiter(np.asarray(q, dtype=np.float64), self._target())
