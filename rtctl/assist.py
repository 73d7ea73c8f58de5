"""The assistance laws: how the user's command, the goal belief and the predicted trajectory
become one Cartesian velocity (docs/sources.md#law).

RT (the authors' code, the defaults)::

    v_g   = v_max * unit(sum_g p_g * unit(g - x))            goal attraction field (GAF)
    w_g   = max(gamma * max_g p_g, 0.1)                      gamma = 1.3 (a floor, not a cap)
    p_tr  = 4th predicted point below the current height     trajectory following field (TFF)
    v_tr  = v_max * unit(p_tr - x)
    w_tr  = clip(N_pred / (N_past + N_pred), 0.1, 0.7)       point counts, not metres
    a_*   = max(cos(v_u, v_*), 0);  w_*' = sqrt(w_* * a_*)   agreement gates
    v     = v_max * unit((1 - w_g') (v_u + w_tr' v_tr) + w_g' v_g)

The paper's text differs in four places; each is a switch of :class:`AssistConfig`:
``w_g_rule="min"`` (``min(gamma p, nu)``), ``goal_direction="argmax"`` (unit vector to the most
probable goal only), ``tff_point=1`` (first point below), ``w_tr_rule="max"`` (``max(ratio,
zeta)``). ``w_g_max`` (default 1.0) clips w_g so that ``1 - w_g'`` never turns negative; set it
to ``None`` for the code's unclipped behaviour.

``w_g_rule="confidence"`` (ours, for a calibrated belief such as :mod:`rtctl.belief_filter`)
maps the normalised belief's confidence ``c = (p_max - 1/G) / (1 - 1/G)`` in [0, 1] to
``w_g = floor + (w_g_top - floor) c^w_g_power``: an unsure belief (``c = 0``) stays at the
floor, a certain one pulls with ``w_g_top`` (1.0: ``w_g' = sqrt(a_g)``, at least MaxEnt's
bisector share 0.5 whenever the command is within 75.5 deg of the goal direction, a_g >= 1/4).
A lone goal is certain.

``approach_height`` (ours; None: off, as the authors): the assistance comes down onto its cube,
not onto a neighbour on the way. Each goal the GAF pulls toward, and the TFF's target, is held
at ``approach_height`` or above (at the grasp point's own height once below it: never a pull
upward) until the grasp point is within ``approach_radius`` of that goal in x-y (the TFF's: of
the most probable goal): a pre-grasp point above the goal. A grasp that
takes the x-y nearest cube below a trigger height (the HIL's 0.10 m) then never fires on a cube
the assistance merely passed over, while the user's own command still descends wherever it is
pressed. With cubes at least ``2 * approach_radius`` apart, the goal is the x-y nearest where the
guard lets go. ``approach_clearance`` [m] (None: every goal is guarded) guards only a goal with
another goal within that x-y distance of the way there (the segment from the hand to it, in
x-y): where nothing lies on the way, the assistance keeps its straight line down.

``descent_height`` (ours; None: off): at or below this height [m] the assisted velocity never
descends faster than the user's own command does (its z-component is kept at or above
``min(v_u,z, 0)``): the last part of the way down, through a grasp trigger's height, is the
user's, so a belief that has not yet followed a change of mind cannot take the hand onto the
cube it left.

``trigger_radius`` (ours; None: off) and ``trigger_height``, ``trigger_margin``,
``trigger_rate``, ``trigger_hold``: the trigger guard (:mod:`rtctl.trigger_guard`): a floor
under the grasp point at the task's grasp-trigger height plus a margin, let go only over the
x-y nearest goal where the user's lateral command claims it (a claim holding ``trigger_hold``
[s]), which the controller applies to this law's velocity in RT mode.

MaxEnt (RT_ws ``staticExecute``): ``v = v_max * unit(v_max * unit(sum_g p_g unit(g - x)) + v_u)``.

Every function returns finite vectors for any finite input: zero-length directions give zero
vectors, never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtctl.errors import ConfigError

_TINY = 1e-12


@dataclass(frozen=True)
class AssistConfig:
    """Parameters and paper/code switches of the RT assistance law (see the module doc)."""

    gamma: float = 1.3
    w_g_floor: float = 0.1
    w_g_rule: str = "max"
    w_g_max: float | None = 1.0
    goal_direction: str = "weighted"
    tff_point: int = 4
    w_tr_min: float = 0.1
    w_tr_max: float = 0.7
    w_tr_rule: str = "clip"
    w_g_top: float = 1.0
    w_g_power: float = 1.0
    approach_height: float | None = None
    approach_radius: float = 0.04
    approach_clearance: float | None = None
    descent_height: float | None = None
    trigger_radius: float | None = None
    trigger_height: float = 0.10
    trigger_margin: float = 0.02
    trigger_rate: float = 5.0
    trigger_hold: float = 0.15

    def __post_init__(self) -> None:
        for name, value, allowed in (
            ("w_g_rule", self.w_g_rule, ("max", "min", "confidence")),
            ("goal_direction", self.goal_direction, ("weighted", "argmax")),
            ("w_tr_rule", self.w_tr_rule, ("clip", "max")),
        ):
            if value not in allowed:
                raise ConfigError(f"AssistConfig.{name}={value!r}; expected one of {allowed}")
        if self.tff_point < 1:
            raise ConfigError(f"AssistConfig.tff_point={self.tff_point}; expected >= 1")
        if self.gamma < 0 or self.w_g_floor < 0:
            raise ConfigError("AssistConfig: gamma and w_g_floor must be >= 0")
        if self.w_g_rule == "confidence" and not (
            self.w_g_top >= self.w_g_floor and self.w_g_power > 0
        ):
            raise ConfigError("AssistConfig: w_g_top >= w_g_floor and w_g_power > 0 required")
        clear = self.approach_clearance
        if self.approach_height is not None and not (
            math.isfinite(self.approach_height)
            and self.approach_radius > 0
            and (clear is None or (math.isfinite(clear) and clear > 0))
        ):
            raise ConfigError(
                f"AssistConfig.approach_height={self.approach_height!r}, approach_radius="
                f"{self.approach_radius!r}; expected a finite height [m] (or None) and a "
                "radius > 0 [m]"
            )
        if self.descent_height is not None and not math.isfinite(self.descent_height):
            raise ConfigError(
                f"AssistConfig.descent_height={self.descent_height!r}; expected a finite "
                "height [m] (or None)"
            )
        if self.trigger_radius is not None and not (
            math.isfinite(self.trigger_radius)
            and self.trigger_radius > 0
            and math.isfinite(self.trigger_height)
            and math.isfinite(self.trigger_margin)
            and self.trigger_margin >= 0
            and math.isfinite(self.trigger_rate)
            and self.trigger_rate > 0
            and math.isfinite(self.trigger_hold)
            and self.trigger_hold >= 0
        ):
            raise ConfigError(
                f"AssistConfig.trigger_radius={self.trigger_radius!r}, trigger_height="
                f"{self.trigger_height!r}, trigger_margin={self.trigger_margin!r}, "
                f"trigger_rate={self.trigger_rate!r}, trigger_hold={self.trigger_hold!r}; "
                "expected a radius > 0 [m] (or None), a finite height [m], a margin >= 0 [m], "
                "a rate > 0 [1/s] and a hold >= 0 [s]"
            )


def confidence_weight(p: list[float], cfg: AssistConfig) -> float:
    """``w_g`` of the ``"confidence"`` rule (module doc) for probabilities ``p`` (normalised
    here: any non-negative scale), before the ``w_g_max`` clip."""
    n, s = len(p), sum(p)
    c = 1.0 if n == 1 else min(max((max(p) / s - 1.0 / n) / (1.0 - 1.0 / n), 0.0), 1.0)
    return cfg.w_g_floor + (cfg.w_g_top - cfg.w_g_floor) * c**cfg.w_g_power


@dataclass(frozen=True)
class AssistWeights:
    """The blend's internals, logged every step (the paper's k_g, k_g', k_tr, k_tr')."""

    w_g: float = 0.0
    w_g_prime: float = 0.0
    w_tr: float = 0.0
    w_tr_prime: float = 0.0
    a_g: float = 0.0
    a_tr: float = 0.0


def _usable(p: np.ndarray) -> bool:
    """Non-empty, all finite, some positive (one reduction for the finiteness)."""
    return p.size > 0 and math.isfinite(float(p.sum())) and float(p.max()) > 0


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|``, or zeros when ``|v|`` is (numerically) zero."""
    n = math.sqrt(float(v @ v))
    return v / n if n > _TINY else np.zeros_like(v)


