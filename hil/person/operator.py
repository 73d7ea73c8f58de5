"""The simulated six-button operator (docs/sources.md#operator): there are no participants.

A closed-loop, goal-directed, noisy button presser. It looks at the grasp point every 0.1 s
(``tick``), through a reaction delay and perception noise that grows with distance, decides every
``m`` ticks, and otherwise holds its buttons. Output: a ``(3,)`` int direction in ``{-1, 0, 1}``
(base frame), or with ``input="twist"`` a float ``(3,)`` twist [m/s] (:mod:`hil.person.twist`).

Policies (``OperatorConfig.policy``):

* ``"greedy"``: one axis at a time, the one with the largest weighted error (z weighted 0.7, so
  descending tends to come last), with hysteresis;
* ``"multi"``: every axis whose error exceeds the dead band (diagonals);
* ``"boltzmann"``: a noisily rational choice among the 26 directions, P(c) ∝ exp(beta cos(c, e)).

``multi_prob`` mixes greedy and multi per trial. Slips (a wrong button for a few ticks), pauses (no
button), fine taps near the target and an optional intent switch from goal A to goal B at a random
fraction of the way (the tick is recorded) complete the model; for the benchmark's styles
(:mod:`hil.person.styles`) a laggy repeat of the last command, a hesitation before a new press, and
the field's noisy, single-DOF and mode-switching users (:class:`OperatorConfig`). Everything comes
from the ``numpy.random.Generator`` given to :meth:`Operator.reset`, so a seed fixes the whole
behaviour (a mechanism that is off draws nothing, so the default configs draw as before).

The person only: putting it on the bus is :class:`hil.nodes.operator.OperatorNode`'s job.

Calibration (:data:`CALIBRATION`): the teleop path / straight-line ratio should be ≈ 1.35, the
paper's teleop row (docs/sources.md#experiments). Measured in teleop on operator seeds
1000-1009 (one round each, disjoint from any study's reported seeds; ``rtctl study
shared-autonomy`` re-measures it): the spec's proposals taken literally
(:meth:`OperatorConfig.draw_uncalibrated`) gave 1.585; the four mechanism changes alone 1.374;
with the multi-axis share shifted too (:meth:`OperatorConfig.draw`) 1.336.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hil.person.route import waypoint
from hil.person.twist import TwistConfig, TwistHand
from rtctl.errors import ConfigError
from rtctl.obstacles import Box

_DIRS = np.array([c for c in itertools.product((-1, 0, 1), repeat=3) if any(c)], dtype=float)
_POLICIES = ("greedy", "multi", "boltzmann")
#: What an operator can hold: six buttons, or a twist (hil.bus.protocol.USER_INPUT: their frames).
INPUTS = ("buttons", "twist")
_SINGLE = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
#: Every button state (27, none included): the noisy pilot's random action.
_STATES = np.array(list(itertools.product((-1, 0, 1), repeat=3)), dtype=int)
#: The mode-switching user's modes: the axes each moves (x-y, then z).
_MODES = (np.array([True, True, False]), np.array([False, False, True]))
#: What the calibration changed (module doc), one item per change.
CALIBRATION = (
    "Perception noise is temporally correlated: an Ornstein-Uhlenbeck process with correlation "
    "time noise_tau_s = 1 s and the spec's marginal sd (the spec's white noise is "
    "noise_tau_s = 0). A misjudged position is a slowly drifting bias, not a fresh draw every "
    "0.1 s; white noise of up to 5 cm made the operator flick the x/y buttons all the way down.",
    "Its distance gain sigma_gain (kappa) is drawn from U(0.01, 0.03) per operator (default "
    "0.02) instead of the spec's proposal 0.05, which with the x2 depth factor is a 4-5 cm depth "
    "error at the start and made the operator wander +-5-10 cm in x.",
    "A slip happens when the operator presses a new button combination (slip_on_press), not at "
    "every re-decision while a button is simply held (every tick during the fine approach).",
    "The fine approach (half dead band, one-tick taps) starts within 3 dead bands of the aim "
    "point in 3-D (fine_3d), not in x-y only, which kept it on during the whole descent.",
    "The multi-axis share per trial, the spec's calibration knob rho (multi_prob), is drawn "
    "from U(0.4, 1.0) instead of U(0.2, 0.8).",
)
#: Uniform ranges of the per-participant draws, in draw order: multi_prob (before calibration),
#: sigma0 [m], deadband [m], p_slip, p_pause, z_last_prob.
_DRAW_RANGES = {
    "multi_prob": (0.2, 0.8),
    "sigma0": (0.003, 0.008),
    "deadband": (0.008, 0.016),
    "p_slip": (0.02, 0.08),
    "p_pause": (0.01, 0.05),
    "z_last_prob": (0.2, 0.8),
}

#: What :meth:`OperatorConfig.draw_uncalibrated` sets: the spec's proposals (module doc).
_UNCALIBRATED: dict = dict(sigma_gain=0.05, noise_tau_s=0.0, slip_on_press=False, fine_3d=False)


def _draw_spread(rng: np.random.Generator) -> dict:
    """The six per-participant draws of :data:`_DRAW_RANGES`, in order."""
    return {name: float(rng.uniform(a, b)) for name, (a, b) in _DRAW_RANGES.items()}


@dataclass(frozen=True)
class OperatorConfig:
    """One simulated participant's parameters (defaults: the spec's proposals, calibrated as the
    module doc says).

    Units: ``delay_ticks``, ``decide_every``, ``switch_latency`` in 0.1 s operator ticks;
    ``sigma0``, ``deadband``, ``aim_height`` in m; ``sigma_gain`` in m of noise sd per m of
    distance to the aim point; ``noise_tau_s`` [s] the noise's correlation time (0: white);
    ``p_slip``, ``p_pause`` per decision (a slip per new press when ``slip_on_press``).

    For the styles (all off by default): ``input`` "buttons" or "twist" (a continuous hand,
    ``twist`` its :class:`~hil.person.twist.TwistConfig`; no slips or policy); ``p_repeat``
    the probability per tick of repeating the last command (Reddy et al. 2018's laggy pilot);
    ``p_hesitate`` the probability per new press of first releasing everything for
    ``hesitate_ticks`` (lo, hi) ticks and re-aiming on a fresh look. The field's users
    (Reddy et al. 2018, Schaff and Walter 2020, Robot-TrajectronV3): ``p_random`` the
    probability per tick of a uniformly random one of the 27 button states instead of the
    decision (the noisy pilot); ``single_dof_ticks`` > 0: the button of the axis with the largest
    perceived error, held that many ticks (the single-DOF user); ``mode_ticks`` > 0: one mode at a
    time, x-y then z, switching every that many ticks from the trial's start, the decision
    restricted to the mode's axes (the mode-switching user).
    """

    policy: str = "greedy"
    multi_prob: float = 0.5
    delay_ticks: tuple[int, int] = (2, 3)
    decide_every: tuple[int, int] = (1, 2)
    sigma0: float = 0.005
    sigma_gain: float = 0.02
    depth_factor: float = 2.0
    axis_weights: tuple[float, float, float] = (1.0, 1.0, 0.7)
    z_last_prob: float = 0.5
    deadband: float = 0.012
    hysteresis: float = 1.5
    p_slip: float = 0.05
    p_pause: float = 0.03
    beta: float = 10.0
    aim_height: float = 0.07
    switch_fraction: tuple[float, float] | None = None
    switch_latency: tuple[int, int] = (2, 4)
    noise_tau_s: float = 1.0
    slip_on_press: bool = True
    fine_3d: bool = True
    input: str = "buttons"
    p_repeat: float = 0.0
    p_hesitate: float = 0.0
    hesitate_ticks: tuple[int, int] = (2, 6)
    p_random: float = 0.0
    single_dof_ticks: int = 0
    mode_ticks: int = 0
    twist: TwistConfig = TwistConfig()

    def __post_init__(self) -> None:
        lo, hi = self.hesitate_ticks
        ok = {
            "policy": (self.policy in _POLICIES, "greedy, multi or boltzmann"),
            "input": (self.input in INPUTS, "buttons or twist"),
            "p_repeat": (0.0 <= self.p_repeat < 1.0, "a probability in [0, 1)"),
            "p_hesitate": (0.0 <= self.p_hesitate < 1.0, "a probability in [0, 1)"),
            "hesitate_ticks": (1 <= lo <= hi, "ticks 1 <= lo <= hi"),
            "p_random": (0.0 <= self.p_random < 1.0, "a probability in [0, 1)"),
            "single_dof_ticks": (self.single_dof_ticks >= 0, "ticks >= 0 (0: off)"),
            "mode_ticks": (self.mode_ticks >= 0, "ticks >= 0 (0: off)"),
        }
        for name, (good, why) in ok.items():
            if not good:
                raise ConfigError(f"OperatorConfig.{name}={getattr(self, name)!r}; expected {why}")

    @staticmethod
    def draw(rng: np.random.Generator) -> OperatorConfig:
        """A random participant (the spread of §4.6: dead band, noise, slips, diagonals),
        calibrated (module doc). The first six draws are those of :meth:`draw_uncalibrated`, so a
        seed keeps its dead band, slip and pause rates."""
        u = _draw_spread(rng)
        u["multi_prob"] += 0.2  # U(0.4, 1.0)
        return OperatorConfig(**u, sigma_gain=float(rng.uniform(0.01, 0.03)))

    @staticmethod
    def draw_uncalibrated(rng: np.random.Generator) -> OperatorConfig:
        """The participant :meth:`draw` gave before the calibration (the spec's proposals:
        white noise with kappa = 0.05, a slip per decision, fine approach by x-y distance,
        multi_prob from U(0.2, 0.8)); kept to report the calibration's "before"."""
        return OperatorConfig(**_draw_spread(rng), **_UNCALIBRATED)


class Operator:
    """Call :meth:`reset` per trial, then :meth:`tick` every 0.1 s with the true grasp point.

    ``obstacles``: the boxes on the table, which the person steers over
    (:func:`hil.person.route.waypoint`: every decision aims at the waypoint instead of the aim
    point; none: an open table, decided exactly as before obstacles)."""

    def __init__(
        self, cfg: OperatorConfig = OperatorConfig(), obstacles: Sequence[Box] = ()
    ) -> None:
        self.cfg = cfg
        self.obstacles = tuple(obstacles)

    def reset(
        self,
        goal: np.ndarray,
        rng: np.random.Generator,
        start: np.ndarray,
        switch_to: np.ndarray | None = None,
    ) -> None:
        c = self.cfg
        self.rng = rng
        self.goal = np.asarray(goal, dtype=float)
        self.switch_to = None if switch_to is None else np.asarray(switch_to, dtype=float)
        self.delay = int(rng.integers(c.delay_ticks[0], c.delay_ticks[1] + 1))
        self.seen: deque[np.ndarray] = deque(maxlen=self.delay + 1)
        # AR(1) factor of the standardised perception noise per 0.1 s tick (0: white noise)
        self.noise_a = float(np.exp(-0.1 / c.noise_tau_s)) if c.noise_tau_s > 0 else 0.0
        self.noise_z = rng.standard_normal(3) if self.noise_a > 0 else np.zeros(3)
        self.multi = c.policy == "multi" or (c.policy == "greedy" and rng.random() < c.multi_prob)
        w = np.array(c.axis_weights)
        if rng.random() < c.z_last_prob:
            w[2] *= 0.5
        self.w = w
        # the command held now: int (3,) buttons, or a float (3,) twist [m/s] with input "twist"
        self.buttons = np.zeros(3, dtype=float if c.input == "twist" else int)
        self.axis: int | None = None
        self.hold = 0
        self.slip = 0
        self.pause = 0
        self.wait = 0
        self.k = 0
        self.switch_tick: int | None = None
        self.d0 = float(np.linalg.norm(self.aim(self.goal) - np.asarray(start)))
        self.switch_at = (
            float(rng.uniform(*c.switch_fraction))
            if (switch_to is not None and c.switch_fraction)
            else None
        )
        # the style mechanisms draw after everything above, and only when on
        self.hand = TwistHand(c.twist, rng) if c.input == "twist" else None
        self.hesitated = False

    def aim(self, goal: np.ndarray) -> np.ndarray:
        return np.array([goal[0], goal[1], self.cfg.aim_height])

    def _error(self, est: np.ndarray) -> np.ndarray:
        """What the person steers by: from the perceived grasp point ``est`` to the waypoint
        (over the obstacles, :func:`~hil.person.route.waypoint`; the aim on an open table)."""
        aim = self.aim(self.goal)
        return waypoint(est, aim, self.obstacles, self.cfg.deadband) - est

    def _perceive(self, p: np.ndarray) -> np.ndarray:
        c = self.cfg
        self.seen.append(np.asarray(p, dtype=float).copy())
        old = self.seen[0]
        sig = c.sigma0 + c.sigma_gain * float(np.linalg.norm(self.aim(self.goal) - old))
        s = np.array([sig * c.depth_factor, sig, sig])
        a = self.noise_a
        self.noise_z = a * self.noise_z + np.sqrt(1.0 - a * a) * self.rng.standard_normal(3)
        return old + s * self.noise_z

    def _release(self) -> np.ndarray:
        self.buttons = np.zeros(3, dtype=self.buttons.dtype)
        return self.buttons.copy()

    def tick(self, p: np.ndarray) -> np.ndarray:
        """The command for the next 0.1 s, given the true grasp point ``p (3,) [m]``: int
        ``(3,)`` buttons in {-1, 0, 1}, or a float ``(3,)`` twist [m/s] (``input="twist"``).
        A mode-switching user's command moves only the current mode's axes, whatever it
        holds, slips or repeats (its device maps the buttons onto the mode)."""
        out = self._tick(p)
        if self.cfg.mode_ticks > 0:
            mask = self._mode()
            out = np.where(mask, out, 0).astype(out.dtype)
            self.buttons = np.where(mask, self.buttons, 0).astype(self.buttons.dtype)
        return out

    def _mode(self) -> np.ndarray:
        """The axes the mode-switching user's current mode moves (``(3,)`` bool)."""
        return _MODES[((self.k - 1) // self.cfg.mode_ticks) % len(_MODES)]

    def _tick(self, p: np.ndarray) -> np.ndarray:
        c, rng = self.cfg, self.rng
        self.k += 1
        est = self._perceive(p)
        if self.switch_at is not None and self.switch_tick is None:
            travelled = self.d0 - float(np.linalg.norm(self.aim(self.goal) - np.asarray(p)))
            if travelled >= self.switch_at * self.d0:
                self.goal, self.switch_to = self.switch_to, None  # type: ignore[assignment]
                self.switch_tick = self.k
                self.wait = int(rng.integers(c.switch_latency[0], c.switch_latency[1] + 1))
        if self.wait > 0:
            self.wait -= 1
            return self.buttons.copy()
        if c.p_repeat > 0 and rng.random() < c.p_repeat:
            return self.buttons.copy()  # laggy: the last command once more
        if c.p_random > 0 and rng.random() < c.p_random:  # the noisy pilot: a random action
            return _STATES[int(rng.integers(len(_STATES)))].copy()  # this tick's only
        if c.single_dof_ticks > 0:
            return self._single_dof(self._error(est))
        if self.pause > 0:
            self.pause -= 1
            return self._release()
        if self.slip > 0:
            self.slip -= 1
            return self.buttons.copy()
        if self.hold > 0:
            self.hold -= 1
            return self.buttons.copy()
        self.hold = int(rng.integers(c.decide_every[0], c.decide_every[1] + 1)) - 1
        if rng.random() < c.p_pause:
            self.pause = int(rng.integers(1, 6)) - 1
            return self._release()
        if self.hand is not None:
            self.buttons = self.hand.push(self._error(est), c.deadband)
            return self.buttons.copy()
        if not c.slip_on_press and rng.random() < c.p_slip:
            self.slip = int(rng.geometric(0.5)) - 1
            self.buttons = _SINGLE[int(rng.integers(6))].copy()
            return self.buttons.copy()
        new = self._decide(self._error(est))
        pressing = new.any() and not np.array_equal(new, self.buttons)
        if c.p_hesitate > 0 and pressing and not self.hesitated and rng.random() < c.p_hesitate:
            lo, hi = c.hesitate_ticks  # let go, look again, then press on a fresh decision
            self.pause, self.hold, self.axis = int(rng.integers(lo, hi + 1)) - 1, 0, None
            self.hesitated = True
            return self._release()
        self.hesitated = False
        if c.slip_on_press and pressing:
            if rng.random() < c.p_slip:  # a new press hits a random button instead
                self.slip = int(rng.geometric(0.5)) - 1
                new = _SINGLE[int(rng.integers(6))].copy()
        self.buttons = new
        return self.buttons.copy()

    def _single_dof(self, e: np.ndarray) -> np.ndarray:
        """The single-DOF user: the axis of largest perceived error ``e (3,) [m]``, pressed
        toward it and held ``single_dof_ticks`` ticks; nothing within the dead band."""
        if self.hold > 0:
            self.hold -= 1
            return self.buttons.copy()
        self.hold = self.cfg.single_dof_ticks - 1
        best = int(np.argmax(np.abs(e)))
        self.buttons = np.zeros(3, dtype=int)
        if abs(e[best]) >= self.cfg.deadband:
            self.buttons[best] = int(np.sign(e[best]))
        return self.buttons.copy()

    def _decide(self, e: np.ndarray) -> np.ndarray:
        if self.cfg.mode_ticks > 0:  # the mode-switching user decides within its mode
            e = np.where(self._mode(), e, 0.0)
        return self._decide_all(e)

    def _decide_all(self, e: np.ndarray) -> np.ndarray:
        c = self.cfg
        near = float(np.linalg.norm(e if c.fine_3d else e[:2])) < 3 * c.deadband
        band = c.deadband / 2 if near else c.deadband
        if near:
            self.hold = 0  # fine approach: one-tick taps
        if c.policy == "boltzmann":
            n = float(np.linalg.norm(e))
            if n < band:
                return np.zeros(3, dtype=int)
            cos = _DIRS @ e / (np.linalg.norm(_DIRS, axis=1) * n)
            logits = c.beta * cos
            p = np.exp(logits - logits.max())
            return _DIRS[int(self.rng.choice(len(_DIRS), p=p / p.sum()))].astype(int)
        if self.multi:
            return np.where(np.abs(e) > band, np.sign(e), 0).astype(int)
        score = np.abs(e) * self.w
        best = int(np.argmax(score))
        if self.axis is not None and abs(e[self.axis]) >= band:
            if score[best] < c.hysteresis * score[self.axis]:
                best = self.axis
        if abs(e[best]) < band:
            self.axis = None
            return np.zeros(3, dtype=int)
        self.axis = best
        out = np.zeros(3, dtype=int)
        out[best] = int(np.sign(e[best]))
        return out
