"""What the live view takes off the control loop: one :class:`Snapshot` per offered frame.

:func:`take` runs on the control thread (from :meth:`hil.view.LiveView.offer`), so it only reads
attributes, and :func:`pack` copies the few small arrays into bytes for the view's process;
everything else (kinematics, the past path, serialisation) happens there. The arrays a snapshot
refers to are ones the loop replaces rather than writes into (the driver's last joint state,
the session's grasp point, the step record's arrays, the belief's prediction and its
covariances, the session's cubes): a later cycle never changes them.

It reads a lockstep rig (``hil.run``'s ``_Rig``: ``cfg``, ``driver``, ``robot``, ``session``,
``operator``, ``cycles``) by attribute, with a default for anything a rig may lack (a human
operator node has no simulated goal, a rig between trials no step record yet).
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

_NO_WEIGHTS = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Snapshot:
    """One control cycle as the view shows it (all frames: robot base).

    Attributes:
        t: bus time since the run started [s] (``cycles / rate_hz``).
        trial_t: time into the current trial [s].
        round, trial: the session's round and trial index; ``done``: the session is over.
        mode: the controller's mode (``"rt"``, ``"maxent"``, ``"teleop"``).
        robot_mode: the robot node's mode (a :data:`hil.bus.protocol.MODE_NAMES` index).
        q: ``(7,)`` [rad] the joint positions the driver last took (None before any).
        x: ``(3,)`` [m] the grasp point (the session's books).
        user: ``(3,)`` the input the driver stepped on (buttons in {-1, 0, 1} or a twist
            [m/s]); ``twist``: ``(3,)`` [m/s] the assisted velocity sent.
        status: the step's :class:`rtctl.controller.Status` value (-1: no step yet);
            ``fault``: its reason.
        goal_probs: ``(P,)`` the belief over the cubes present (``present`` order) or None.
        weights: ``(w_g, w_g', w_tr, w_tr')`` of the RT blend.
        prediction: ``(N, 3)`` [m] the most-likely trajectory, or None;
            ``prediction_cov``: ``(N, 3, 3)`` [m^2] its covariances, or None.
        cubes: ``(n, 3)`` [m] every cube of the scene; ``present``: those on the table.
        obstacles: ``(B, 2, 3)`` [m] the scene's boxes, lower and upper corners (``(0, 2, 3)``:
            an open table).
        goal, target: the cube the operator was told to reach and the one it aims at now
            (None: unknown, e.g. a person at the controls).
    """

    t: float
    trial_t: float
    round: int
    trial: int
    done: bool
    mode: str
    robot_mode: int
    q: np.ndarray | None
    x: np.ndarray | None
    user: np.ndarray | None
    twist: np.ndarray | None
    status: int
    fault: str | None
    goal_probs: np.ndarray | None
    weights: tuple[float, float, float, float]
    prediction: np.ndarray | None
    prediction_cov: np.ndarray | None
    cubes: np.ndarray
    present: tuple[int, ...]
    obstacles: np.ndarray
    goal: int | None
    target: int | None


def _index(v: Any) -> int | None:
    return None if v is None else int(v)


def _corners(boxes: Any) -> np.ndarray:
    """Boxes (:class:`rtctl.obstacles.Box`) as their corners ``(B, 2, 3)`` [m]."""
    return np.array([(b.lo, b.hi) for b in boxes], dtype=np.float64).reshape(-1, 2, 3)


def take(rig: Any) -> Snapshot:
    """A :class:`Snapshot` of ``rig`` now (module docstring); O(1), attribute reads only.

    Raises:
        AttributeError, TypeError, ValueError: ``rig`` is not a rig (the caller counts it).
    """
    cfg, session, driver = rig.cfg, rig.session, rig.driver
    rate = float(cfg.rate_hz)
    log = getattr(driver, "log", None)
    rec = log[-1] if log else None
    belief = getattr(getattr(driver, "ctl", None), "belief", None)
    op = getattr(rig, "operator", None)
    q = getattr(driver, "q", None)
    x = getattr(session, "x", None)
    w = None if rec is None else rec.weights
    return Snapshot(
        t=int(rig.cycles) / rate,
        trial_t=int(getattr(session, "k", 0)) / rate,
        round=int(getattr(session, "round", 0)),
        trial=int(getattr(session, "trial", 0)),
        done=bool(getattr(session, "done", False)),
        mode=str(cfg.mode),
        robot_mode=int(getattr(rig.robot, "mode", 0)),
        q=q,
        x=x,
        user=None if rec is None else rec.user,
        twist=None if rec is None else rec.twist,
        status=-1 if rec is None else int(rec.status),
        fault=None if rec is None else rec.fault,
        goal_probs=None if rec is None else rec.goal_probs,
        weights=_NO_WEIGHTS if w is None else (w.w_g, w.w_g_prime, w.w_tr, w.w_tr_prime),
        prediction=getattr(belief, "prediction", None),
        prediction_cov=getattr(belief, "prediction_cov", None),
        cubes=np.asarray(getattr(session, "cubes", cfg.cubes), dtype=np.float64),
        present=tuple(int(i) for i in getattr(session, "present", ())),
        obstacles=_corners(getattr(session, "obstacles", ())),
        goal=_index(getattr(op, "goal", None)),
        target=_index(getattr(op, "target", None)),
    )


_FIELDS = tuple(f.name for f in fields(Snapshot))
_ARRAYS = frozenset(("q", "x", "user", "twist", "goal_probs", "prediction", "prediction_cov"))
#: The scene's arrays, never None.
_TABLE = frozenset(("cubes", "obstacles"))


def pack(s: Snapshot) -> bytes:
    """``s`` as bytes for the view's process: its fields in order, each array as
    ``(dtype, shape, bytes)`` (pickling those is a few times cheaper than pickling arrays)."""
    vals: list[Any] = []
    for name in _FIELDS:
        v = getattr(s, name)
        if v is not None and (name in _ARRAYS or name in _TABLE):
            v = (v.dtype.str, v.shape, v.tobytes())
        vals.append(v)
    return pickle.dumps(tuple(vals), protocol=pickle.HIGHEST_PROTOCOL)


def unpack(data: bytes) -> Snapshot:
    """The :class:`Snapshot` that :func:`pack` made ``data`` of (read-only arrays).

    Raises:
        ValueError: ``data`` is not a packed snapshot.
    """
    try:
        vals = pickle.loads(data)
        if not isinstance(vals, tuple) or len(vals) != len(_FIELDS):
            raise ValueError("not a packed snapshot")
        kw = {}
        for name, v in zip(_FIELDS, vals, strict=True):
            if v is not None and (name in _ARRAYS or name in _TABLE):
                dtype, shape, raw = v
                v = np.frombuffer(raw, dtype=np.dtype(dtype)).reshape(shape)
            kw[name] = v
        return Snapshot(**kw)
    except Exception as e:
        raise ValueError(f"not a packed snapshot: {type(e).__name__}: {e}") from None