def user_velocity(command: np.ndarray, v_max: float) -> np.ndarray:
    """The user's velocity [m/s]: buttons ``{-1, 0, 1}^3`` (or any direction) rescaled to
    exactly ``v_max``, as the authors' controller does; zero stays zero."""
    return v_max * unit(np.asarray(command, dtype=np.float64))


def goal_direction(
    x: np.ndarray, goals: np.ndarray, probs: np.ndarray, v_max: float, rule: str = "weighted"
) -> np.ndarray:
    """GAF velocity ``(3,)`` [m/s] at position ``x`` toward ``goals (G, 3)`` weighted by
    ``probs (G,)``: the probability-weighted sum of unit vectors (code) or the unit vector to the
    argmax goal (paper). Zero if the probabilities are all zero or not finite."""
    p = np.asarray(probs, dtype=np.float64)
    if not _usable(p):
        return np.zeros(3)
    d = goals - x
    u = d / np.maximum(np.sqrt(np.einsum("ij,ij->i", d, d)), _TINY)[:, None]
    if rule == "argmax":
        return v_max * u[int(np.argmax(p))]
    return v_max * unit(p @ u)


def trajectory_target(x: np.ndarray, predicted: np.ndarray | None, k: int) -> np.ndarray | None:
    """The TFF target: of the predicted points ``(N, 3)`` below the current height, the k-th
    (or the last one if fewer qualify); None when none does."""
    if predicted is None or len(predicted) == 0:
        return None
    below = predicted[predicted[:, 2] < x[2]]
    if len(below) == 0:
        return None
    return below[min(k, len(below)) - 1]


