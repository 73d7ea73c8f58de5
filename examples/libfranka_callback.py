"""Where ``Controller.step()`` goes in a libfranka joint-velocity control loop, in plain Python.

libfranka calls your callback at 1 kHz with the robot state and the time since the last call
(``period``, usually 1 ms; 0 on the first call; more after lost packets) and expects
``JointVelocities``; returning ``MotionFinished(...)`` ends the motion. The controller here runs
at 250 Hz, so the callback steps it on every 4th millisecond and holds the last command in
between (libfranka's own rate limiter smooths the rest). In C++:
``robot.control([&](const franka::RobotState& s, franka::Duration p) { ... });``

    python examples/libfranka_callback.py [--mode teleop] [--seconds 2]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from rtctl import Controller, ControllerConfig, Status
from rtctl.limits import Q_READY

#: The objects on your table: centres (x, y, z) [m] in the robot's base frame. There is no
#: default: the controller's goal belief is over exactly these.
GOALS = ((0.60, 0.04, 0.03), (0.59, -0.13, 0.03), (0.41, -0.13, 0.03), (0.41, 0.04, 0.03))


@dataclass
class RobotState:  # the two fields of franka::RobotState this uses
    q: np.ndarray
    dq: np.ndarray


@dataclass
class JointVelocities:
    dq: np.ndarray
    motion_finished: bool = False


def make_callback(ctl: Controller, buttons, duration_s: float):
    """A libfranka-style callback running ``ctl`` at its rate inside the 1 kHz loop."""
    every_ms = round(1000 / ctl.cfg.rate_hz)
    clock = {"ms": 0, "cmd": np.zeros(7)}

    def callback(state: RobotState, period_s: float) -> JointVelocities:
        clock["ms"] += round(period_s * 1000)
        if clock["ms"] % every_ms == 0:
            out = ctl.step(state.q, state.dq, buttons())
            clock["cmd"] = out.joint_velocity
            if out.status == Status.FAULT:
                return JointVelocities(np.zeros(7), motion_finished=True)
        done = clock["ms"] >= duration_s * 1000 and not np.any(clock["cmd"])
        return JointVelocities(clock["cmd"].copy(), motion_finished=done)

    return callback


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--mode", default="rt", choices=("rt", "maxent", "teleop"))
    ap.add_argument("--model", default="models/rt-traj100k.onnx")
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args(argv)
    ctl = Controller(ControllerConfig(rate_hz=250, mode=args.mode, model=args.model, goals=GOALS))
    state = RobotState(np.array(Q_READY, float), np.zeros(7))
    ctl.reset(state.q)
    t_ms = [0]

    def buttons():  # hold +x/-y/-z for `seconds`, then release: the arm stops, motion ends
        return np.array([1, -1, -1]) if t_ms[0] < args.seconds * 1000 else np.zeros(3, int)

    cb = make_callback(ctl, buttons, args.seconds)
    period = 0.0
    for _ in range(int(args.seconds * 1000) + 2000):  # the "robot": 1 kHz, integrating dq
        cmd = cb(state, period)
        if cmd.motion_finished:
            break
        state = RobotState(state.q + cmd.dq * 1e-3, cmd.dq)
        period = 1e-3
        t_ms[0] += 1
    print(
        f"libfranka-style run: motion finished after {t_ms[0]} ms, grasp point "
        f"{np.round(ctl.kin.ee_pose(state.q).position, 3)}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
