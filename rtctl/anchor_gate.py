"""The anchor's learned gate: a gain per window and path instead of one per input regime.

One gain per input regime (:class:`rtctl.anchor.PhysicsAnchor`) cannot tell a press about to
turn from one held on: it lets the model's bend through on both or on neither. The gate reads
more of what the runtime has when the path is decoded, and gives each decoded path its own
gain, a logistic function of standardised features:

    g = sigmoid(w . (x - mean) / scale + bias),    path = cv + g (model - cv).

The features (:data:`FEATURES`), from the history the model reads (its frames with the input
frame, :func:`rtctl.features.input_frame`) and from the decoded path against constant velocity:

* the input regime (rest, steady, changing; :func:`rtctl.anchor.regimes`), the present speed
  [m/s], the present input per axis (its magnitude), how many times the input changed in the
  history and how many frames ago it last did (the history's length when it did not), whether
  the velocity agrees with the input's direction (cosine) and the input's size;
* how far the model's path departs from constant velocity (mean distance [m] and its square),
  whether it ends in the same direction (cosine of the two end displacements), by how much
  further it ends [m], and the ratio of the two end displacements.

The weights are fitted on data kept for tuning by ``rtctl anchor --gate`` (on the blended
path's own ADE: :func:`export.anchor_fit.fit_gate`) and travel in the graph's anchor. Where no
input is known (``unknown``), the regime's gain is used as before: the gate never sees those.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rtctl.errors import ConfigError
from rtctl.features import HORIZON, MODEL_DT, STATE_DIM

#: The gate's features, in the order of its weights (module docstring).
HISTORY_FEATURES = (
    "rest", "steady", "changing", "speed", "input_x", "input_y", "input_z", "changes",
    "frames_since_change", "no_change", "heading_agreement", "input_size",
)  # fmt: skip
PATH_FEATURES = ("gap", "gap_squared", "end_cosine", "end_excess", "end_ratio")
FEATURES = HISTORY_FEATURES + PATH_FEATURES
#: The regimes the one-hot features mark (:data:`rtctl.anchor.REGIMES` 1, 2, 3).
_KNOWN_REGIMES = np.array([1, 2, 3])


@dataclass(frozen=True)
class AnchorGate:
    """The gate's standardisation and weights, one per :data:`FEATURES` entry.

    Attributes:
        mean, scale: each feature's standardisation (``scale > 0``).
        weights: the logistic weights on the standardised features.
        bias: the logistic bias.
        features: the feature names the weights belong to (:data:`FEATURES`; a gate made for
            other features is refused).
    """

    mean: tuple[float, ...]
    scale: tuple[float, ...]
    weights: tuple[float, ...]
    bias: float
    features: tuple[str, ...] = FEATURES

    def __post_init__(self) -> None:
        if tuple(self.features) != FEATURES:
            raise ConfigError(
                f"AnchorGate.features={list(self.features)}; this rtctl reads {list(FEATURES)}"
            )
        object.__setattr__(self, "features", FEATURES)
        for name in ("mean", "scale", "weights"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != len(FEATURES) or not np.all(np.isfinite(v)):
                raise ConfigError(
                    f"AnchorGate.{name}: {len(v)} values; expected {len(FEATURES)} finite ones"
                )
            object.__setattr__(self, name, v)
        if min(self.scale) <= 0.0:
            raise ConfigError(f"AnchorGate.scale: {min(self.scale)!r}; expected values > 0")
        if not np.isfinite(self.bias):
            raise ConfigError(f"AnchorGate.bias={self.bias!r}; expected a finite number")
        object.__setattr__(self, "bias", float(self.bias))

    @cached_property
    def _linear(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The logistic's argument as ``history @ a + path @ b + c`` (the standardisation
        folded into the weights, read-only)."""
        w = np.asarray(self.weights) / np.asarray(self.scale)
        c = self.bias - float(np.asarray(self.mean) @ w)
        a, b = w[: len(HISTORY_FEATURES)].copy(), w[len(HISTORY_FEATURES) :].copy()
        a.flags.writeable = b.flags.writeable = False
        return a, b, c

    def gain(self, history: np.ndarray, path: np.ndarray) -> np.ndarray:
        """``(B, S)`` gains in (0, 1) from the rows' :func:`history_features` ``(B, 12)`` and
        their paths' :func:`path_features` ``(B, S, 5)``."""
        a, b, c = self._linear
        z = (history @ a)[:, None] + path @ b + c
        return 0.5 * (1.0 + np.tanh(0.5 * z))  # the logistic, without overflow


def history_features(states: np.ndarray, regime: np.ndarray) -> np.ndarray:
    """``(B, 12)`` the :data:`HISTORY_FEATURES` of model histories ``states (B, H, C)``
    (``C >= 13``: the states and the input frame; NaN rows are left padding) with their
    ``regime (B,)`` (:func:`rtctl.anchor.regimes`)."""
    s = np.asarray(states, dtype=np.float64)
    u = s[..., STATE_DIM : STATE_DIM + 3]
    valid = ~np.isnan(s[..., 0])
    now, v = u[:, -1], s[:, -1, 3:6]
    step = (np.abs(u[:, 1:] - u[:, :-1]).sum(axis=2) > 1e-6) & valid[:, 1:] & valid[:, :-1]
    frames = step.shape[1]
    out = np.empty((len(s), len(HISTORY_FEATURES)))
    out[:, 0:3] = regime[:, None] == _KNOWN_REGIMES
    out[:, 3] = speed = np.sqrt((v * v).sum(1))
    out[:, 4:7] = np.abs(now)
    out[:, 7] = step.sum(axis=1)
    last = np.argmax(step[:, ::-1], axis=1)  # frames since the latest change, if any
    out[:, 8] = since = np.where(step.any(axis=1), last, frames)
    out[:, 9] = since == frames
    out[:, 11] = size = np.sqrt((now * now).sum(1))
    out[:, 10] = (v * now).sum(1) / np.maximum(speed * size, 1e-9)
    return out


def path_features(
    positions: np.ndarray, origin: np.ndarray, velocity: np.ndarray, dt: float = MODEL_DT
) -> np.ndarray:
    """``(B, S, 5)`` the :data:`PATH_FEATURES` of decoded ``positions (B, S, T, 3)`` [m]
    against constant velocity from ``origin (B, 3)`` [m] at ``velocity (B, 3)`` [m/s], over
    the model's horizon (the first :data:`rtctl.features.HORIZON` steps, the windows the gate is
    fitted on, however far a graph decodes)."""
    p = positions[:, :, :HORIZON]
    T = p.shape[2]
    t = dt * np.arange(1, T + 1)[:, None]
    cv = origin[:, None, None, :] + velocity[:, None, None, :] * t
    r = p - cv
    gap = np.sqrt((r * r).sum(-1)).mean(axis=-1)
    dm = p[:, :, -1] - origin[:, None]
    dc = (velocity * (dt * T))[:, None]
    nm, nc = np.sqrt((dm * dm).sum(-1)), np.sqrt((dc * dc).sum(-1))
    out = np.empty((*p.shape[:2], len(PATH_FEATURES)))
    out[..., 0] = gap
    out[..., 1] = gap * gap
    out[..., 2] = (dm * dc).sum(-1) / np.maximum(nm * nc, 1e-9)
    out[..., 3] = nm - nc
    out[..., 4] = nm / np.maximum(nc, 1e-3)
    return out