def trajectory_weight(n_past: int, n_pred: int, cfg: AssistConfig) -> float:
    """``w_tr`` from point counts (0 without a prediction)."""
    if n_pred <= 0:
        return 0.0
    r = n_pred / (n_past + n_pred)
    if cfg.w_tr_rule == "max":
        return max(r, cfg.w_tr_max)
    return min(max(r, cfg.w_tr_min), cfg.w_tr_max)


def _guarded(goals: list[list[float]], i: int, px: float, py: float, r2: float, cfg) -> bool:
    """Whether goal ``i`` is held at the approach height (module doc): the hand is not yet
    within the approach radius of it (``r2``, squared) in x-y, and, with a clearance, another
    goal lies within it of the way there."""
    a, b = goals[i][0], goals[i][1]
    if (a - px) ** 2 + (b - py) ** 2 <= r2:
        return False
    clear = cfg.approach_clearance
    if clear is None:
        return True
    dx, dy = a - px, b - py
    n2 = dx * dx + dy * dy
    for j, (ox, oy, _) in enumerate(goals):
        if j == i:
            continue
        t = min(max(((ox - px) * dx + (oy - py) * dy) / n2, 0.0), 1.0)
        ex, ey = px + t * dx - ox, py + t * dy - oy
        if ex * ex + ey * ey < clear * clear:
            return True
    return False


def _unit3(a: float, b: float, c: float) -> tuple[float, float, float]:
    n = math.sqrt(a * a + b * b + c * c)
    return (a / n, b / n, c / n) if n > _TINY else (0.0, 0.0, 0.0)


