"""Haviland & Corke's purely reactive manipulability-maximising controller (MMC), as the
Traj100k generator ran it.

Every control tick solves one QP over ``x = [dq (7) [rad/s]; slack (6)]``::

    minimise    1/2 x^T Q x + c^T x,   Q = diag(lam * I7, 1/eps * I6),   c = [-dw/dq; 0]
    subject to  J_ee(q) dq + slack = v              (EE-frame twist, v = k * e)
                joint-limit velocity damper rows    (active within rho_i of a limit)
                |dq| <= dq_max,  |slack| <= slack_bound

``e`` is the pose error in the end-effector frame: the translation of ``T_e^-1 T_target`` and
its zyx roll-pitch-yaw angles. ``eps = sum|e_t| + sum|e_rpy| * pi/180``: the generator
multiplies radians by pi/180 there (a unit slip, spec rt-model §1), so ``eps`` is effectively the
translation error; :attr:`MMCConfig.rpy_unit_slip` keeps that behaviour by default.

Source: docs/sources.md#data step 4 and docs/sources.md#mmc (arXiv 2002.11901).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from ctypes import c_int
from dataclasses import dataclass
from typing import NamedTuple

import daqp
import numpy as np
import qpsolvers

from rtctl.errors import ConfigError
from rtctl.kinematics import PandaKinematics, Pose, manipulability_gradient
from rtctl.limits import PANDA, PandaLimits

#: QP backends. ``"daqp"`` calls the daqp wheel directly (the fastest, measured in
#: benchmarks/datagen_throughput.py); the ``qpsolvers:`` ones go through qpsolvers.
SOLVERS = ("daqp", "qpsolvers:daqp", "qpsolvers:quadprog", "qpsolvers:proxqp")


@dataclass(frozen=True)
class MMCConfig:
    """MMC settings; the defaults are the generator's.

    Attributes:
        gain: proportional gain ``k`` on all six error components [1/s].
        joint_velocity_weight: ``lam``, weight of ``dq`` in the cost (generator 0.1; the
            roboticstoolbox example uses 0.01).
        damper_influence: ``rho_i`` [rad], distance to a limit at which the damper engages.
        damper_stop: ``rho_s`` [rad], distance at which the joint must stop.
        damper_gain: ``eta`` of the damper.
        slack_bound: bound on each slack component.
        rpy_unit_slip: reproduce the generator's ``rpy * pi/180`` inside ``eps``.
        solver: a backend from :data:`SOLVERS`.
    """

    gain: float = 1.0
    joint_velocity_weight: float = 0.1
    damper_influence: float = 0.9
    damper_stop: float = 0.05
    damper_gain: float = 1.0
    slack_bound: float = 10.0
    rpy_unit_slip: bool = True
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ConfigError(f"MMCConfig.solver={self.solver!r}; expected one of {SOLVERS}")
        if not 0.0 <= self.damper_stop < self.damper_influence:
            raise ConfigError(
                f"MMCConfig: need 0 <= damper_stop ({self.damper_stop}) < damper_influence "
                f"({self.damper_influence})"
            )
        if self.joint_velocity_weight <= 0 or self.slack_bound <= 0 or self.gain <= 0:
            raise ConfigError("MMCConfig: gain, joint_velocity_weight and slack_bound must be > 0")


def rpy_zyx(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (spatialmath ``tr2rpy``)."""
    (r00, r01, _), (r10, r11, _), (r20, r21, r22) = R.tolist()
    pitch = math.atan2(-r20, math.hypot(r00, r10))
    if abs(abs(pitch) - math.pi / 2) < 1e-9:  # gimbal lock: roll absorbed into yaw
        return np.array([0.0, pitch, math.atan2(-r01, r11)])
    return np.array([math.atan2(r21, r22), pitch, math.atan2(r10, r00)])


def pose_error(current: Pose, target: Pose) -> np.ndarray:
    """Pose error ``(6,)`` in the current EE frame.

    ``[t [m]; rpy [rad]]`` of ``T_e^-1 T_target`` (roboticstoolbox ``p_servo``, method "rpy").
    """
    Rt = current.rotation.T
    return np.concatenate(
        (Rt @ (target.position - current.position), rpy_zyx(Rt @ target.rotation))
    )


