"""The robot node's process loop (``python -m hil.robot``): wait for the peers, then run the
session's trials paced by the monotonic clock, announced in ``Scene`` frames.

Split from :mod:`hil.robot` so that the node (one deterministic cycle, no clock) and the process
around it (pacing, the experiment, the report) are read apart. The trial change-over (end one
trial, start the next: :meth:`hil.session.TrialSession.end` / ``begin`` / ``start``) runs inside
one cycle, outside the robot's cycle timer; its cost is reported as ``trial_change_us``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict
from typing import TYPE_CHECKING

import numpy as np

from hil import protocol as P

if TYPE_CHECKING:
    from hil.robot import RobotNode


def wait_for_peers(robot: RobotNode, args: argparse.Namespace, ch: str) -> None:
    """Publish the (disabled) state until both peers' heartbeats are heard."""
    from hil.pacing import Pacer
    from rtctl.errors import RtctlError
    from rtctl.limits import Q_READY

    seen: set[int] = set()
    peers = {P.HEARTBEAT["driver"], P.HEARTBEAT["operator"]}
    robot.on_other = lambda m: seen.add(m.arbitration_id)
    robot.home(np.array(Q_READY))
    pacer = Pacer(args.rate, args.spin_us)
    t0 = time.monotonic()
    while not peers <= seen:
        if time.monotonic() - t0 > args.wait_s:
            missing = sorted(f"0x{i:03X}" for i in peers - seen)
            raise RtctlError(
                f"no heartbeat from {', '.join(missing)} "
                f"on {args.interface}:{ch} within {args.wait_s:g} s"
            )
        robot.cycle()
        pacer.wait()


def serve(robot: RobotNode, args: argparse.Namespace, ch: str) -> dict:
    """The process loop: the session's trials, paced, announced in ``Scene`` frames; returns the
    robot's report."""
    from hil.latency import LatencyHistogram
    from hil.pacing import Pacer, gc_checkpoint, prepare_realtime
    from hil.session import TrialSession
    from rtctl.limits import Q_READY

    wait_for_peers(robot, args, ch)
    robot.phases.reset()  # the cycles timed are the session's, as the pacer's counts
    session = TrialSession(
        robot, np.array(args.cubes), np.array(Q_READY), args.rounds, args.max_trial_s
    )
    scene_tx = 0

    def announce(phase: int) -> None:
        nonlocal scene_tx
        robot.send(P.SCENE, P.encode_scene(session.frame(phase), scene_tx))
        scene_tx += 1

    setup = prepare_realtime(args.rt_priority)
    pacer = Pacer(args.rate, args.spin_us, skip_missed=not args.catch_up)
    scene_every = P.every(P.SCENE, args.rate)
    session.begin()
    session.start()
    announce(P.RUNNING)
    change_us = LatencyHistogram()  # each trial's change-over, in the cycle that ends it
    t0 = time.monotonic()
    while not session.done:
        if not session.cycle():
            tb = time.perf_counter()
            trial = session.end()
            announce(P.TRIAL_OVER)
            gc_checkpoint()
            sys.stderr.write(f"hil.robot: trial {len(session.trials)}: {asdict(trial)}\n")
            if not session.done:
                session.begin()
                session.start()
                announce(P.RUNNING)
            change_us.add(1e6 * (time.perf_counter() - tb))
        elif session.k % scene_every == 0:
            announce(P.RUNNING)
        elapsed = time.monotonic() - t0
        if args.session_s is not None and elapsed > args.session_s:
            session.finish()
        elif args.max_wall_s is not None and elapsed > args.max_wall_s:
            break
        else:
            pacer.wait()
            robot.late_start_us = 1e6 * pacer.last_start
    if session.done:
        for _ in range(3):  # frames can be lost: say it more than once
            announce(P.DONE)
    return {
        "trials": [asdict(t) for t in session.trials],
        "done": session.done,
        "rounds_completed": session.round,
        **robot.report(),
        "frames_sent": robot.frames_sent,
        "realtime": {**pacer.stats.as_dict(), "setup": setup},
        "cycle_phases": robot.phases.report(),
        "trial_change_us": {"n": change_us.n, **change_us.summary()},
    }
