"""The physics anchor: how far a learned path may depart from constant velocity.

A most-likely trajectory under uncertainty is a hedge: where the person *may* turn, the model
bends toward the turn, and it pays that bend wherever no turn comes (a steady press held on, a
person at rest reading an instruction). The anchor keeps physics as the default and lets the
model's departure from it through by a gain fitted on held-aside data:

    path = cv + g (model - cv),    cv_t = p_now + v_now * t,

with ``p_now``, ``v_now`` the present frame's position [m] and backward-difference velocity
[m/s] (the paper's constant-velocity baseline) and ``g`` in [0, 1] chosen per *input regime*,
read from the history the model already sees (its input frames, :func:`rtctl.features.input_frame`):

* ``unknown``: no input known (a graph without the input, a replayed path, the MMC data);
* ``rest``: the input is zero over the whole history and the grasp point is at rest;
* ``steady``: the same non-zero input over the whole history;
* ``changing``: anything else (a press begun, changed or released within the history).

``g = 1`` everywhere is the model itself (:data:`IDENTITY`, what a graph without an anchor
runs); ``g = 0`` is constant velocity. :func:`fit_gains` picks each regime's gain in closed form:
the least-squares blend of the two on windows set aside for tuning, so on those windows the
anchored path's squared error is never above the better of the two, regime by regime. The gains
travel in the exported file's metadata (``rtctl anchor``), so every consumer of the graph (the
controller, ``rtctl evaluate``, the studies) runs the same anchored path.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields, replace
from functools import cache, cached_property

import numpy as np

from rtctl.anchor_gate import AnchorGate, history_features, path_features
from rtctl.errors import ConfigError
from rtctl.features import INPUT_DIM, MODEL_DT, STATE_DIM

#: The input regimes, in the order :func:`regimes` numbers them.
REGIMES = ("unknown", "rest", "steady", "changing")
#: The ONNX metadata key that carries an anchor (:meth:`PhysicsAnchor.to_json`).
METADATA_KEY = "rtctl.anchor"


@dataclass(frozen=True)
class PhysicsAnchor:
    """Per-regime gains on the model's departure from constant velocity (module docstring).

    Attributes:
        unknown, rest, steady, changing: the gain ``g`` in [0, 1] of each regime
            (:data:`REGIMES`); 1 = the model's path, 0 = constant velocity.
        rest_speed: below this present speed [m/s] (and with zero input over the history)
            the grasp point counts as at rest.
        fitted_on: where the gains came from (a data path and split), for the record.
        gate: the learned gate (:mod:`rtctl.anchor_gate`): where the input is known, each
            decoded path's gain is the gate's, not its regime's; ``None``: the regime gains.
    """

    unknown: float = 1.0
    rest: float = 1.0
    steady: float = 1.0
    changing: float = 1.0
    rest_speed: float = 0.01
    fitted_on: str = ""
    gate: AnchorGate | None = None

    def __post_init__(self) -> None:
        if isinstance(self.gate, dict):  # as read back from JSON
            try:
                gate = AnchorGate(**self.gate)
            except TypeError as exc:
                raise ConfigError(f"PhysicsAnchor.gate: {exc}") from exc
            object.__setattr__(self, "gate", gate)
        elif self.gate is not None and not isinstance(self.gate, AnchorGate):
            raise ConfigError(
                f"PhysicsAnchor.gate is {type(self.gate).__name__}; expected an AnchorGate"
            )
        for name in REGIMES:
            g = getattr(self, name)
            if not (isinstance(g, int | float) and 0.0 <= float(g) <= 1.0):
                raise ConfigError(f"PhysicsAnchor.{name}={g!r}; expected a gain in [0, 1]")
        if not (np.isfinite(self.rest_speed) and self.rest_speed >= 0.0):
            raise ConfigError(
                f"PhysicsAnchor.rest_speed={self.rest_speed!r}; expected a speed >= 0 [m/s]"
            )

    @cached_property
    def gains(self) -> np.ndarray:
        """``(4,)`` the gains in :data:`REGIMES` order (read-only)."""
        g = np.array([float(getattr(self, n)) for n in REGIMES])
        g.flags.writeable = False
        return g

    @property
    def is_identity(self) -> bool:
        """Every gain 1 and no gate: the model's own path."""
        return self.gate is None and bool(np.all(self.gains == 1.0))

    def without_gate(self) -> PhysicsAnchor:
        """This anchor with its regime gains alone (itself where it has no gate)."""
        return self if self.gate is None else replace(self, gate=None)

    def to_json(self) -> str:
        d = asdict(self)
        if d["gate"] is None:  # an anchor without a gate reads as it did before gates
            del d["gate"]
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str, source: str = "anchor") -> PhysicsAnchor:
        """The anchor of :meth:`to_json`'s text; :class:`ConfigError` naming ``source`` and
        the field when it is not one."""
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{source}: {METADATA_KEY} is not JSON ({exc.msg})") from exc
        if not isinstance(raw, dict):
            raise ConfigError(
                f"{source}: {METADATA_KEY} is {type(raw).__name__}; expected an object"
            )
        known = {f.name for f in fields(cls)}
        extra = sorted(set(raw) - known)
        if extra:
            raise ConfigError(f"{source}: {METADATA_KEY} has unknown field(s) {extra}")
        try:
            return cls(**raw)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from exc

    def rows(self, states: np.ndarray) -> AnchorRows:
        """The anchor of each history in ``states (B, history, C)`` (model frames, SI, with
        the input frames where the model reads them): its present position and velocity and
        its regime's gain (:func:`regimes`) and, with a :attr:`gate`, what the gate reads of
        the history."""
        s = np.asarray(states, dtype=np.float64)
        reg = regimes(s, self.rest_speed)
        rows = AnchorRows(s[:, -1, :3].copy(), s[:, -1, 3:6].copy(), self.gains[reg])
        if self.gate is None:
            return rows
        known = reg > 0
        feats = history_features(s, reg) if known.any() else np.zeros((len(s), 12))
        return replace(rows, gate=self.gate, history=feats, known=known)


