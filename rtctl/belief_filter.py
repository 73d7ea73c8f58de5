"""A calibrated goal belief that accumulates evidence: a recursive Bayes filter (an HMM) over
the goals (issue 15, item 3).

The state is ``b (G,)``, normalised. While the user presses, once per model tick (0.1 s):

* **predict** with a switching hazard ``h`` (the user changes their mind to any other goal
  with probability ``h`` per tick): ``b'(g) = (1 - h) b(g) + h (1 - b(g)) / (G - 1)``;
* **update** with the user's commanded motion: ``log L_m(g) = beta cos(v_u, g - x) +
  beta_xy cos_xy(v_u, g - x)`` (the 3-D angle and the angle in the table plane between the
  command and the direction to the goal; a von Mises-Fisher-like, MaxEnt-like term that is
  available from the first tick and does not need the buttons to point at the goal), times
  ``repeat`` in [0, 1] when the command is the one of the previous tick: a held button is one
  decision, not a new independent observation every 0.1 s;

and when a new RT prediction takes effect (mode ``"rt"``, the user pressing on the latest
tick), its goal map ``scores (G,)`` normalised to ``q`` with an outlier floor ``eps``:
``log L_rt(g) = alpha log((q_g + eps) / (1 + G eps))``. Each term is raised to its
exponent, so the update is a log-linear pooling whose weights are fitted, not assumed
(``python -m studies.belief`` fits them by the log score of the true goal on tuning trials).

The arithmetic is a few dozen flops on ``(G,)`` arrays (:func:`predict`, :func:`pool`,
:func:`motion_loglik`, :func:`map_loglik`), the same functions the study's replay uses. The
model work stays RT's: :class:`FilterBelief` wraps the mode's own staged
:class:`rtctl.belief.RTBelief` (its encoder, decoder parts and goal inference, one bounded
share per step) and reads each goal map the step it takes effect; it makes no model call of its
own. A lone goal is certain. Deterministic: no clock, no random numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from rtctl.errors import ConfigError

if TYPE_CHECKING:
    from rtctl.history import HistoryBuffer

_TINY = 1e-12


@dataclass(frozen=True)
class BeliefFilterConfig:
    """Parameters of :class:`FilterBelief` (module doc).

    The defaults were fitted by ``python -m studies.belief`` (``results/studies/study_belief.json``,
    ``calibration.variants.filter``): the maximum mean log score of the true goal over every
    tick of its tuning trials (seeds 5000-5007 on the paper, cluttered and random tables with
    six-button, continuous, noisy and switching operators; disjoint from every evaluation
    seed). The fit all but drops RT's grid map (``alpha`` ~ 0.008: with today's model the
    maps add little to the motion, see the study) and discounts a held command to about half.

    Attributes:
        alpha: exponent of the RT goal map's likelihood (0: motion only).
        beta: exponent of the 3-D cosine between the command and the direction to a goal.
        beta_xy: exponent of that cosine in the table plane (x-y).
        hazard: probability per pressed tick that the user switches to another goal.
        outlier: outlier mass per goal mixed into the normalised goal map.
        repeat: weight of the motion evidence on a tick whose command equals the previous
            tick's (1: every tick counts as new).
    """

    # fitted by `python -m studies.belief` (tuning seeds 5000-5007; see the docstring)
    alpha: float = 0.008416
    beta: float = 0.9925
    beta_xy: float = 0.3432
    hazard: float = 0.008712
    outlier: float = 1.195e-06
    repeat: float = 0.518
    #: Which goal map is the RT evidence: ``"grid"`` (the table-plane map of the predicted
    #: trajectory, :mod:`rtctl.goals`) or ``"learned"`` (a goal-aware model's own posterior
    #: over the goals, :attr:`rtctl.belief.RTBelief.learned`; the grid map where the model
    #: has none).
    evidence: str = "grid"

    def __post_init__(self) -> None:
        if self.evidence not in ("grid", "learned"):
            raise ConfigError(
                f"BeliefFilterConfig.evidence={self.evidence!r}; expected 'grid' or 'learned'"
            )
        for name in ("alpha", "beta", "beta_xy"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"BeliefFilterConfig.{name}={v}; expected a finite >= 0")
        if not 0 <= self.hazard < 1:
            raise ConfigError(f"BeliefFilterConfig.hazard={self.hazard}; expected 0 <= h < 1")
        if not (math.isfinite(self.outlier) and self.outlier > 0):
            raise ConfigError(f"BeliefFilterConfig.outlier={self.outlier}; expected a finite > 0")
        if not 0 <= self.repeat <= 1:
            raise ConfigError(f"BeliefFilterConfig.repeat={self.repeat}; expected 0 <= r <= 1")


# The arithmetic is on (G,) vectors of a few goals, where numpy's per-call cost (1-8 us a call
# on this VM, most of it on a step that follows a sleep) is far more than the flops: each
# function works on Python floats (the ``_..._list`` ones, which FilterBelief.step calls) and
# its array form below wraps it, so the filter and the studies' replays share every bit.


def _predict_list(b: list[float], h: float) -> list[float]:
    G = len(b)
    if G < 2 or h == 0:
        return b
    k, s = 1.0 - h, h / (G - 1)
    return [k * p + s * (1.0 - p) for p in b]


def _pool_list(b: list[float], loglik: list[float]) -> list[float] | None:
    """:func:`pool` on floats; None: keep ``b``."""
    if any(v != v for v in loglik):  # NaN: no information (numpy's max would be NaN)
        return None
    top = max(loglik)
    if not math.isfinite(top):
        return None
    w = [p * math.exp(v - top) for p, v in zip(b, loglik, strict=True)]
    s = sum(w)
    return [v / s for v in w] if math.isfinite(s) and s > 0 else None


def _cosines_list(
    x: list[float], v: list[float], goals: list[list[float]]
) -> tuple[list[float], list[float]]:
    x0, x1, x2 = x
    v0, v1, v2 = v
    u3 = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    uxy = math.sqrt(v0 * v0 + v1 * v1)
    c3: list[float] = []
    cxy: list[float] = []
    for g0, g1, g2 in goals:
        d0, d1, d2 = g0 - x0, g1 - x1, g2 - x2
        nxy2 = d0 * d0 + d1 * d1
        dxy = d0 * v0 + d1 * v1
        c3.append(
            (dxy + d2 * v2) / max(math.sqrt(nxy2 + d2 * d2) * u3, _TINY) if u3 > _TINY else 0.0
        )
        cxy.append(dxy / max(math.sqrt(nxy2) * uxy, _TINY) if uxy > _TINY else 0.0)
    return c3, cxy


def _motion_list(
    x: list[float], v: list[float], goals: list[list[float]], cfg: BeliefFilterConfig,
    weight: float = 1.0,
) -> list[float]:  # fmt: skip
    c3, cxy = _cosines_list(x, v, goals)
    b3, bxy = cfg.beta, cfg.beta_xy
    return [weight * (b3 * a + bxy * c) for a, c in zip(c3, cxy, strict=True)]


def _map_list(scores: list[float], alpha: float, outlier: float) -> list[float]:
    G = len(scores)
    tot = sum(scores)
    q = [s / tot for s in scores] if math.isfinite(tot) and tot > 0 else [1.0 / G] * G
    den = 1.0 + G * outlier
    return [alpha * math.log((p + outlier) / den) for p in q]


def predict(b: np.ndarray, h: float) -> np.ndarray:
    """The hazard's prediction step: ``(1 - h) b + h (1 - b) / (G - 1)`` (a lone goal: ``b``)."""
    if b.shape[-1] < 2 or h == 0:
        return b
    return np.array(_predict_list(np.asarray(b, np.float64).tolist(), h))


