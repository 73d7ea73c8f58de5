"""Evaluation windows of the RT protocol (docs/sources.md#protocol), numpy only.

Each test trajectory is decimated to 10 Hz (phase 0), turned into states with
:func:`rtctl.features.state_sequence` on the whole sequence, and cut into non-overlapping
20-frame chunks. In a chunk, the present index ``t`` splits history ``frames [t-8, t)`` (the
last one is "now") from the future ``frames [t, t+12)``. ``t = 8`` is the main protocol;
``t in {3..7}`` gives shorter histories (left-padded).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from rtctl.config import ControllerConfig
from rtctl.data import TrajectorySet
from rtctl.features import (
    GOAL_SLOTS,
    HISTORY,
    HORIZON,
    INPUT_DIM,
    MODEL_DT,
    STATE_DIM,
    decimate,
    input_sequence,
    state_sequence,
)
from rtctl.vocab import OPERATOR_STYLES as _STYLES
from rtctl.vocab import TWIST_STYLES

CHUNK = 20
#: Channels of a window frame: the state ``[p, v, a]`` (0:9), the operator's input frame
#: (9:13), the goal candidates (13:37, :data:`~rtctl.features.GOAL_SLOTS` positions [m],
#: base frame, NaN = empty slot; the same in every frame of a window) and, last
#: (:data:`GOAL_LABEL`), the candidate the operator aims at in that frame (-1: unknown) -- a
#: training target (``loss.goal_ce``), which no model reads as an input.
FRAME_DIM = STATE_DIM + INPUT_DIM + 3 * GOAL_SLOTS + 1
#: The goal-label channel of a frame.
GOAL_LABEL = FRAME_DIM - 1
_DEFAULT_V_MAX = next(f.default for f in fields(ControllerConfig) if f.name == "v_max")
_TWIST_CODES = tuple(_STYLES.index(s) for s in TWIST_STYLES)


def input_frames(ts: TrajectorySet, i: int, v_max: float | None = None) -> np.ndarray:
    """Input frames ``(T_i, 4)`` of trajectory ``i`` at the source rate
    (:func:`rtctl.features.input_sequence` of its ``user`` field; a twist for the styles in
    :data:`rtctl.vocab.TWIST_STYLES`, buttons otherwise), or zeros ("input unknown") when the
    set has no ``user`` field (the MMC data). ``v_max`` [m/s]: the generating controller's
    (default :class:`rtctl.ControllerConfig`'s, which the operator generator uses)."""
    lo, hi = int(ts.offsets[i]), int(ts.offsets[i + 1])
    if "user" not in ts.extras:
        return np.zeros((hi - lo, INPUT_DIM))
    vm = _DEFAULT_V_MAX if v_max is None else v_max
    twist = "style" in ts.extras and int(ts.extras["style"][i]) in _TWIST_CODES
    return input_sequence(ts.extras["user"][lo:hi], vm, buttons=not twist)


def goal_slots(ts: TrajectorySet, i: int) -> np.ndarray:
    """The goal candidates ``(3 * GOAL_SLOTS,)`` [m] of trajectory ``i``: its ``cubes`` (the
    cubes on the table, the controller's goals), NaN-padded; all NaN without a ``cubes``
    field (the MMC data)."""
    out = np.full((GOAL_SLOTS, 3), np.nan)
    if "cubes" in ts.extras:
        c = np.asarray(ts.extras["cubes"][i], dtype=np.float64).reshape(-1, 3)
        c = c[np.isfinite(c[:, 0])]
        if len(c) > GOAL_SLOTS:
            raise ValueError(f"trajectory {i} has {len(c)} cubes; windows carry {GOAL_SLOTS}")
        out[: len(c)] = c
    return out.reshape(-1)


def goal_labels(ts: TrajectorySet, i: int) -> np.ndarray:
    """``(T_i,)`` the row of ``cubes`` trajectory ``i`` aims at, per source tick: its
    ``goal_index``, then ``switch_goal`` from ``switch_tick`` on; -1 without those fields."""
    lo, hi = int(ts.offsets[i]), int(ts.offsets[i + 1])
    out = np.full(hi - lo, -1.0)
    e = ts.extras
    if "goal_index" in e and "cubes" in e:
        out[:] = float(e["goal_index"][i])
        if "switch_tick" in e and int(e["switch_tick"][i]) >= 0:
            out[int(e["switch_tick"][i]) :] = float(e["switch_goal"][i])
    return out


def window_goals(history: np.ndarray) -> np.ndarray:
    """The goal candidates ``(B, GOAL_SLOTS, 3)`` [m] (NaN = empty slot) of windows
    ``history (B, 8, 38)``, read from their present frame: what a goal-aware
    :meth:`rtctl.Predictor.encode_states` takes as ``goals``."""
    lo = STATE_DIM + INPUT_DIM
    return history[:, -1, lo : lo + 3 * GOAL_SLOTS].reshape(len(history), GOAL_SLOTS, 3)


def trajectory_frames(ts: TrajectorySet, i: int, phase: int = 0) -> np.ndarray:
    """Model-rate frames ``(L, 38)`` of trajectory ``i`` at ``phase`` (:data:`FRAME_DIM`):
    the states of :func:`rtctl.features.state_sequence` on the decimated positions, the input
    frames (:func:`input_frames`) of the same ticks, the goal candidates (:func:`goal_slots`)
    and the goal labels (:func:`goal_labels`)."""
    s = state_sequence(decimate(ts.positions(i), ts.frequency_hz, phase=phase))
    u = decimate(input_frames(ts, i), ts.frequency_hz, phase=phase)
    g = np.broadcast_to(goal_slots(ts, i), (s.shape[0], 3 * GOAL_SLOTS))
    lab = decimate(goal_labels(ts, i)[:, None], ts.frequency_hz, phase=phase)
    return np.concatenate((s, u, g, lab), axis=1)


@dataclass(frozen=True)
class Windows:
    """A batch of evaluation windows.

    Attributes:
        history: ``(B, 8, 38)`` frames (:data:`FRAME_DIM`): states ``[p, v, a]`` (SI), the
            operator's input frame (:func:`rtctl.features.input_frame`; zeros where no input
            is known) and the goal candidates, left-padded with NaN. Models and baselines read
            ``[..., :9]``; a model trained with ``RTConfig.user_input`` also the input, one
            with ``goal_input`` the candidates.
        n_history: ``(B,)`` valid history frames (3..8).
        future: ``(B, 12, 3)`` true future positions [m].
        traj: ``(B,)`` index of the source trajectory.
        frame: ``(B,)`` 10 Hz frame of the present ("now", the last history frame) in the
            trajectory's phase-0 sequence (:func:`chunk_windows`), or ``None`` when unknown.
    """

    history: np.ndarray
    n_history: np.ndarray
    future: np.ndarray
    traj: np.ndarray
    frame: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.history.shape[0])

    @property
    def present(self) -> np.ndarray:
        """``(B, 9)`` state of the last history frame."""
        return self.history[:, -1, :STATE_DIM]

    def take(self, idx: np.ndarray) -> Windows:
        """The windows at ``idx``."""
        frame = None if self.frame is None else self.frame[idx]
        return Windows(
            self.history[idx], self.n_history[idx], self.future[idx], self.traj[idx], frame
        )


