"""The driver's process (``python -m hil.driver``): a :class:`hil.nodes.driver.DriverNode`
running ``rtctl.Controller.step()`` on every ``JointState`` it receives, the trials taken from
the robot's ``Scene`` frames.

    python -m hil.driver --interface local --channel hil-1 --mode rt --model M.onnx --out d.json
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict

import can

from hil.bus import protocol as P
from hil.bus.faults import FaultConfig, FaultyBus
from hil.bus.transport import make_bus
from hil.nodes.cli import auth_report, common_options, guarded, secure_bus, write_report
from hil.nodes.driver import DriverNode
from hil.nodes.scene import DONE_QUIET_S
from hil.run.pacing import gc_checkpoint, prepare_realtime
from rtctl.config import ControllerConfig
from rtctl.controller import Controller
from rtctl.errors import ConfigError


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.driver``: the driver node as a process (module docstring)."""
    return guarded("driver", _main, argv)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m hil.driver",
        description="Controller.step() as a CAN node, one step per JointState (hil/driver.py).",
    )
    common_options(ap)
    ap.add_argument("--mode", choices=("rt", "maxent", "teleop"), default="rt")
    ap.add_argument("--model", default="rt-operators")
    ap.add_argument("--faults", default=None, help="as hil.run --faults, on the driver's bus")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the driver (0: off); it blocks on the bus between states, "
        "so it only takes the CPU when a state arrives",
    )
    ap.add_argument(
        "--split",
        choices=("auto", "coarse", "fine", "worker"),
        default="auto",
        help="ControllerConfig.split: how a prediction's work is spread (worker: in a child "
        "process; rtctl/offload.py)",
    )
    return ap


def _main(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    if not 0 <= args.rt_priority <= 99:
        raise ConfigError(f"--rt-priority {args.rt_priority}: expected 0 (off) or 1..99")
    model = args.model if args.mode == "rt" else None
    cfg = ControllerConfig(
        rate_hz=args.rate,
        mode=args.mode,
        model=model,
        goals=args.cubes,
        obstacles=args.obstacles,
        split=args.split,
    )
    ctl = Controller(cfg)
    (raw,), _ = make_bus(args.interface, args.channel, 1)
    fbus = FaultyBus(raw, FaultConfig.parse(args.faults, seed=args.seed)) if args.faults else None
    driver = DriverNode(
        secure_bus(fbus if fbus is not None else raw, args), ctl, n_cubes=len(args.cubes)
    )
    setup = prepare_realtime(args.rt_priority)  # after the controller: its worker is not FIFO
    try:
        done = _serve(driver, fbus, args)
    finally:
        raw.shutdown()
        ctl.close()
    worker = getattr(ctl.belief, "worker", None)
    report = {"node": "driver", "mode": args.mode, "model": model, "done": done}
    report |= {"split": args.split, "worker": None if worker is None else worker.stats()}
    report["cycle_phases"] = driver.phases.report()
    report |= {"steps": driver.steps, **driver.report(), "setup": setup}
    report["faults"] = None if fbus is None else asdict(fbus.counters)
    report["auth"] = auth_report(driver.bus)
    write_report(report, args.out)
    return 0


def _serve(driver: DriverNode, fbus, args: argparse.Namespace) -> bool:
    """The process loop: a step per ``JointState``, trials from the ``Scene`` frames; returns
    whether the robot announced the end of the session."""
    bus, rate = driver.bus, args.rate
    scene: list[tuple[P.SceneFrame, int]] = []  # each with the states taken in before it

    def on_other(m: can.Message) -> None:
        if m.arbitration_id == P.SCENE:
            sc = P.decode_scene(bytes(m.data))
            if driver.take_scene(sc):
                scene.append((sc, driver.counters.rx_state))

    driver.on_other = on_other
    hb_every = P.every(P.HEARTBEAT["driver"], rate)
    trial, pending, seen = None, None, 0  # seen: JointStates received outside a trial
    hb_next = hb_every  # the in-trial heartbeat: every hb_every states taken in (rx_state)
    t0 = last_rx = time.monotonic()
    # a DONE ends the session once the robot is quiet (DONE_QUIET_S): done_at, when it came;
    # done, the states taken in before it (one more refutes it: the robot went on)
    done_at, done = None, 0
    while True:
        msg = bus.recv(timeout=2.0 / rate)
        now = time.monotonic()
        if args.max_wall_s is not None and now - t0 > args.max_wall_s:
            return False
        if done_at is not None and now - done_at > DONE_QUIET_S:
            return True
        if msg is not None:
            last_rx = now
            driver.handle(msg)
        while scene:  # Scene frames, from handle() here or from the poll in cycle()
            sc, states_before = scene.pop(0)
            if done_at is not None and states_before > done:
                done_at = None  # the robot went on after that DONE: not its own
                driver.refuse("scene_done_refuted")
            if sc.phase == P.DONE:
                done_at, done = (now if done_at is None else done_at), states_before
            elif sc.phase == P.RUNNING and sc.trial != trial:
                trial, pending = sc.trial, sc
        if done_at is not None and driver.counters.rx_state > done:
            done_at = None
            driver.refuse("scene_done_refuted")
        if msg is None:
            if now - last_rx > args.idle_s:
                return False
            if trial is not None:  # the robot went quiet: cycle anyway and hold
                driver.cycle()
            else:
                driver.send(P.HEARTBEAT["driver"], P.encode_heartbeat("driver", 0, seen))
            continue
        if msg.arbitration_id != P.STATE:
            continue
        if trial is None:  # no trial yet: say we are here, command nothing
            seen += 1
            if seen % hb_every == 0:
                driver.send(P.HEARTBEAT["driver"], P.encode_heartbeat("driver", 0, seen))
            continue
        if pending is not None and driver.q is not None:
            driver.begin_trial(driver.q, [args.cubes[i] for i in pending.cubes()])
            pending = None
            gc_checkpoint()
        if fbus is not None:
            fbus.advance(driver.steps / rate)
        driver.cycle()
        # by states taken in, not by steps or by recv calls: a cycle may step nothing, and its
        # poll takes in the states that bunched behind this one (counting recv calls sent 79 %
        # of the DBC's 10 Hz when the driver fell behind)
        if driver.counters.rx_state >= hb_next:
            hb_next = driver.counters.rx_state + hb_every
            hb = P.encode_heartbeat("driver", 1, driver.steps)
            driver.send(P.HEARTBEAT["driver"], hb)


if __name__ == "__main__":
    raise SystemExit(main())
