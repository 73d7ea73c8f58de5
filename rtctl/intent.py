"""MaxEnt-IOC goal prediction (Javdani et al., with Gottardi's constants), the paper's baseline
(docs/sources.md#maxent).

Huber cost-to-go of the distance ``d`` to a goal centre (constants L = 1.5, delta = 0.10,
c = 0.1, so M = 1.6, q = 15, s = 0.075)::

    V(d) = q d^2 / 2 + c d            d <= delta
    V(d) = 0.6 (M d - s)              d >  delta    (Gottardi's 0.6; V jumps at delta)
    cost(d) = tau (q d + c) or tau M  (tau = 0.01)
    Q = cost(d) + V(|x + apply_time * u - g|)     (apply_time = 0.1 s, u = 1.3 v_u)
    log p(g) += V(d) - Q;  normalise;  clip max p at 0.99 (excess shared equally)

``frozen_state=True`` reproduces the released baseline, whose robot state never updates (every
command is scored as if applied at the start pose); the default updates it every call, as
Javdani's original does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rtctl.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class MaxEntConfig:
    """Constants of the Huber-cost MaxEnt goal predictor (Gottardi's, as RT_ws used them).

    Keyword-only: ``MaxEntConfig(True)`` once meant ``L=True`` where ``frozen_state`` was
    meant. ``frozen_state`` keeps the pose given to :meth:`MaxEntPredictor.reset` (the
    controller resets with the start pose of every reach); before a reset with a pose it uses
    the live position."""

    L: float = 1.5
    delta: float = 0.10
    c: float = 0.1
    far_factor: float = 0.6
    tau: float = 0.01
    apply_time: float = 0.1
    command_gain: float = 1.3
    p_clip: float = 0.99
    frozen_state: bool = False

    def __post_init__(self) -> None:
        if not (self.L > 0 and self.delta > 0 and self.tau >= 0 and 0 < self.p_clip <= 1):
            raise ConfigError("MaxEntConfig: L, delta > 0, tau >= 0 and 0 < p_clip <= 1 required")


class MaxEntPredictor:
    """Goal belief from the user's commands. ``update(x, v_u)`` once per active iteration."""

    def __init__(self, goals: np.ndarray, cfg: MaxEntConfig = MaxEntConfig()) -> None:
        self.cfg = cfg
        self.goals = np.asarray(goals, dtype=np.float64)
        self.reset(None)

    def reset(self, x0: np.ndarray | None) -> None:
        """Uniform belief; ``x0`` [m] is the pose a frozen-state predictor keeps for ever."""
        n = len(self.goals)
        self.log_p = np.full(n, -np.log(n))
        self.x0 = None if x0 is None else np.array(x0, dtype=np.float64)

    def set_goals(self, goals: np.ndarray) -> None:
        self.goals = np.asarray(goals, dtype=np.float64)
        self.reset(self.x0)

    @property
    def probs(self) -> np.ndarray:
        return np.exp(self.log_p)

    def value(self, d: np.ndarray) -> np.ndarray:
        c = self.cfg
        q, M, s = c.L / c.delta, c.L + c.c, c.L * c.delta / 2
        return np.where(d <= c.delta, 0.5 * q * d * d + c.c * d, c.far_factor * (M * d - s))

    def cost(self, d: np.ndarray) -> np.ndarray:
        c = self.cfg
        return np.where(d <= c.delta, c.tau * (c.L / c.delta * d + c.c), c.tau * (c.L + c.c))

    def update(self, x: np.ndarray, v_u: np.ndarray) -> np.ndarray:
        """One update with the user's velocity ``v_u (3,)`` [m/s] at position ``x (3,)`` [m];
        returns the probabilities ``(G,)``."""
        c = self.cfg
        if c.frozen_state and self.x0 is not None:
            x = self.x0
        u = c.command_gain * np.asarray(v_u, dtype=np.float64)
        d = np.linalg.norm(self.goals - x, axis=1)
        d1 = np.linalg.norm(self.goals - (x + c.apply_time * u), axis=1)
        self.log_p = self.log_p + self.value(d) - (self.cost(d) + self.value(d1))
        self.log_p -= np.logaddexp.reduce(self.log_p)
        p = np.exp(self.log_p)
        i = int(np.argmax(p))
        if p[i] > c.p_clip and len(p) > 1:
            excess = p[i] - c.p_clip
            p = p + excess / (len(p) - 1)
            p[i] = c.p_clip
            self.log_p = np.log(p)
        return p
