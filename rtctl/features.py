"""The model facts (its step, history and horizon) and the one function that turns positions into
what the RT model sees.

Every other module reads the model's dt, history length and horizon from here; the predictor
checks an exported file's metadata against them.

Training windows (``export``) and the runtime history buffer (``rtctl.Controller``) both call
:func:`state_sequence`, so train-time and run-time features cannot drift apart (the
Trajectron++ derivative bug, docs/sources.md#bugs).

Conventions (docs/sources.md#protocol, the authors' preprocessing):

* data arrive at 20 Hz; the model runs at 10 Hz: every second tick (phase 0 or 1);
* velocity is the backward difference ``(p[k] - p[k-1]) / dt`` with ``v[0] := v[1]``;
  acceleration is the same operation on velocity, so ``a[0] = a[1] = 0`` for any sequence;
* the state of frame k is ``[p, v, a]``, 9 values, SI units (m, m/s, m/s^2).
"""

from __future__ import annotations

import numpy as np

from rtctl.errors import ConfigError

#: Model time step [s] (10 Hz).
MODEL_DT = 0.1
#: Frames of history the model reads.
HISTORY = 8
#: Predicted frames (1.2 s).
HORIZON = 12
#: Fewest past positions a prediction needs (the paper's minimum history of 3 frames).
MIN_HISTORY = 3
#: Positions a runtime history keeps: the model's frames plus the 2 their derivatives need.
HISTORY_KEPT = HISTORY + 2


def steps_per_tick(rate_hz: float) -> int:
    """Control steps per model step (``MODEL_DT``) at ``rate_hz``; raises :class:`ConfigError`
    unless ``rate_hz * MODEL_DT`` is a whole number >= 1."""
    steps = rate_hz * MODEL_DT
    n = round(steps) if np.isfinite(steps) else 0
    if n < 1 or abs(steps - n) > 1e-9:
        raise ConfigError(
            f"rate {rate_hz} Hz: rate x {MODEL_DT} s must be a whole number of steps >= 1"
        )
    return n


def decimate(
    positions: np.ndarray, source_hz: float, phase: int = 0, model_dt: float = MODEL_DT
) -> np.ndarray:
    """Rows ``phase, phase + s, ...`` of ``positions (T, 3)``, ``s = model_dt * source_hz``."""
    stride = round(model_dt * source_hz)
    if stride < 1 or abs(stride - model_dt * source_hz) > 1e-9:
        raise ConfigError(f"cannot decimate {source_hz} Hz to a {model_dt} s step evenly")
    if not 0 <= phase < stride:
        raise ConfigError(f"phase {phase} outside [0, {stride})")
    return positions[phase::stride]


def backward_diff(x: np.ndarray, dt: float = MODEL_DT) -> np.ndarray:
    """Backward difference along axis 0 of ``x (T, D)``, first row copied from the second.

    A single frame gives zeros.
    """
    d = np.zeros_like(x)
    if x.shape[0] >= 2:
        d[1:] = (x[1:] - x[:-1]) / dt
        d[0] = d[1]
    return d


def state_sequence(positions: np.ndarray, dt: float = MODEL_DT) -> np.ndarray:
    """States ``(T, 9)``, ``[p [m], v [m/s], a [m/s^2]]``, of positions ``(T, 3) [m]``."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ConfigError(f"positions have shape {p.shape}, expected (T, 3)")
    v = backward_diff(p, dt)
    a = backward_diff(v, dt)
    return np.concatenate((p, v, a), axis=1)


def history_states(tail: np.ndarray, history: int = HISTORY, dt: float = MODEL_DT) -> np.ndarray:
    """Model history ``(history, 9)`` from the most recent positions ``tail (n, 3) [m]``.

    ``tail`` holds the last ``n`` positions at the model rate, oldest first, the present last.
    With ``n >= history + 2`` the derivatives of the oldest kept frame need no start-of-sequence
    convention; with fewer, ``tail`` must be the whole sequence so far (its start is the
    trajectory's start). Either way the result equals the training window of the same present
    index (tests/export/test_features.py), left-padded with NaN when ``n < history``.
    """
    tail = np.asarray(tail, dtype=np.float64)
    s = state_sequence(tail[-(history + 2) :], dt)[-history:]
    out = np.full((history, 9), np.nan)
    out[history - s.shape[0] :] = s
    return out


#: Channels of a state frame ``[p, v, a]``.
STATE_DIM = 9
#: Channels of an input frame: the commanded velocity over ``v_max`` (3) and 1 = input known.
INPUT_DIM = 4


def input_frame(command: np.ndarray, v_max: float, buttons: bool) -> np.ndarray:
    """The input frame ``(4,)`` of one operator input, as the controller commands it.

    ``command (3,)``: six-button state in ``{-1, 0, 1}`` (``buttons``) or a twist [m/s], base
    frame. The first three channels are the commanded velocity over ``v_max`` (the controller's
    user velocity, :func:`rtctl.assist.user_velocity`, scaled by the twist's speed as
    :meth:`rtctl.Controller.step` scales it): a unit vector for any pressed buttons, length
    ``min(|twist|, v_max) / v_max`` for a twist, zero at rest. The fourth is 1: the input is
    known (a frame of zeros is "input unknown", e.g. the MMC data, which has no operator).
    """
    return input_sequence(np.asarray(command, dtype=np.float64)[None], v_max, buttons)[0]


def input_sequence(user: np.ndarray, v_max: float, buttons: bool) -> np.ndarray:
    """Input frames ``(T, 4)`` of recorded inputs ``user (T, 3)`` (:func:`input_frame` per row)."""
    u = np.asarray(user, dtype=np.float64)
    if u.ndim != 2 or u.shape[1] != 3:
        raise ConfigError(f"user inputs have shape {u.shape}, expected (T, 3)")
    n = np.sqrt(np.einsum("ij,ij->i", u, u))
    scale = np.ones_like(n) if buttons else np.minimum(n, v_max) / v_max
    out = np.zeros((u.shape[0], INPUT_DIM))
    moving = n > 0
    out[moving, :3] = u[moving] * (scale[moving] / n[moving])[:, None]
    out[:, 3] = 1.0
    return out


#: Goal candidates a training window carries (the HIL's Scene frame carries 8 cubes); the
#: exported graph reads any number.
GOAL_SLOTS = 8