@dataclass(frozen=True)
class AnchorRows:
    """The anchor of ``B`` encoded histories: ``origin (B, 3)`` [m] and ``velocity (B, 3)``
    [m/s], the present frame's (the constant-velocity path's start), and ``gain (B,)``; with a
    learned ``gate``, its ``history`` features ``(B, 12)`` and where the input is ``known
    (B,)`` (the rows the gate decides)."""

    origin: np.ndarray
    velocity: np.ndarray
    gain: np.ndarray
    gate: AnchorGate | None = None
    history: np.ndarray | None = None
    known: np.ndarray | None = None

    def row(self, i: int) -> AnchorRows:
        """History ``i`` alone."""
        r = slice(i, i + 1)
        if self.gate is None or self.history is None or self.known is None:
            return AnchorRows(self.origin[r], self.velocity[r], self.gain[r])
        return AnchorRows(
            self.origin[r], self.velocity[r], self.gain[r], self.gate, self.history[r],
            self.known[r],
        )  # fmt: skip

    def apply(self, positions: np.ndarray, dt: float = MODEL_DT) -> np.ndarray:
        """Decoded ``positions (B, S, T, 3)`` [m], anchored (:func:`anchor_positions`): each
        row with its regime's gain, or, with a gate, each path where the input is known with
        the gate's gain for that path."""
        if self.gate is None or self.history is None or self.known is None:
            return anchor_positions(positions, self.origin, self.velocity, self.gain, dt)
        p = np.asarray(positions, dtype=np.float64)
        g = np.broadcast_to(self.gain[:, None], p.shape[:2])
        if self.known.any():
            learned = self.gate.gain(self.history, path_features(p, self.origin, self.velocity, dt))
            g = np.where(self.known[:, None], learned, g)
        cv = constant_velocity(self.origin, self.velocity, p.shape[2], dt)[:, None]
        out = p + (1.0 - g)[..., None, None] * (cv - p)
        return out.astype(positions.dtype, copy=False)


#: The model's own path (every gain 1).
IDENTITY = PhysicsAnchor()