def pool(b: np.ndarray, loglik: np.ndarray) -> np.ndarray:
    """Bayes' rule: ``b * exp(loglik)``, normalised (shifted by the max, so never overflows; a
    non-finite or all-zero product keeps ``b``)."""
    out = _pool_list(np.asarray(b, np.float64).tolist(), np.asarray(loglik, np.float64).tolist())
    return b if out is None else np.array(out)


def cosines(x: np.ndarray, v_u: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cos3, cos_xy)``, each ``(G,)``: the cosine between the command ``v_u (3,)`` and the
    direction from ``x (3,)`` [m] to each goal ``(G, 3)`` [m], in 3-D and in the x-y plane
    (0 where a direction has no length)."""
    c3, cxy = _cosines_list(
        np.asarray(x, np.float64).tolist(),
        np.asarray(v_u, np.float64).tolist(),
        np.asarray(goals, np.float64).reshape(-1, 3).tolist(),
    )
    return np.array(c3), np.array(cxy)


def motion_loglik(
    x: np.ndarray, v_u: np.ndarray, goals: np.ndarray, cfg: BeliefFilterConfig
) -> np.ndarray:
    """The commanded motion's log-likelihood per goal ``(G,)`` (up to a constant)."""
    g = np.asarray(goals, np.float64).reshape(-1, 3).tolist()
    xl, vl = np.asarray(x, np.float64).tolist(), np.asarray(v_u, np.float64).tolist()
    return np.array(_motion_list(xl, vl, g, cfg))


def map_loglik(scores: np.ndarray, alpha: float, outlier: float) -> np.ndarray:
    """A goal map's tempered log-likelihood ``(G,)``: ``alpha log((q + eps) / (1 + G eps))``,
    ``q`` the scores normalised (uniform when they sum to 0 or are not finite)."""
    return np.array(_map_list(np.asarray(scores, np.float64).tolist(), alpha, outlier))


