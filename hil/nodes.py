"""The HIL nodes as separate processes that share only a CAN bus.

    python -m hil.robot    --interface socketcan --channel vcan0 [--rounds 1] [--rate 250]
    python -m hil.driver   --interface socketcan --channel vcan0 [--mode rt] [--rate 250]
    python -m hil.operator --interface socketcan --channel vcan0 [--seed 0]

(``--interface local --channel NAME`` instead on a machine without kernel CAN: see
:mod:`hil.localbus`. ``python -m hil.run --processes`` starts all three and merges their
reports.) Start them in any order; the robot waits for the other two nodes' heartbeats.

* **Robot** (:func:`robot_main`): the PyBullet Panda and its scene (:mod:`hil.scene`), paced in
  real time by the monotonic clock (:class:`hil.pacing.Pacer`). It is the bus's clock, as a
  real arm is: a ``JointState`` every cycle.
* **Driver** (:func:`driver_main`): event-driven like a libfranka callback. Every received
  ``JointState`` runs one :meth:`hil.driver.DriverNode.cycle` (one ``Controller.step()``) and
  sends one command; with no state for two periods it cycles anyway, so it holds on stale state.
  A new trial in the ``Scene`` frame resets the controller at the first state of that trial,
  sets the goals to the cubes present and re-enables the robot.
* **Operator** (:func:`operator_main`): the simulated six-button user
  (:class:`hil.operator.Operator`). It sees the arm the way a person does, from outside: the
  grasp point is forward kinematics (Pinocchio) of the received joint positions, and it decides
  every 0.1 s of robot time (every ``rate / 10`` ``JointState`` frames). Its heartbeat's state
  is its current target cube, which the scene records. It draws its goal order per round from
  ``--seed`` as ``hil.run`` does.

Every node stops at ``Scene(DONE)``, after ``--max-wall-s``, or when the bus has been silent
for ``--idle-s``; each writes a JSON report (``--out``). These runs are real time, so they are
not bit-reproducible; ``hil.run --lockstep`` is.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hil import protocol as P
from hil.bus import INTERFACES, make_bus
from rtctl.config import PAPER_CUBES
from rtctl.errors import RtctlError


def _common(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--interface",
        choices=[i for i in INTERFACES if i != "virtual"],  # virtual lives in one process
        default="socketcan",
        help="socketcan (kernel CAN, e.g. vcan0) or local (hil/localbus.py, no kernel CAN)",
    )
    ap.add_argument("--channel", default="vcan0", help="SocketCAN device or local channel name")
    ap.add_argument("--rate", type=float, default=250.0, help="control and state rate [Hz]")
    ap.add_argument("--max-wall-s", type=float, default=None, help="stop after this long")
    ap.add_argument("--idle-s", type=float, default=20.0, help="stop when the bus is silent")
    ap.add_argument("--out", help="write this node's JSON report here")


def _guard(node: str, fn, argv: list[str] | None) -> int:
    """Run a node; the project's errors end it with one line and exit status 2."""
    try:
        return fn(argv)
    except RtctlError as e:
        print(f"hil.{node}: {e}", file=sys.stderr)
        return 2


def _write(report: dict, out: str | None) -> None:
    text = json.dumps(report, indent=1) + "\n"
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(out).with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(out)
    else:
        sys.stdout.write(text)


def _msg(fid: int, data: bytes):
    import can

    return can.Message(arbitration_id=fid, data=data, is_extended_id=False, is_fd=True)


def _percentiles(x: np.ndarray) -> dict:
    if not x.size:
        return {"p50": None, "p99": None, "max": None}
    return {
        "p50": float(np.percentile(x, 50)),
        "p99": float(np.percentile(x, 99)),
        "max": float(x.max()),
    }


# -- robot --------------------------------------------------------------------------------------
def robot_main(argv: list[str] | None = None) -> int:
    return _guard("robot", _robot, argv)


