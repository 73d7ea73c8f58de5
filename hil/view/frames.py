"""The view's frames: a :class:`~hil.view.snapshot.Snapshot` made into what the page draws.

Runs in the view's process (:mod:`hil.view.worker`), never in the control loop's: the arm's link
positions from the joint angles (:class:`rtctl.kinematics.PandaKinematics`, its own Pinocchio
workspace), the gripper's fingers, the grasp point's past path in the current trial, the
prediction's 1-sigma ellipses in the two projections the page draws (top-down x-y and side x-z),
and the JSON of it all.

A frame (one JSON object, lengths in [m], times in [s], robot base frame)::

    seq, t, trial_t, round, trial, done, mode, robot_mode, status, fault,
    links (L, 3), gripper (4, 3), x (3,), path (M, 3),
    prediction (N, 3), ell_xy (N, 3), ell_xz (N, 3)   # ellipse: semi-axes a >= b, angle [rad]
    cubes (n, 3), present [i...], probs (n,) (0 for a cube not on the table),
    obstacles (B, 2, 3)   # each box's lower and upper corner
    weights {w_g, w_g_prime, w_tr, w_tr_prime}, user (3,), twist (3,), goal, target, keys [...]
"""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.bus.protocol import MODE_NAMES
from hil.view.snapshot import Snapshot

#: The arm's chain as the page draws it: link origins from the base to the hand, then the
#: grasp point (``rtctl.kinematics.EE_FRAME``).
CHAIN = (
    "panda_link0",
    "panda_link1",
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link6",
    "panda_link7",
    "panda_link8",
    "panda_hand",
    "rtctl_ee",
)
#: The open gripper in the hand frame [m]: left tip, left base, right base, right tip.
FINGERS = np.array(
    [[0.0, 0.04, 0.112], [0.0, 0.04, 0.058], [0.0, -0.04, 0.058], [0.0, -0.04, 0.112]]
)
_STATUS = ("OK", "IDLE", "FAULT", "HOLD")
_DIGITS = 4  # 0.1 mm


@dataclass(frozen=True)
class FrameConfig:
    """How a frame is made: the past path keeps a point every ``path_step`` [m] (at most
    ``path_points`` of them, oldest dropped) and restarts with each trial or after a jump of
    ``path_jump`` [m] (the arm homed)."""

    path_step: float = 0.003
    path_points: int = 1000  # 3 m at 3 mm: a whole 40 s trial at 0.1 m/s, frames under ~30 kB
    path_jump: float = 0.15


def _finite(v: Any) -> Any:
    """Nested lists with every non-finite float as None (JSON has no NaN)."""
    if isinstance(v, list):
        return [_finite(u) for u in v]
    return v if v == v and v not in (float("inf"), float("-inf")) else None


def _r(a: Any) -> Any:
    """``a`` as nested lists of floats rounded to 0.1 mm (None stays None, NaN becomes None)."""
    if a is None:
        return None
    a = np.round(np.asarray(a, dtype=np.float64), _DIGITS)
    return a.tolist() if np.isfinite(a).all() else _finite(a.tolist())


def ellipses(cov: np.ndarray, axes: tuple[int, int]) -> np.ndarray:
    """The 1-sigma ellipses of the covariances ``cov (N, 3, 3)`` [m^2] projected on the base
    frame's ``axes`` (e.g. ``(0, 1)``: x-y): ``(N, 3)`` rows ``(a, b, angle)``, semi-axes
    ``a >= b`` [m] and the angle [rad] of ``a`` from the first axis towards the second."""
    i, j = axes
    c = cov[:, [i, j]][:, :, [i, j]]
    c = 0.5 * (c + np.swapaxes(c, 1, 2))
    vals, vecs = np.linalg.eigh(c)  # ascending
    vals = np.sqrt(np.clip(vals, 0.0, None))
    angle = np.arctan2(vecs[:, 1, 1], vecs[:, 0, 1])
    return np.stack([vals[:, 1], vals[:, 0], angle], axis=1)