class ModelBelief(Protocol):
    """What :class:`FilterBelief` reads of the model belief it wraps: the whole interface of
    :class:`rtctl.belief.RTBelief` that the filter and the controller use through it (a
    protocol, so this module does not import the belief it is wrapped around)."""

    probs: np.ndarray | None
    prediction: np.ndarray | None
    prediction_cov: np.ndarray | None
    n_pred: int
    #: What the step did of the prediction work; goal maps that took effect; the last map's
    #: probabilities and the model's own goal posterior (``None`` for a model without one).
    work: str
    effects: int
    map_probs: np.ndarray | None
    learned: np.ndarray | None

    @property
    def pipeline_steps(self) -> int: ...
    @property
    def decode_parts(self) -> int: ...
    @property
    def worker(self) -> Any: ...

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None: ...
    def set_goals(self, goals: np.ndarray) -> None: ...
    def step(
        self, x: np.ndarray, v_u: np.ndarray, active: bool, tick: bool, sampled: bool,
        history: HistoryBuffer,
    ) -> None: ...  # fmt: skip
    def close(self) -> None: ...


class FilterBelief:
    """The recursive Bayes filter as a :class:`rtctl.belief.GoalBelief` (module doc).

    ``inner``: the mode's own RT belief (:class:`rtctl.belief.RTBelief`), whose staged
    prediction keeps running (its most-likely trajectory and point count feed the RT law) and
    whose goal maps are this filter's RT evidence; ``None``: a motion-only filter (no model).
    ``probs`` is normalised; it starts uniform (a lone goal: ``[1]``).
    """

    def __init__(
        self, cfg: BeliefFilterConfig, goals: np.ndarray, inner: ModelBelief | None = None
    ) -> None:
        self.cfg = cfg
        self.inner = inner
        self.prediction: np.ndarray | None = None
        self.prediction_cov: np.ndarray | None = None  # the inner belief's (rtctl.belief)
        self.n_pred = 0
        self.updates = 0  # filter updates since the last reset (motion and map)
        self.reset(np.zeros(3), goals)

    def reset(self, x0: np.ndarray, goals: np.ndarray) -> None:
        if self.inner is not None:
            self.inner.reset(x0, goals)
        self._restart(goals)

    @property
    def work(self) -> str:
        """What this step did of the inner belief's prediction work (``RTBelief.work``)."""
        return "" if self.inner is None else self.inner.work

    @property
    def pipeline_steps(self) -> int | None:
        return None if self.inner is None else self.inner.pipeline_steps

    @property
    def decode_parts(self) -> int:
        return 0 if self.inner is None else self.inner.decode_parts

    @property
    def worker(self) -> Any:
        """The inner belief's prediction process (``split="worker"``) or None."""
        return None if self.inner is None else self.inner.worker

    def close(self) -> None:
        if self.inner is not None:
            self.inner.close()

    def set_goals(self, goals: np.ndarray) -> None:
        if self.inner is not None:
            self.inner.set_goals(goals)
        self._restart(goals)

    def _restart(self, goals: np.ndarray) -> None:
        self.goals = np.asarray(goals, dtype=np.float64).reshape(-1, 3)
        n = len(self.goals)
        self.probs: np.ndarray | None = np.full(n, 1.0 / n) if n else None
        self._effects = self._inner_effects()
        self._pressed = False
        self._last_v: list[float] | None = None
        self._goal_list = self.goals.tolist()
        self.updates = 0
        self._sync()

    def _inner_effects(self) -> int:
        return 0 if self.inner is None else self.inner.effects

    def _sync(self) -> None:
        if self.inner is not None:
            self.prediction, self.n_pred = self.inner.prediction, self.inner.n_pred
            self.prediction_cov = self.inner.prediction_cov

    def step(
        self, x: np.ndarray, v_u: np.ndarray, active: bool, tick: bool, sampled: bool,
        history: HistoryBuffer,
    ) -> None:  # fmt: skip
        cfg, b = self.cfg, self.probs
        if tick:  # in floats: a few goals (the module's functions, their list forms)
            self._pressed = active
            vl = v_u.tolist()
            held = vl == self._last_v
            self._last_v = vl
            if active and b is not None and len(b) > 1:
                w = cfg.repeat if held else 1.0
                ll = _motion_list(x.tolist(), vl, self._goal_list, cfg, w)
                out = _pool_list(_predict_list(b.tolist(), cfg.hazard), ll)
                if out is not None:
                    b = np.array(out)
                self.updates += 1
        if self.inner is not None:
            self.inner.step(x, v_u, active, tick, sampled, history)
            effects = self._inner_effects()
            if effects != self._effects:  # a new goal map took effect on this step
                self._effects = effects
                scores = self.inner.map_probs  # the goal map's (its estimate unpacked or not)
                learned = self.inner.learned
                if cfg.evidence == "learned" and learned is not None:
                    scores = learned
                assert scores is not None  # a map took effect, so it has probabilities
                if self._pressed and cfg.alpha > 0 and b is not None and len(b) > 1:
                    ll = _map_list(scores.tolist(), cfg.alpha, cfg.outlier)
                    out = _pool_list(b.tolist(), ll)
                    if out is not None:
                        b = np.array(out)
                    self.updates += 1
            self._sync()
        self.probs = b
