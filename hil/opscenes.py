"""Scene families for operator data: random tables in the spirit of the shared-autonomy
benchmark's scenes (``studies/shared_autonomy/scenes.py``, which ``hil`` may not import).

A family draws a table of 6 cm cubes resting on it (centres at z = 0.03 m, base frame) from a
``numpy.random.Generator``; every table keeps the benchmark's rules (inside
:class:`rtctl.config.Workspace`, no two cubes closer than 6 cm in both x and y, 2 to 8 cubes;
``tests/hil/test_opdata.py`` checks them with the benchmark's ``check_scene``):

==============  ===========================================================================
family          the table
==============  ===========================================================================
paper           the paper's four cubes (:data:`rtctl.config.PAPER_CUBES`), the cluster moved
                by U(-0.08, 0.08) m in x and y and each cube by U(-0.03, 0.03) m
wide            four cubes far apart, near (0.70, +-0.30) and (0.25, +-0.35), each moved by
                U(-0.04, 0.04) m
cluttered       six cubes: two pairs 8-9 cm apart (centre to centre) and two more, at least
                12 cm from every other cube
same_line       two pairs, each on one ray from the home grasp point, at angles U(10, 40) and
                U(-40, -10) degrees; near cube U(0.15, 0.20) m out, far one U(0.15, 0.20) m
                beyond it
random          3 to 6 cubes, x in [0.30, 0.70], y in [-0.30, 0.30], no two closer than 8 cm
                in x and y (the benchmark's random table has 4)
==============  ===========================================================================
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rtctl.config import PAPER_CUBES
from rtctl.data import SCENE_FAMILIES

#: The home grasp point's x-y [m] (forward kinematics of ``rtctl.limits.Q_READY``).
HOME_XY = (0.3069, 0.0)
Z = 0.03


def _table(xy: list[tuple[float, float]]) -> np.ndarray:
    return np.array([(round(x, 4), round(y, 4), Z) for x, y in xy])


def _paper(rng: np.random.Generator) -> np.ndarray:
    sx, sy = rng.uniform(-0.08, 0.08, 2)
    xy = []
    for x, y, _ in PAPER_CUBES:
        dx, dy = rng.uniform(-0.03, 0.03, 2)
        xy.append((x + sx + dx, y + sy + dy))
    return _table(xy)


def _wide(rng: np.random.Generator) -> np.ndarray:
    base = ((0.70, 0.30), (0.70, -0.30), (0.25, 0.35), (0.25, -0.35))
    return _table([(x + rng.uniform(-0.04, 0.04), y + rng.uniform(-0.04, 0.04)) for x, y in base])


def _far(xy: list[tuple[float, float]], x: float, y: float, d: float) -> bool:
    return all(np.hypot(x - a, y - b) >= d for a, b in xy)


def _cluttered(rng: np.random.Generator) -> np.ndarray:
    xy: list[tuple[float, float]] = []
    while len(xy) < 4:  # two close pairs
        x, y = rng.uniform(0.35, 0.70), rng.uniform(-0.25, 0.25)
        d, a = rng.uniform(0.08, 0.09), rng.uniform(0, 2 * np.pi)
        x2, y2 = x + d * np.cos(a), y + d * np.sin(a)
        apart = max(abs(x2 - x), abs(y2 - y)) >= 0.065  # no overlap of the pair's cubes
        inside = 0.3 <= x2 <= 0.75 and abs(y2) <= 0.3
        if apart and inside and _far(xy, x, y, 0.12) and _far(xy, x2, y2, 0.12):
            xy += [(x, y), (x2, y2)]
    while len(xy) < 6:
        x, y = rng.uniform(0.30, 0.75), rng.uniform(-0.30, 0.30)
        if _far(xy, x, y, 0.12):
            xy.append((x, y))
    return _table(xy)


def _same_line(rng: np.random.Generator) -> np.ndarray:
    xy = []
    for lo, hi in ((10.0, 40.0), (-40.0, -10.0)):
        t = np.radians(rng.uniform(lo, hi))
        near = rng.uniform(0.15, 0.20)
        for r in (near, near + rng.uniform(0.15, 0.20)):
            xy.append((HOME_XY[0] + r * np.cos(t), HOME_XY[1] + r * np.sin(t)))
    return _table(xy)


def _random(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 7))
    xy: list[tuple[float, float]] = []
    while len(xy) < n:
        x, y = float(rng.uniform(0.30, 0.70)), float(rng.uniform(-0.30, 0.30))
        if all(max(abs(x - a), abs(y - b)) >= 0.08 for a, b in xy):
            xy.append((x, y))
    return _table(xy)


FAMILIES: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
    "paper": _paper,
    "wide": _wide,
    "cluttered": _cluttered,
    "same_line": _same_line,
    "random": _random,
}
assert tuple(FAMILIES) == SCENE_FAMILIES  # the data format's codes are these, in this order


def family_cubes(family: str, rng: np.random.Generator) -> np.ndarray:
    """A table of scene family ``family`` (module doc): cube centres ``(n, 3) [m]``."""
    return FAMILIES[family](rng)
