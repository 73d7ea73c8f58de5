"""The trigger guard: assistance that never carries the hand into a grasp the user is not making.

A pick task's grasp fires on its own where the hand comes low enough near an object (the HIL's
trigger: the x-y nearest cube, once the grasp point is within 7 cm of it in x-y and below
0.10 m). Goal attraction makes reaching faster, and it also makes a wrong grasp faster: a
belief that has not yet followed a change of mind, or a descent pressed on the way past
another cube, takes the hand into a trigger the user never meant. Teleoperation is no
better there, and an assistant should be.

The guard is a floor under the grasp point, ``floor = trigger_height + trigger_margin`` [m],
that the assisted velocity respects everywhere except over a cube the user's own command
claims. The z-velocity is kept at or above ``trigger_rate * (floor - z)`` [m/s]: above the
floor a descent slows to approach it (never crossing), below it the hand is lifted back to it.
It lets go (no bound) where the x-y nearest goal ``n`` is within ``trigger_radius +
trigger_margin`` of the grasp point in x-y and the user's lateral command (x-y of ``v_u``)
claims it:

- the lateral command is small, under :data:`LATERAL` of ``v_max`` (the user descends, or
  rests, over it: the user's velocity is ``v_max`` whenever a button is held, so a press with
  a lateral button is at least 0.71 ``v_max`` lateral, and a joystick's tremor is no heading);
  otherwise
- the hand goes the way the user presses (on each lateral axis carrying at least
  :data:`FOLLOWED` of the lateral command, faster than ``0.1 v_max`` that way: a press the
  assistance overrides claims nothing), no other goal lies further along the command's
  direction within ``trigger_radius`` of its line (the user may be heading past ``n`` to that
  one), and either the hand is within ``trigger_margin`` of ``n``'s centre (fine taps over a
  cube) or the command leads to ``n``: its centre is ahead (``s_n > 0``, ``s`` the distance
  along the command's direction) and within ``trigger_radius`` of the command's line (held on,
  the command would take the hand into its trigger).

A claim, once made, holds ``trigger_hold`` [s] after the last command that made it, as long as
the same cube stays the x-y nearest within reach (:class:`TriggerGuard`): one press of a noisy
hand does not lift it off the cube it is over, and a heading that persists (a change of mind)
ends the claim that much later.

So the descent onto the cube being reached is as free as before, and a hand moving away
from a cube, or across it toward another, stays above every trigger. The guard reads the
goals and the user's command only, not the belief: it holds whatever the belief says.

``AssistConfig.trigger_radius`` (None: off) and its siblings set it; the controller applies it,
in RT mode, to the law's velocity (:class:`TriggerGuard`, after :func:`rtctl.assist.rt_blend`),
and with a raised z-velocity the lateral part is scaled so that the speed stays at most
``v_max``.

Plain Python floats inside: it runs on every control step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rtctl.errors import ConfigError

if TYPE_CHECKING:
    from rtctl.assist import AssistConfig

#: A lateral command under this share of ``v_max`` [m/s] is no heading (module doc).
LATERAL = 0.5
#: A lateral axis the user presses (at least this share of the lateral command) is followed
#: where the hand moves that way at more than ``0.1 v_max``.
FOLLOWED = 0.5


def claims(
    goals: list[list[float]], n: int, px: float, py: float, ux: float, uy: float, over: float,
    width: float, vx: float, vy: float, v_max: float,
) -> bool:  # fmt: skip
    """Whether the user's lateral command ``(ux, uy)`` [m/s] claims goal ``n`` from the grasp
    point's x-y ``(px, py)`` [m], the hand moving at ``(vx, vy)`` [m/s] (module doc): small
    (under :data:`LATERAL` of ``v_max``); or followed by the hand, with no other goal further
    along within ``width`` [m] of the command's line, and either within ``over`` [m] of its
    centre or leading to it (ahead, within ``width`` of the line)."""
    nx, ny = goals[n][0] - px, goals[n][1] - py
    l2 = ux * ux + uy * uy
    if l2 < (LATERAL * v_max) ** 2:
        return True  # the user mostly descends, or rests: a tremor is no heading
    lat = math.sqrt(l2)
    for u, v in ((ux, vx), (uy, vy)):
        if abs(u) >= FOLLOWED * lat and not v * math.copysign(1.0, u) > 0.1 * v_max:
            return False  # the hand does not go the way the user presses: overridden
    inv = 1.0 / lat
    ex, ey = ux * inv, uy * inv
    s_n = nx * ex + ny * ey
    for j, g in enumerate(goals):
        if j == n:
            continue
        dx, dy = g[0] - px, g[1] - py
        s = dx * ex + dy * ey
        if s > s_n and abs(dx * ey - dy * ex) < width:
            return False  # another goal lies further along the way the user is going
    if nx * nx + ny * ny <= over * over:
        return True  # over its centre: a tap corrects toward it
    return s_n > 0.0 and abs(nx * ey - ny * ex) < width  # the command leads into its trigger


def nearest(goals: list[list[float]], px: float, py: float) -> tuple[int, float]:
    """The x-y nearest goal's row and its squared x-y distance [m^2] from ``(px, py)`` [m] (the
    first of equals; ``goals`` not empty)."""
    n, d2 = 0, math.inf
    for i, g in enumerate(goals):
        e = (g[0] - px) ** 2 + (g[1] - py) ** 2
        if e < d2:
            n, d2 = i, e
    return n, d2


def decide(
    px: float, py: float, pz: float, ux: float, uy: float, goals: list[list[float]],
    radius: float, height: float, margin: float, rate: float, vx: float, vy: float,
    v_max: float, held: list[float] | None = None,
) -> tuple[float | None, list[float] | None]:  # fmt: skip
    """The guard's rule for one step: the least z-velocity [m/s] it allows at grasp point
    ``(px, py, pz)`` [m] (``None`` where it lets go, module doc), and the goal the user's
    command claims now (``None``: none). Inputs: the user's lateral command ``(ux, uy)`` [m/s],
    the hand's assisted lateral velocity ``(vx, vy)`` [m/s], ``goals`` (G rows of x, y, z [m])
    and ``held``, a goal a claim still holds (it lets go while that goal is the nearest within
    reach)."""
    if not goals:
        return None, None
    n, d2 = nearest(goals, px, py)
    reach = radius + margin
    if d2 <= reach * reach:
        if claims(goals, n, px, py, ux, uy, margin, radius, vx, vy, v_max):
            return None, goals[n]
        if held is not None and goals[n] == held:
            return None, None
    return rate * (height + margin - pz), None


def min_vz(
    px: float, py: float, pz: float, ux: float, uy: float, goals: list[list[float]],
    radius: float, height: float, margin: float, rate: float, vx: float, vy: float,
    v_max: float,
) -> float | None:  # fmt: skip
    """:func:`decide`'s z-velocity bound without a memory (no claim held)."""
    return decide(px, py, pz, ux, uy, goals, radius, height, margin, rate, vx, vy, v_max)[0]


