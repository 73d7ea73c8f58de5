"""Where the command may take the gripper: inside the workspace box, and never into a box it
knows (obstacle avoidance at the velocity level).

:class:`WorkspaceGuard` zeroes a command's components that would leave the workspace once the
grasp point is at its faces (every mode). :func:`avoid` bounds the assisted command near the
obstacles, as follows.

The classic artificial potential field adds a repulsive velocity that grows as the gripper
nears an obstacle; summed with an attraction it has local minima and it bends paths the person
did not ask to bend. This module keeps the other half of that idea, the *velocity damper*
(Faverjon and Tournassoud 1987; used for reactive control by NEO, Haviland and Corke 2021): for
each part of the gripper's hull (the hand and its two fingers as boxes) within the influence
distance ``d_i`` of a box, the command's speed toward the box is bounded, and that bound falls
to zero at the safety distance ``d_s``:

    n_pb . v  >=  -xi (d_pb - d_s) / (d_i - d_s)      for every part p and box b, d_pb < d_i

where ``d_pb`` is the signed distance between part p and box b
(:func:`rtctl.obstacles.part_distances`), ``n_pb`` the unit vector away from the box there, and
``xi`` a speed [m/s]. Every part near a box has its own bound: where the hand is over a box's
top and a finger before its face, both bind (one bound per box, the nearest part's, let the
other part through, and the command chattered between the two faces into the box). Inside
``d_s`` the bound is positive: the command moves the gripper back out. The command is the one
nearest the law's (least squares) that meets every bound: a small QP in three unknowns, solved
exactly by trying the active sets of at most three bounds in a fixed order (at most 3 parts x
:data:`rtctl.obstacles.MAX_BOXES` boxes), so it is deterministic. Where no command meets them
all (boxes on opposite sides, closer than their safety distances), the command is zero.

Far from every box (all ``d_b >= d_i``) the command is returned untouched, bit for bit; so is
every command on a table without obstacles. The gripper's boxes assume the hand keeps the
orientation the controller holds: the grasp point's velocity is every part's.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rtctl.errors import ConfigError
from rtctl.obstacles import REACH, Box, part_distances


class WorkspaceGuard:
    """``guard(x, v)``: the command ``v (3,)`` [m/s] with the components that would take the
    grasp point ``x (3,)`` [m] out of the workspace box ``lo``..``hi`` (3 each, [m], base frame:
    :class:`rtctl.config.Workspace`) zeroed once it is at a face (on or past it); ``v`` itself,
    the same object, where none would."""

    def __init__(self, lo: Sequence[float], hi: Sequence[float]) -> None:
        self._lo, self._hi = np.asarray(lo), np.asarray(hi)
        # the test runs on a few Python floats: cheaper than numpy calls on 3-vectors, the same
        # comparisons
        self._lo_l = [float(v) for v in lo]
        self._hi_l = [float(v) for v in hi]

    def __call__(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        xl, vl = x.tolist(), v.tolist()
        if not any(
            (a <= lo and b < 0) or (a >= hi and b > 0)
            for a, b, lo, hi in zip(xl, vl, self._lo_l, self._hi_l, strict=True)
        ):
            return v
        out = (x <= self._lo) & (v < 0) | (x >= self._hi) & (v > 0)
        return np.where(out, 0.0, v)


@dataclass(frozen=True)
class AvoidanceConfig:
    """The velocity damper's parameters (module doc).

    Attributes:
        influence_m: ``d_i`` [m], the distance from which a box bounds the command (0.10).
        safety_m: ``d_s`` [m], where the speed toward the box is bounded to zero (0.02: room
            for the arm's tracking lag behind the command).
        speed: ``xi`` [m/s], the speed toward a box allowed at ``d_i`` (0.1, the controller's
            default ``v_max``).
        modes: the controller modes whose command is bounded (the assisted ones by default:
            teleop stays the person's own command, what a benchmark compares against).
    """

    influence_m: float = 0.10
    safety_m: float = 0.02
    speed: float = 0.1
    modes: tuple[str, ...] = ("rt", "maxent")

    def __post_init__(self) -> None:
        if not 0.0 <= self.safety_m < self.influence_m <= 0.5:
            raise ConfigError(
                f"AvoidanceConfig: safety_m={self.safety_m}, influence_m={self.influence_m}; "
                "expected 0 <= safety_m < influence_m <= 0.5 m"
            )
        if not 0.0 < self.speed <= 1.0:
            raise ConfigError(f"AvoidanceConfig.speed={self.speed}; expected 0 < speed <= 1 m/s")


@functools.cache
def _subsets(n: int) -> tuple[tuple[int, ...], ...]:
    """Active sets to try, smallest first, at most three bounds (three unknowns)."""
    return tuple(s for k in range(1, min(n, 3) + 1) for s in itertools.combinations(range(n), k))


def _dot(a: list[float], b: list[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _det3(m: list[list[float]]) -> float:
    return (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )


def _solve(g: list[list[float]], r: list[float]) -> list[float] | None:
    """``g x = r`` for a 1x1, 2x2 or 3x3 Gram matrix by Cramer's rule; ``None`` where ``g`` is
    singular (``|det| < 1e-9``: parallel bounds, a smaller set covers them)."""
    k = len(r)
    if k == 1:
        return None if abs(g[0][0]) < 1e-9 else [r[0] / g[0][0]]
    if k == 2:
        det = g[0][0] * g[1][1] - g[0][1] * g[1][0]
        if abs(det) < 1e-9:
            return None
        return [(r[0] * g[1][1] - g[0][1] * r[1]) / det, (g[0][0] * r[1] - r[0] * g[1][0]) / det]
    det = _det3(g)
    if abs(det) < 1e-9:
        return None
    out = []
    for c in range(3):
        m = [[r[i] if j == c else g[i][j] for j in range(3)] for i in range(3)]
        out.append(_det3(m) / det)
    return out


def bounded(v: np.ndarray, normals: np.ndarray, floors: np.ndarray) -> np.ndarray:
    """The velocity nearest ``v (3,)`` with ``normals[b] . v' >= floors[b]`` for every bound
    ``b`` (``normals (B, 3)`` unit vectors, ``floors (B,)`` [m/s]); zero where none meets them
    all (each bound met to 1e-9 m/s). ``v`` itself where it meets them already. In Python
    floats, by Cramer's rule: for a few bounds in three unknowns a third of numpy's cost."""
    vl, rows, fl = v.tolist(), normals.tolist(), floors.tolist()
    dots = [_dot(n, vl) for n in rows]
    if all(d >= f for d, f in zip(dots, fl, strict=True)):
        return v
    for s in _subsets(len(fl)):
        act = [rows[i] for i in s]
        lam = _solve([[_dot(a, b) for b in act] for a in act], [fl[i] - dots[i] for i in s])
        if lam is None or any(x < 0.0 for x in lam):
            continue
        w = [vl[k] + sum(x * a[k] for x, a in zip(lam, act, strict=True)) for k in range(3)]
        if all(_dot(n, w) - f >= -1e-9 for n, f in zip(rows, fl, strict=True)):
            return np.array(w)
    return np.zeros(3)


def _far(x: np.ndarray, boxes: Sequence[Box], reach: float) -> bool:
    """Whether the grasp point ``x`` is farther than ``reach`` [m] from every box (then no
    part of the gripper is within the influence distance): a few Python floats a box, the
    step's cost far from the obstacles."""
    px, py, pz = x.tolist()
    r2 = reach * reach
    for b in boxes:
        (cx, cy, cz), (hx, hy, hz) = b.centre, b.half
        dx = max(abs(px - cx) - hx, 0.0)
        dy = max(abs(py - cy) - hy, 0.0)
        dz = max(abs(pz - cz) - hz, 0.0)
        if dx * dx + dy * dy + dz * dz <= r2:
            return False
    return True


def avoid(
    x: np.ndarray, rotation: np.ndarray, v: np.ndarray, boxes: Sequence[Box], cfg: AvoidanceConfig
) -> np.ndarray:
    """The command ``v (3,)`` [m/s] at grasp point ``x (3,)`` [m] with the grasp frame's
    ``rotation (3, 3)``, bounded by the damper of every box within reach (module doc)."""
    if not boxes or _far(x, boxes, REACH + cfg.influence_m):
        return v
    d, n = part_distances(x, rotation, boxes)
    near = d < cfg.influence_m
    if not near.any():
        return v
    floors = -cfg.speed * (d[near] - cfg.safety_m) / (cfg.influence_m - cfg.safety_m)
    return bounded(v, n[near], floors)
