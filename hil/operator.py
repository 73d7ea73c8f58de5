"""The simulated operator's process (``python -m hil.operator``): an
:class:`hil.nodes.operator.OperatorNode` that takes its trials from the robot's ``Scene``
frames and looks at the arm once per 0.1 s tick through the ``JointState`` frames (forward
kinematics of the measured joints), announcing its target in its heartbeat; within a trial it
sleeps between its ticks (:func:`nap_s`) rather than wake for every state.

    python -m hil.operator --interface local --channel hil-1 --seed 0 --out operator.json
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hil.bus import protocol as P
from hil.bus.transport import make_bus
from hil.nodes.cli import auth_report, common_options, guarded, secure_bus, write_report
from hil.nodes.operator import OperatorNode
from hil.nodes.scene import DONE_QUIET_S, SceneFollower
from hil.person.operator import Operator, OperatorConfig
from rtctl.kinematics import PandaKinematics

#: The longest the operator process sleeps between looks at its queue [s] (:func:`nap_s`).
NAP_S = 0.01


def nap_s(states_to_tick: int, rate_hz: float) -> float:
    """How long the operator process may sleep [s] with ``states_to_tick`` ``JointState`` frames
    to come before its next tick, at ``rate_hz``: until two states before the tick, at most
    :data:`NAP_S`; 0 when the tick is two states away or less.

    Why: a process blocked on its bus is woken by every frame, 1,000 times a second at 1 kHz,
    for a person who looks 10 times a second; each wake-up is the robot's cost (its send wakes
    the sleeper) and takes the other CPU. Asleep, it is not woken: the frames queue and are
    handled in order on waking, so every tick still falls on its state, sent on time, and a
    ``Scene`` frame is handled at most ``NAP_S`` late (the process blocks on the bus outside a
    trial, so a trial's start is seen at once)."""
    return min(NAP_S, (states_to_tick - 2) / rate_hz) if states_to_tick > 2 else 0.0


def serve(node: OperatorNode, args: argparse.Namespace) -> tuple[bool, int]:
    """The process loop: trials from the ``Scene`` frames, a tick every ``node.every``
    ``JointState`` frames; returns (whether the session ended, states seen).

    Refused, counted in ``node.counts`` and never acted on: a frame under an extended ID (the
    protocol's IDs are 11-bit), one that fails its length or CRC, a ``Scene`` that
    :class:`hil.nodes.scene.SceneFollower` refuses (a cube the operator lacks, not the robot's
    next frame)."""
    kin, bus = PandaKinematics(), node.bus
    scenes = SceneFollower(len(node.cubes), args.rate)
    trial, pending = None, None
    states, ticks = 0, 0
    napped = False
    t0 = last_rx = time.monotonic()
    done_at = None  # a DONE ends the session once the robot is quiet (DONE_QUIET_S)
    while True:
        msg = bus.recv(timeout=0.0)
        if msg is None and not napped and node.active and pending is None:
            nap = nap_s((-ticks) % node.every, args.rate)
            if nap > 0.0:  # at most once per empty queue: a silent robot still times out
                time.sleep(nap)
                napped, node.naps = True, node.naps + 1
                continue
        if msg is None:
            msg = bus.recv(timeout=0.5)
        napped = False
        now = time.monotonic()
        if args.max_wall_s is not None and now - t0 > args.max_wall_s:
            return False, states
        if done_at is not None and now - done_at > DONE_QUIET_S:
            return True, states
        if msg is None:
            if now - last_rx > args.idle_s:
                return False, states
            node.heartbeat()
            continue
        last_rx = now
        if msg.is_extended_id:  # 0x00000280 is not the robot's Scene
            node.refuse("extended_id")
            continue
        fid, data = msg.arbitration_id, bytes(msg.data)
        try:
            if fid == P.SCENE:
                sc = P.decode_scene(data)
                why = scenes.check(sc, states)
                if why is not None:
                    node.refuse(why)
                    continue
                if sc.phase == P.DONE:
                    done_at = now if done_at is None else done_at
                elif sc.phase == P.TRIAL_OVER and node.active:
                    node.end_trial()
                elif sc.phase == P.RUNNING and sc.trial != trial:
                    trial, pending = sc.trial, sc
                    node.active = False
            elif fid == P.STATE:
                q = P.decode_state(data).q
                states += 1
                if done_at is not None:  # the robot goes on: that DONE was not its own
                    done_at = None
                    node.refuse("scene_done_refuted")
                if pending is not None:
                    node.begin_trial(pending.round, pending.cubes(), kin.ee_pose(q).position)
                    pending, ticks = None, 0
                if ticks % node.every == 0:
                    node.tick(kin.ee_pose(q).position)
                    node.heartbeat()
                ticks += 1
        except P.ProtocolError as e:  # a person ignores a garbled display; counted here
            node.refuse(e.reason.value)


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.operator``: the operator node as a process (module docstring)."""
    return guarded("operator", _main, argv)


def _main(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m hil.operator",
        description="The simulated six-button operator as a CAN node (hil/operator.py).",
    )
    common_options(ap)
    ap.add_argument("--seed", type=int, default=0, help="the operator and its goal order")
    args = ap.parse_args(argv)
    op = Operator(OperatorConfig.draw(np.random.default_rng([args.seed, 1])), args.obstacles)
    bus = secure_bus(make_bus(args.interface, args.channel, 1)[0][0], args)
    node = OperatorNode(bus, op, np.array(args.cubes), np.random.default_rng(args.seed), args.rate)
    try:
        done, states = serve(node, args)
    finally:
        bus.shutdown()
    report = {"node": "operator", "seed": args.seed, "done": done, "states_seen": states}
    report["naps"] = node.naps
    report["rejected_by_reason"] = dict(node.counts)
    report |= {"auth": auth_report(bus)}
    write_report(report | {"inputs": node.inputs, "frames_sent": node.frames_sent}, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