class FrameBuilder:
    """Snapshots into frames (module docstring); one per view (it owns a Pinocchio workspace
    and the past path). The kinematics are built on the first frame."""

    def __init__(self, cfg: FrameConfig = FrameConfig()) -> None:
        self.cfg = cfg
        self._kin: Any = None
        self._ids: list[int] = []
        self._hand = 0
        self._path: deque[np.ndarray] = deque(maxlen=cfg.path_points)
        self._trial: tuple[int, int] | None = None

    def _kinematics(self):
        if self._kin is None:
            from rtctl.kinematics import PandaKinematics

            self._kin = PandaKinematics()
            m = self._kin.model
            self._ids = [m.getFrameId(n) for n in CHAIN]
            self._hand = m.getFrameId("panda_hand")
        return self._kin

    def arm(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The chain's points ``(L, 3)`` and the gripper's ``(4, 3)`` [m] for ``q (7,)`` [rad]."""
        import pinocchio as pin

        kin = self._kinematics()
        pin.framesForwardKinematics(kin.model, kin.data, np.asarray(q, dtype=np.float64))
        oMf = kin.data.oMf
        links = np.array([oMf[i].translation for i in self._ids])
        hand = oMf[self._hand]
        return links, hand.translation + FINGERS @ hand.rotation.T

    def _track(self, s: Snapshot) -> None:
        """The past path: a point per ``path_step`` travelled, afresh with each trial."""
        key = (s.round, s.trial)
        if key != self._trial:
            self._trial = key
            self._path.clear()
        if s.x is None:
            return
        if self._path:
            d = float(np.linalg.norm(s.x - self._path[-1]))
            if d > self.cfg.path_jump:
                self._path.clear()
            elif d < self.cfg.path_step:
                return
        self._path.append(s.x)

    def frame(self, s: Snapshot, seq: int, keys: tuple[str, ...] = ()) -> dict:
        """The frame of snapshot ``s`` (module docstring); ``keys``: the browser keys down."""
        self._track(s)
        links = gripper = None
        if s.q is not None and np.isfinite(s.q).all():
            links, gripper = self.arm(s.q)
        n = len(s.cubes)
        probs = np.zeros(n)
        if s.goal_probs is not None:
            m = min(len(s.present), len(s.goal_probs))
            probs[list(s.present[:m])] = s.goal_probs[:m]
        pred, cov = s.prediction, s.prediction_cov
        ell_xy = ell_xz = None
        if pred is not None and cov is not None and len(cov) == len(pred):
            ell_xy, ell_xz = ellipses(cov, (0, 1)), ellipses(cov, (0, 2))
        w = [float(v) if np.isfinite(v) else 0.0 for v in s.weights]
        return {
            "seq": seq,
            "t": round(s.t, 3),
            "trial_t": round(s.trial_t, 3),
            "round": s.round,
            "trial": s.trial,
            "done": s.done,
            "mode": s.mode,
            "robot_mode": MODE_NAMES[s.robot_mode] if 0 <= s.robot_mode < 6 else "?",
            "status": _STATUS[s.status] if 0 <= s.status < 4 else "-",
            "fault": s.fault,
            "links": _r(links),
            "gripper": _r(gripper),
            "x": _r(s.x),
            "path": _r(np.array(self._path)) if self._path else [],
            "prediction": _r(pred),
            "ell_xy": _r(ell_xy),
            "ell_xz": _r(ell_xz),
            "cubes": _r(s.cubes),
            "present": list(s.present),
            "obstacles": _r(s.obstacles),
            "probs": _r(probs),
            "weights": {
                "w_g": round(w[0], 4),
                "w_g_prime": round(w[1], 4),
                "w_tr": round(w[2], 4),
                "w_tr_prime": round(w[3], 4),
            },
            "user": _r(s.user),
            "twist": _r(s.twist),
            "goal": s.goal,
            "target": s.target,
            "keys": list(keys),
        }

    def encode(self, s: Snapshot, seq: int, keys: tuple[str, ...] = ()) -> bytes:
        """:meth:`frame` as compact JSON bytes (one line: an SSE ``data:`` field)."""
        return json.dumps(self.frame(s, seq, keys), separators=(",", ":"), allow_nan=False).encode()