def _robot(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m hil.robot",
        description="The simulated Panda and its 4-cube scene as a CAN node (hil/nodes.py).",
    )
    _common(ap)
    ap.add_argument("--rounds", type=int, default=1, help="rounds of 4 trials (one per cube)")
    ap.add_argument(
        "--session-s",
        type=float,
        default=None,
        help="end the session after this long (the unfinished trial is dropped; for soaks)",
    )
    ap.add_argument("--max-trial-s", type=float, default=40.0, help="end a trial unfinished")
    ap.add_argument(
        "--watchdog-cycles", type=int, default=20, help="cycles without a command -> COMM_FAULT"
    )
    ap.add_argument("--wait-s", type=float, default=60.0, help="wait this long for the peers")
    ap.add_argument("--spin-us", type=float, default=500.0, help="busy-wait before deadlines")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0: off)")
    ap.add_argument("--gui", action="store_true", help="open PyBullet's window")
    args = ap.parse_args(argv)

    from hil.pacing import Pacer, gc_checkpoint, prepare_realtime
    from hil.robot import RobotConfig, RobotNode
    from hil.scene import Scene
    from hil.world import PandaWorld, WorldConfig
    from rtctl.limits import Q_READY

    (bus,), ch = make_bus(args.interface, args.channel, 1)
    world = PandaWorld(WorldConfig(physics_dt=0.001, steps_per_tick=4), gui=args.gui)
    try:
        robot = RobotNode(
            bus, world, RobotConfig(rate_hz=args.rate, watchdog_cycles=args.watchdog_cycles)
        )
        seen: set[int] = set()
        peers = {P.HEARTBEAT["driver"], P.HEARTBEAT["operator"]}
        robot.on_other = lambda m: seen.add(m.arbitration_id)
        world.reset_arm(np.array(Q_READY))
        pacer = Pacer(args.rate, args.spin_us)
        t0 = time.monotonic()
        while not peers <= seen:  # publish state (disabled) until both peers are up
            if time.monotonic() - t0 > args.wait_s:
                missing = sorted(f"0x{i:03X}" for i in peers - seen)
                raise RtctlError(
                    f"hil.robot: no heartbeat from {', '.join(missing)} "
                    f"on {args.interface}:{ch} within {args.wait_s:g} s"
                )
            robot.cycle()
            pacer.wait()
        scene = Scene(
            bus, robot, np.array(PAPER_CUBES), np.array(Q_READY), args.rounds, args.max_trial_s
        )
        setup = prepare_realtime(args.rt_priority)
        pacer = Pacer(args.rate, args.spin_us)
        scene.begin()
        t0 = time.monotonic()
        trials = 0
        while not scene.done:
            scene.cycle()
            if len(scene.trials) != trials:
                trials = len(scene.trials)
                gc_checkpoint()
                print(f"hil.robot: trial {trials}: {asdict(scene.trials[-1])}", file=sys.stderr)
            elapsed = time.monotonic() - t0
            if args.session_s is not None and elapsed > args.session_s:
                scene.finish()
            elif args.max_wall_s is not None and elapsed > args.max_wall_s:
                break
            else:
                pacer.wait()
        report = {
            "node": "robot",
            "interface": args.interface,
            "channel": ch,
            "rate_hz": args.rate,
            "trials": [asdict(t) for t in scene.trials],
            "done": scene.done,
            "rounds_completed": scene.round,
            "mode": P.MODE_NAMES[robot.mode],
            "accepted": robot.accepted,
            "rejected": robot.rejected,
            "rejected_by_reason": robot.counts,
            "frames_sent": robot.frames_sent,
            "late_commands": robot.late_commands,
            "realtime": {**pacer.stats.as_dict(), "setup": setup},
        }
    finally:
        world.close()
        bus.shutdown()
    _write(report, args.out)
    return 0


# -- driver -------------------------------------------------------------------------------------
def driver_main(argv: list[str] | None = None) -> int:
    return _guard("driver", _driver, argv)


def _driver(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m hil.driver",
        description="Controller.step() as a CAN node, one step per JointState (hil/nodes.py).",
    )
    _common(ap)
    ap.add_argument("--mode", choices=("rt", "maxent", "teleop"), default="rt")
    ap.add_argument("--model", default="models/rt-traj100k.onnx")
    ap.add_argument("--faults", default=None, help="as hil.run --faults, on the driver's bus")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    args = ap.parse_args(argv)

    from hil.driver import DriverNode
    from hil.faults import FaultConfig, FaultyBus
    from hil.pacing import gc_checkpoint, prepare_realtime
    from rtctl import Controller, ControllerConfig

    cubes = np.array(PAPER_CUBES)
    ctl = Controller(
        ControllerConfig(
            rate_hz=args.rate,
            mode=args.mode,
            model=args.model if args.mode == "rt" else None,
            goals=[tuple(c) for c in cubes],
        )
    )
    (raw,), ch = make_bus(args.interface, args.channel, 1)
    fbus = FaultyBus(raw, FaultConfig.parse(args.faults, seed=args.seed)) if args.faults else None
    bus = fbus if fbus is not None else raw
    driver = DriverNode(bus, ctl)
    scene: list[P.Scene] = []

    def on_other(m) -> None:
        if m.arbitration_id == P.SCENE:
            scene.append(P.decode_scene(bytes(m.data)))

    driver.on_other = on_other
    period = 1.0 / args.rate
    trial, pending, done, steps = None, None, False, 0
    hb_every = max(1, round(args.rate / 10))
    setup = prepare_realtime(0)
    t0 = last_rx = time.monotonic()
    try:
        while not done:
            msg = bus.recv(timeout=2 * period)
            now = time.monotonic()
            if args.max_wall_s is not None and now - t0 > args.max_wall_s:
                break
            if msg is not None:
                last_rx = now
                driver.handle(msg)
            while scene:  # Scene frames, from handle() here or from the poll in cycle()
                sc = scene.pop(0)
                if sc.phase == P.DONE:
                    done = True
                elif sc.phase == P.RUNNING and sc.trial != trial:
                    trial, pending = sc.trial, sc
            if done:
                break
            if msg is None:
                if now - last_rx > args.idle_s:
                    break
                if trial is not None:  # the robot went quiet: cycle anyway and hold
                    driver.cycle()
                else:
                    driver.send(P.HEARTBEAT["driver"], P.encode_heartbeat("driver", 0, steps))
                continue
            if msg.arbitration_id != P.STATE:
                continue
            if trial is None:  # no trial yet: say we are here, command nothing
                steps += 1
                if steps % hb_every == 0:
                    driver.send(P.HEARTBEAT["driver"], P.encode_heartbeat("driver", 0, steps))
                continue
            if pending is not None and driver.q is not None:
                ctl.reset(driver.q)
                ctl.set_goals([tuple(cubes[i]) for i in pending.cubes()])
                driver.buttons = np.zeros(3, dtype=np.int64)
                driver.reset_robot()
                driver.enable()
                pending = None
                gc_checkpoint()
            if fbus is not None:
                fbus.advance(steps / args.rate)
            driver.cycle()
            steps += 1
            if steps % hb_every == 0:
                driver.send(P.HEARTBEAT["driver"], P.encode_heartbeat("driver", 1, steps))
    finally:
        raw.shutdown()
    lat = np.array([s.compute_us for s in driver.log if s.status in ("ok", "idle")])
    _write(
        {
            "node": "driver",
            "mode": args.mode,
            "model": args.model if args.mode == "rt" else None,
            "done": done,
            "steps": steps,
            "driver": asdict(driver.counters),
            "driver_log_steps": len(driver.log),
            "faults": None if fbus is None else asdict(fbus.counters),
            "step_latency_us": _percentiles(lat),
            "setup": setup,
        },
        args.out,
    )
    return 0