class MMCSolution(NamedTuple):
    """One MMC tick.

    Attributes:
        dq: joint velocity command ``(7,) [rad/s]``.
        slack: slack ``(6,)``, the part of the twist the arm does not follow.
        error: pose error ``(6,)`` (see :func:`pose_error`).
        eps: the error scalar in the slack weight.
        ok: the QP solver reported success (``dq`` is zero otherwise).
    """

    dq: np.ndarray
    slack: np.ndarray
    error: np.ndarray
    eps: float
    ok: bool


class MMC:
    """The MMC QP for the Panda's grasp point.

    Args:
        kinematics: the robot model; its grasp frame is the controlled end effector.
        config: see :class:`MMCConfig`.
        limits: joint position and velocity limits (FCI values, no margin, as the generator).
    """

    def __init__(
        self,
        kinematics: PandaKinematics,
        config: MMCConfig | None = None,
        limits: PandaLimits = PANDA,
    ) -> None:
        self.kin = kinematics
        self.config = config or MMCConfig()
        self.limits = limits
        n = kinematics.nq
        c = self.config
        self._lb = np.concatenate((-limits.joint.dq_max, -np.full(6, c.slack_bound)))
        self._ub = np.concatenate((limits.joint.dq_max, np.full(6, c.slack_bound)))
        self._P = np.zeros((n + 6, n + 6))
        self._P[np.arange(n), np.arange(n)] = c.joint_velocity_weight
        self._A = np.zeros((6, n + 6))
        self._A[:, n:] = np.eye(6)
        self._c = np.zeros(n + 6)
        self._P_slack_diag = np.einsum("ii->i", self._P)[n:]  # a writable view
        self._sense_eq = np.zeros(n + 12, dtype=c_int)
        self._sense_eq[-6:] = 5
        self._no_rows = np.full(0, -1e30)

    def _eps(self, e: np.ndarray) -> float:
        a = np.abs(e).tolist()
        rot = a[3] + a[4] + a[5]
        return a[0] + a[1] + a[2] + (rot * math.pi / 180 if self.config.rpy_unit_slip else rot)

    def damper(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint-limit velocity damper ``G dq <= h`` for the joints near a limit.

        Returns ``G (m, 7)`` and ``h (m,)`` with ``m`` the number of joints within ``rho_i`` of
        a limit: ``dq_i <= eta ((q_max - q) - rho_s) / (rho_i - rho_s)`` near the upper limit and
        the mirror image near the lower one (roboticstoolbox ``joint_velocity_damper``; when both
        apply, the upper one wins, as there).
        """
        c = self.config
        hi = self.limits.joint.q_max - q
        lo = q - self.limits.joint.q_min
        up = hi <= c.damper_influence
        down = (lo <= c.damper_influence) & ~up
        idx = np.flatnonzero(up | down)
        G = np.zeros((idx.shape[0], q.shape[0] + 6))
        if idx.shape[0] == 0:
            return G, np.zeros(0)
        sign = np.where(up[idx], 1.0, -1.0)
        G[np.arange(idx.shape[0]), idx] = sign
        dist = np.where(up[idx], hi[idx], lo[idx])
        scale = c.damper_gain / (c.damper_influence - c.damper_stop)
        return G, scale * (dist - c.damper_stop)

    def solve(
        self,
        q: np.ndarray,
        target: Pose,
        perturb: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> MMCSolution:
        """Solve one tick.

        Args:
            q: joint positions ``(7,) [rad]``.
            target: desired grasp-point pose, base frame.
            perturb: optional map applied to the desired EE-frame twist ``v = k e (6,)`` before
                the QP (the generator's velocity noise); ``eps`` still uses the clean error.
        """
        n = self.kin.nq
        pose, J_base, J_ee = self.kin.jacobians(q)
        e = pose_error(pose, target)
        eps = self._eps(e)
        v = self.config.gain * e
        if perturb is not None:
            v = perturb(v)
        P = self._P
        self._P_slack_diag[:] = 1.0 / max(eps, 1e-12)
        c = self._c
        c[:n] = -manipulability_gradient(J_base)
        A = self._A
        A[:, :n] = J_ee
        G, h = self.damper(q)
        x = self._qp(P, c, G, h, A, v)
        if x is None:
            return MMCSolution(np.zeros(n), np.zeros(6), e, eps, False)
        return MMCSolution(x[:n], x[n:], e, eps, True)

    def solve_twist(self, q: np.ndarray, twist_ee: np.ndarray, eps: float) -> MMCSolution:
        """One QP for a given end-effector-frame twist ``(6,)`` (no pose target); ``eps`` sets
        the slack weight ``1 / eps`` (the generator's L1 pose error; use the twist's size)."""
        n = self.kin.nq
        pose, J_base, J_ee = self.kin.jacobians(q)
        self._P_slack_diag[:] = 1.0 / max(eps, 1e-12)
        self._c[:n] = -manipulability_gradient(J_base)
        self._A[:, :n] = J_ee
        G, h = self.damper(q)
        x = self._qp(self._P, self._c, G, h, self._A, np.asarray(twist_ee, dtype=np.float64))
        if x is None:
            return MMCSolution(np.zeros(n), np.zeros(6), np.zeros(6), eps, False)
        return MMCSolution(x[:n], x[n:], np.zeros(6), eps, True)

    def _qp(
        self,
        P: np.ndarray,
        c: np.ndarray,
        G: np.ndarray,
        h: np.ndarray,
        A: np.ndarray,
        b: np.ndarray,
    ) -> np.ndarray | None:
        solver = self.config.solver
        m = G.shape[0]
        if solver == "daqp":
            # daqp: leading bounds are simple bounds on x, then rows of [G; A]; sense 5 = equality
            if m:
                rows = np.concatenate((G, A))
                upper = np.concatenate((self._ub, h, b))
                lower = np.concatenate((self._lb, np.full(m, -1e30), b))
                sense = np.zeros(upper.shape[0], dtype=c_int)
                sense[-6:] = 5
            else:
                rows, sense = A, self._sense_eq
                upper = np.concatenate((self._ub, b))
                lower = np.concatenate((self._lb, b))
            x, _, flag, _ = daqp.solve(P, c, rows, upper, lower, sense)
            return np.asarray(x) if flag >= 1 else None
        return qpsolvers.solve_qp(
            P,
            c,
            G if m else None,
            h if m else None,
            A,
            b,
            self._lb,
            self._ub,
            solver=solver.split(":", 1)[1],
        )


class MMCTwistSolver:
    """The MMC QP behind :class:`rtctl.kinematics.TwistSolver`'s interface, so a
    :class:`rtctl.Controller` can use it (``Controller(cfg, solver=MMCTwistSolver(kin))``):
    the grasp-point velocity and an orientation hold become an end-effector-frame twist, and the
    QP maximises manipulability while tracking it (falls back to zero motion if infeasible)."""

    def __init__(self, kin: PandaKinematics, orientation_gain: float = 1.0, **mmc) -> None:
        import pinocchio as pin

        self._log3 = pin.log3
        self.kin = kin
        self.mmc = MMC(kin, MMCConfig(**mmc))
        self.gain = orientation_gain
        self.R_ref = np.eye(3)

    def set_reference_orientation(self, R: np.ndarray) -> None:
        self.R_ref = np.array(R, dtype=np.float64)

    def solve(self, q: np.ndarray, v_lin: np.ndarray, pose_J=None) -> np.ndarray:
        pose = self.kin.ee_pose(q) if pose_J is None else pose_J[0]
        R = pose.rotation
        w = self.gain * self._log3(self.R_ref @ R.T)
        twist = np.concatenate((R.T @ v_lin, R.T @ w))
        sol = self.mmc.solve_twist(q, twist, float(np.abs(twist).sum()) + 1e-3)
        return sol.dq