def regimes(states: np.ndarray, rest_speed: float = IDENTITY.rest_speed) -> np.ndarray:
    """``(B,)`` int: the input regime (index into :data:`REGIMES`) of each history in
    ``states (B, history, C)``: model frames, ``[p, v, a]`` (9 channels, SI) and, with
    ``C >= 13``, the input frame (:func:`rtctl.features.input_frame`: the commanded velocity
    over ``v_max`` and 1 = known); NaN rows are left padding. Fewer than 13 channels, or the
    present frame's input not known: ``unknown``."""
    s = np.asarray(states, dtype=np.float64)
    if s.shape[-1] < STATE_DIM + INPUT_DIM:
        return np.zeros(s.shape[0], dtype=np.int64)
    u = s[..., STATE_DIM : STATE_DIM + 3]
    now = u[:, -1]
    # padding rows are NaN (never equal), so compare only the valid rows
    same = ((u == now[:, None]) | np.isnan(s[..., :1])).all(axis=(1, 2))
    zero = ~now.any(axis=-1)
    v = s[:, -1, 3:6]
    still = np.einsum("ij,ij->i", v, v) < rest_speed * rest_speed
    regime = np.where(same & zero & still, 1, np.where(same & ~zero, 2, 3))
    return np.where(s[:, -1, STATE_DIM + 3] == 1.0, regime, 0)


def constant_velocity(origin: np.ndarray, velocity: np.ndarray, steps: int, dt: float = MODEL_DT):
    """``(B, steps, 3)`` [m]: ``origin (B, 3)`` [m] moved at ``velocity (B, 3)`` [m/s] for
    ``dt, 2 dt, ...``."""
    return origin[:, None, :] + velocity[:, None, :] * _times(steps, dt)


@cache
def _times(steps: int, dt: float) -> np.ndarray:
    """``(1, steps, 1)`` [s]: ``dt, 2 dt, ...`` (read-only, made once per ``(steps, dt)``)."""
    t = (dt * np.arange(1, steps + 1))[None, :, None]
    t.flags.writeable = False
    return t


def anchor_positions(
    positions: np.ndarray, origin: np.ndarray, velocity: np.ndarray, gains: np.ndarray,
    dt: float = MODEL_DT,
) -> np.ndarray:  # fmt: skip
    """The anchored paths ``(B, S, T, 3)`` [m] of the decoded ``positions (B, S, T, 3)``:
    ``cv + g (positions - cv)`` per row with ``gains (B,)``, the constant-velocity path from
    ``origin (B, 3)`` [m] at ``velocity (B, 3)`` [m/s], computed as ``positions + (1 - g)
    (cv - positions)``, so rows with ``g = 1`` keep their values bit for bit."""
    g = np.asarray(gains, dtype=np.float64)
    if (g == 1.0).all():
        return positions
    cv = constant_velocity(origin, velocity, positions.shape[2], dt)[:, None]
    out = positions + (1.0 - g)[:, None, None, None] * (cv - positions)
    return out.astype(positions.dtype, copy=False)


def fit_gains(
    model: np.ndarray,
    cv: np.ndarray,
    future: np.ndarray,
    regime: np.ndarray,
    weight: np.ndarray | None = None,
) -> dict[str, dict[str, float]]:
    """Each regime's least-squares gain: ``g = clip(sum w <d, e> / sum w |d|^2, 0, 1)`` over
    its windows, ``d = model - cv``, ``e = future - cv`` (every step and axis), from the
    model's most-likely paths ``model (B, T, 3)``, the constant-velocity paths ``cv (B, T, 3)``
    and the true ``future (B, T, 3)`` [m], each window weighted by ``weight (B,)`` (default
    1). A regime with no windows keeps ``g = 1``.

    Returns per regime ``{"gain", "windows", "mse_model", "mse_cv", "mse_anchored"}`` (the
    weighted mean squared position error [m^2] on those windows)."""
    d = (model - cv).reshape(len(model), -1)
    e = (future - cv).reshape(len(model), -1)
    w = np.ones(len(model)) if weight is None else np.asarray(weight, dtype=np.float64)
    out: dict[str, dict[str, float]] = {}
    for k, name in enumerate(REGIMES):
        m = regime == k
        n = int(m.sum())
        if n == 0:
            out[name] = {"gain": 1.0, "windows": 0}
            continue
        wm = w[m][:, None]
        dd, de = float((wm * d[m] ** 2).sum()), float((wm * d[m] * e[m]).sum())
        g = 1.0 if dd == 0.0 else float(np.clip(de / dd, 0.0, 1.0))
        out[name] = {
            "gain": g,
            "windows": n,
            "mse_model": _mse(e[m] - d[m], wm),
            "mse_cv": _mse(e[m], wm),
            "mse_anchored": _mse(e[m] - g * d[m], wm),
        }
    return out


def _mse(r: np.ndarray, w: np.ndarray) -> float:
    """The ``w (B, 1)``-weighted mean of ``r (B, D)`` squared."""
    return float((w * r**2).sum() / (float(w.sum()) * r.shape[1]))