def rt_blend(
    x: np.ndarray,
    v_u: np.ndarray,
    goals: np.ndarray,
    probs: np.ndarray | None,
    predicted: np.ndarray | None,
    n_past: int,
    n_pred: int,
    v_max: float,
    cfg: AssistConfig,
) -> tuple[np.ndarray, AssistWeights]:
    """The RT assisted velocity ``(3,)`` [m/s] and the weights that made it.

    Args:
        x: grasp-point position ``(3,)`` [m].
        v_u: the user's velocity ``(3,)`` [m/s] (from :func:`user_velocity`).
        goals: ``(G, 3)`` [m]; probs: ``(G,)`` or None (no belief yet).
        predicted: most-likely future positions ``(N, 3)`` [m] or None.
        n_past, n_pred: point counts for ``w_tr``.

    It runs on every control step, so the 3-vector arithmetic is plain Python floats (a numpy
    call per 3-vector operation cost 4x more). tests/rtctl/test_assist.py restates the same
    rules vectorised (with :func:`goal_direction` and :func:`trajectory_target`) and checks
    that the two agree on random inputs under every switch.
    """
    ux, uy, uz = v_u.tolist()
    if not ux * ux + uy * uy + uz * uz > 0:
        return np.zeros(3), AssistWeights()
    px, py, pz = x.tolist()
    gx = gy = gz = 0.0
    w_g = 0.0
    guard = cfg.approach_height
    r2 = cfg.approach_radius * cfg.approach_radius
    top_guarded = True  # the most probable goal's guard (the TFF's; no belief: guarded)
    if probs is not None:
        p = probs.tolist()
        if p and math.isfinite(sum(p)) and max(p) > 0:
            gl = goals.tolist()
            top_i = p.index(max(p))
            if guard is not None:  # pre-grasp points above the goals not yet under the hand
                hold = min(guard, pz)  # never a pull upward: below the guard, level
                raised = [_guarded(gl, i, px, py, r2, cfg) for i in range(len(gl))]
                top_guarded = raised[top_i]
                gl = [
                    [a, b, max(c, hold) if up else c]
                    for (a, b, c), up in zip(gl, raised, strict=True)
                ]
            if cfg.goal_direction == "argmax":
                a, b, c = gl[p.index(max(p))]
                sx, sy, sz = _unit3(a - px, b - py, c - pz)
            else:
                sx = sy = sz = 0.0
                for pi, (a, b, c) in zip(p, gl, strict=True):
                    dx, dy, dz = _unit3(a - px, b - py, c - pz)
                    sx, sy, sz = sx + pi * dx, sy + pi * dy, sz + pi * dz
            ex, ey, ez = _unit3(sx, sy, sz)
            gx, gy, gz = v_max * ex, v_max * ey, v_max * ez
            if gx or gy or gz:
                g = cfg.gamma * max(p)
                if cfg.w_g_rule == "max":
                    w_g = max(g, cfg.w_g_floor)
                elif cfg.w_g_rule == "min":
                    w_g = min(g, cfg.w_g_floor)
                else:
                    w_g = confidence_weight(p, cfg)
                if cfg.w_g_max is not None:
                    w_g = min(w_g, cfg.w_g_max)
    tx_ = ty_ = tz_ = 0.0
    w_tr = 0.0
    # trajectory_target in floats: the k-th predicted point below the current height
    target = None
    if predicted is not None and len(predicted):
        below = [i for i, z in enumerate(predicted[:, 2].tolist()) if z < pz]
        if below:
            target = predicted[below[min(cfg.tff_point, len(below)) - 1]].tolist()
    if target is not None:
        a, b, c = target
        if guard is not None and c < min(guard, pz) and top_guarded:
            c = min(guard, pz)
        ex, ey, ez = _unit3(a - px, b - py, c - pz)
        tx_, ty_, tz_ = v_max * ex, v_max * ey, v_max * ez
        if tx_ or ty_ or tz_:
            w_tr = trajectory_weight(n_past, n_pred, cfg)
    vm2 = v_max * v_max
    a_g = max((ux * gx + uy * gy + uz * gz) / vm2, 0.0)
    a_tr = max((ux * tx_ + uy * ty_ + uz * tz_) / vm2, 0.0)
    wg, wtr = math.sqrt(w_g * a_g), math.sqrt(w_tr * a_tr)
    k = 1 - wg
    ox, oy, oz = _unit3(
        k * (ux + wtr * tx_) + wg * gx,
        k * (uy + wtr * ty_) + wg * gy,
        k * (uz + wtr * tz_) + wg * gz,
    )
    weights = AssistWeights(w_g, wg, w_tr, wtr, a_g, a_tr)
    if not (ox or oy or oz):  # the blend cancelled out exactly: keep the user's command
        v = (ux, uy, uz)
    else:
        v = (v_max * ox, v_max * oy, v_max * oz)
        floor = cfg.descent_height
        if floor is not None and pz <= floor and v[2] < min(uz, 0.0):
            v = (v[0], v[1], min(uz, 0.0))  # the final descent is the user's (module doc)
    return np.array(v), weights


def maxent_blend(
    x: np.ndarray, v_u: np.ndarray, goals: np.ndarray, probs: np.ndarray, v_max: float
) -> np.ndarray:
    """RT_ws's MaxEnt blend: the user's velocity plus an equally long GAF, rescaled to
    ``v_max`` (so the assistance never depends on the confidence)."""
    if not float(v_u @ v_u) > 0:
        return np.zeros(3)
    v = v_max * unit(goal_direction(x, goals, probs, v_max) + v_u)
    return v if float(v @ v) > 0 else v_u.copy()