def concat_windows(parts: list[Windows]) -> Windows:
    """The windows of ``parts`` one after another (``frame`` kept only if every part has it)."""
    frames = [w.frame for w in parts]
    frame = None if any(f is None for f in frames) else np.concatenate(frames)  # type: ignore[arg-type]
    return Windows(
        history=np.concatenate([w.history for w in parts]),
        n_history=np.concatenate([w.n_history for w in parts]),
        future=np.concatenate([w.future for w in parts]),
        traj=np.concatenate([w.traj for w in parts]),
        frame=frame,
    )


def chunk_windows(ts: TrajectorySet, present: int = 8) -> Windows:
    """All 20-frame chunks of every trajectory with present index ``present`` (3..8)."""
    if not 3 <= present <= HISTORY:
        raise ValueError(f"present index {present} outside 3..{HISTORY}")
    hist, fut, idx, frame = [], [], [], []
    for i in range(len(ts)):
        s = trajectory_frames(ts, i)
        for c in range(s.shape[0] // CHUNK):
            chunk = s[c * CHUNK : (c + 1) * CHUNK]
            h = np.full((HISTORY, FRAME_DIM), np.nan)
            h[HISTORY - present :] = chunk[:present]
            hist.append(h)
            fut.append(chunk[present : present + HORIZON, :3])
            idx.append(i)
            frame.append(c * CHUNK + present - 1)
    n = len(hist)
    return Windows(
        history=np.asarray(hist).reshape(n, HISTORY, FRAME_DIM),
        n_history=np.full(n, present, dtype=np.int64),
        future=np.asarray(fut).reshape(n, HORIZON, 3),
        traj=np.asarray(idx, dtype=np.int64),
        frame=np.asarray(frame, dtype=np.int64),
    )


def constant_input(ts: TrajectorySet, w: Windows) -> np.ndarray:
    """``(B,)`` bool: the windows of :func:`chunk_windows` over ``ts`` whose recorded ``user``
    input is the same at every tick of the prediction horizon.

    The horizon's motion, from the present frame to the last future frame (1.2 s), is driven
    by the inputs held at the source-rate ticks ``[now, last)``: 24 ticks at 20 Hz, from the
    present frame's tick up to the tick before the last future frame's. A window is constant
    when all of them are equal (exactly, per component). Needs ``ts.extras["user"]`` and
    ``w.frame``."""
    if "user" not in ts.extras or w.frame is None:
        raise ValueError("constant_input needs operator data (a 'user' field) and chunk windows")
    stride = round(MODEL_DT * ts.frequency_hz)
    first = ts.offsets[w.traj] + w.frame * stride  # the present frame's tick, phase 0
    rows = first[:, None] + np.arange(HORIZON * stride)[None, :]
    u = ts.extras["user"][rows]  # (B, 24, 3)
    return np.all(u == u[:, :1], axis=(1, 2))


def ade_fde(pred: np.ndarray, future: np.ndarray) -> tuple[float, float]:
    """Mean ADE and FDE [m] of predictions ``(B, 12, 3)`` (or ``(B, S, 12, 3)``: best of S,
    minimised separately for ADE and FDE, as the authors do)."""
    err = np.linalg.norm(pred - (future[:, None] if pred.ndim == 4 else future), axis=-1)
    if pred.ndim == 4:
        return float(err.mean(-1).min(-1).mean()), float(err[..., -1].min(-1).mean())
    return float(err.mean(-1).mean()), float(err[:, -1].mean())