class TriggerGuard:
    """The guard as the controller runs it, with its memory of the last claim (module doc).

    Args:
        cfg: the law's :class:`rtctl.assist.AssistConfig` (``trigger_radius`` set).
        rate_hz: the control rate [Hz]: ``trigger_hold`` is counted in steps of it.
    """

    def __init__(self, cfg: AssistConfig, rate_hz: float) -> None:
        if cfg.trigger_radius is None:
            raise ConfigError("TriggerGuard needs AssistConfig.trigger_radius (None: no guard)")
        self.radius = float(cfg.trigger_radius)
        self.height, self.margin = float(cfg.trigger_height), float(cfg.trigger_margin)
        self.rate = float(cfg.trigger_rate)
        self.hold_steps = int(round(cfg.trigger_hold * rate_hz))
        self.reset()

    def reset(self) -> None:
        """Forget the last claim (a new reach, new goals)."""
        self._goal: list[float] | None = None
        self._left = 0

    def __call__(
        self, x: np.ndarray, v_u: np.ndarray, v: np.ndarray, goals: np.ndarray, v_max: float
    ) -> np.ndarray:
        """The law's velocity ``v (3,)`` [m/s] at grasp point ``x (3,)`` [m], guarded, given the
        user's velocity ``v_u (3,)`` [m/s] and the goals ``(G, 3)`` [m]; call once a step the
        user presses (it counts the claim's hold down)."""
        px, py, pz = x.tolist()
        ux, uy, _ = v_u.tolist()
        vx, vy, vz = v.tolist()
        held = self._goal if self._left > 0 else None
        low, claimed = decide(
            px, py, pz, ux, uy, goals.tolist(), self.radius, self.height, self.margin,
            self.rate, vx, vy, v_max, held,
        )  # fmt: skip
        if claimed is not None:
            self._goal, self._left = claimed, self.hold_steps
        elif low is None and held is not None:
            self._left -= 1  # let go on the claim still held
        else:
            self._left = 0
        if low is None or vz >= low:
            return v
        return np.array(apply((vx, vy, vz), low, v_max))


def apply(v: tuple[float, float, float], vz_min: float | None, v_max: float) -> tuple:
    """``v`` (3 floats [m/s]) with its z-velocity raised to ``vz_min`` where below it (capped at
    ``v_max``), the x-y part scaled so that the speed stays within ``v_max``."""
    vx, vy, vz = v
    if vz_min is None or vz >= vz_min:
        return v
    vz = min(vz_min, v_max)
    lat2 = vx * vx + vy * vy
    room = v_max * v_max - vz * vz
    if lat2 > room:
        k = math.sqrt(max(room, 0.0) / lat2)
        vx, vy = vx * k, vy * k
    return (vx, vy, vz)