# -- operator -----------------------------------------------------------------------------------
def operator_main(argv: list[str] | None = None) -> int:
    return _guard("operator", _operator, argv)


def _operator(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m hil.operator",
        description="The simulated six-button operator as a CAN node (hil/nodes.py).",
    )
    _common(ap)
    ap.add_argument("--seed", type=int, default=0, help="the operator and its goal order")
    args = ap.parse_args(argv)

    from hil.operator import Operator, OperatorConfig
    from rtctl.kinematics import PandaKinematics

    kin = PandaKinematics()
    cubes = np.array(PAPER_CUBES)
    rng = np.random.default_rng(args.seed)
    op = Operator(OperatorConfig.draw(np.random.default_rng([args.seed, 1])))
    (bus,), ch = make_bus(args.interface, args.channel, 1)
    spt = max(1, round(args.rate / 10))
    trial, rnd, order = None, None, []  # type: ignore[var-annotated]
    goal, start_pending, active = P.NO_CUBE, False, False
    states, ticks, tx, presses, sent = 0, 0, 0, 0, 0
    done = False
    t0 = last_rx = time.monotonic()
    try:
        while not done:
            msg = bus.recv(timeout=0.5)
            now = time.monotonic()
            if args.max_wall_s is not None and now - t0 > args.max_wall_s:
                break
            if msg is None:
                if now - last_rx > args.idle_s:
                    break
                bus.send(_msg(P.HEARTBEAT["operator"], P.encode_heartbeat("operator", goal, tx)))
                tx, sent = (tx + 1) & 0xFF, sent + 1
                continue
            last_rx = now
            fid, data = msg.arbitration_id, bytes(msg.data)
            try:
                if fid == P.SCENE:
                    sc = P.decode_scene(data)
                    if sc.phase == P.DONE:
                        done = True
                    elif sc.phase == P.TRIAL_OVER and active:
                        active = False
                        bus.send(_msg(P.BUTTONS, P.encode_byte(P.BUTTONS, 0, tx)))
                        tx, sent = (tx + 1) & 0xFF, sent + 1
                    elif sc.phase == P.RUNNING and sc.trial != trial:
                        trial = sc.trial
                        if sc.round != rnd:
                            rnd, order = sc.round, [int(i) for i in rng.permutation(4)]
                        present = sc.cubes()
                        pending = [i for i in order if i in present] or present
                        goal = pending[0] if pending else P.NO_CUBE
                        if goal in order:
                            order.remove(goal)
                        start_pending, active = goal != P.NO_CUBE, False
                elif fid == P.STATE:
                    st = P.decode_state(data)
                    states += 1
                    if start_pending:
                        op.reset(cubes[goal], rng, kin.ee_pose(st.q).position)
                        start_pending, active, ticks = False, True, 0
                    if ticks % spt == 0:
                        b = np.zeros(3, dtype=int)
                        if active:
                            b = op.tick(kin.ee_pose(st.q).position)
                            presses += int(b.any())
                        bus.send(
                            _msg(P.BUTTONS, P.encode_byte(P.BUTTONS, P.buttons_to_bits(b), tx))
                        )
                        bus.send(
                            _msg(P.HEARTBEAT["operator"], P.encode_heartbeat("operator", goal, tx))
                        )
                        tx, sent = (tx + 1) & 0xFF, sent + 2
                    ticks += 1
            except P.ProtocolError:
                pass  # a person ignores a garbled display; the robot counts bus errors
    finally:
        bus.shutdown()
    _write(
        {
            "node": "operator",
            "seed": args.seed,
            "done": done,
            "states_seen": states,
            "inputs": presses,
            "frames_sent": sent,
        },
        args.out,
    )
    return 0
