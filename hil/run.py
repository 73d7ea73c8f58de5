"""Hardware-in-the-loop run: ``Controller.step()`` driving a PyBullet Panda over a CAN bus.

    python -m hil.run --mode rt [--rounds 1] [--seed 0] [--rate 250] [--json]

Three nodes on one bus: the robot (``hil.robot``), the driver running the controller
(``hil.driver``) and the simulated six-button operator (``hil.operator``), which watches the
arm in the simulator (as a person watches the real one) and publishes its buttons. The bus is
python-can's ``virtual`` interface (in-process) unless ``--interface socketcan`` is given and
the kernel has CAN.

Lockstep: each control cycle runs operator (every 0.1 s), driver, robot, in that order, as fast
as the CPU allows, so a seed gives the same run bit for bit. A round visits the paper's 4 cubes
in a seeded random order; a trial ends with the grasp trigger (grasp point within 7 cm of a cube
in x-y and below 10 cm, the XY-nearest cube is "grasped" and removed) or after ``--max-trial-s``;
the next trial starts from home.

Real time (``--realtime``): cycle ``n`` is due at ``t0 + n / rate``; the loop sleeps until
``--spin-us`` before it, then busy-waits. Sleeping through the whole gap costs more than it
saves on a VM: a core that slept wakes with cold caches (measured here: the encoder call takes
90 us back to back and 1.2 ms after a 180 ms sleep). A late cycle is counted as a miss and run at
once (no cycle is skipped, so a stall shows as a burst of misses).

Per-trial metrics: time from the first press to the trigger [s], inputs (0.1 s operator ticks
with a button held), path length of the grasp point [m], success, grasped cube; per round: the
path summed over its trials.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hil.bus import default_interface, make_bus
from hil.trial import Trial, grasp_trigger, summarize
from rtctl.config import PAPER_CUBES

HOME_GRASP = (0.307, 0.0, 0.485)


def run(
    mode: str = "rt",
    model: str | None = "models/rt-traj100k.onnx",
    rounds: int = 1,
    seed: int = 0,
    rate_hz: float = 250.0,
    max_trial_s: float = 40.0,
    max_wall_s: float | None = None,
    interface: str = "virtual",
    channel: str | None = None,
    operator_cfg=None,
    progress: bool = True,
    faults=None,
    figure: str | None = None,
    log: str | None = None,
    realtime: bool = False,
    gui: bool = False,
    controller: dict | None = None,
    switch: bool = False,
    record_paths: bool = False,
    spin_us: float = 500.0,
    rt_priority: int = 0,
    freeze_gc: bool = True,
) -> dict:
    """Run ``rounds`` rounds in lockstep; returns the metrics (see the module docstring).

    ``controller``: extra :class:`rtctl.ControllerConfig` fields (e.g. ``{"maxent":
    MaxEntConfig(frozen_state=True)}``). ``switch``: the operator changes its mind once per
    trial, from the trial's goal to another remaining cube (drawn from the run's seed) at a
    fraction ``OperatorConfig.switch_fraction`` of the way; the trial then counts as a success
    when it grasps the new goal. ``record_paths``: each trial also carries ``path`` (the grasp
    point [m] at every operator tick, 0.1 s apart, as nested lists), ``buttons`` (the direction
    in {-1, 0, 1}^3 the operator chose at that tick, held for the next 0.1 s), ``switch_tick``
    (index into ``path`` of the first tick aimed at the new goal, or ``None``) and
    ``switch_goal``. ``spin_us``: in ``realtime``, busy-wait this long before each deadline
    instead of sleeping through it. ``rt_priority`` (1..99) and ``freeze_gc``: the real-time
    process set-up of :func:`hil.pacing.prepare_realtime` (in ``realtime`` only; the garbage
    collector is frozen again at every trial start).
    """
    import time

    from hil import protocol as P
    from hil.driver import DriverNode
    from hil.operator import Operator, OperatorConfig
    from hil.robot import RobotConfig, RobotNode
    from hil.world import PandaWorld, WorldConfig
    from rtctl import Controller, ControllerConfig
    from rtctl.limits import Q_READY
    from rtctl.progress import Progress

    buses, ch = make_bus(interface, channel, 4 if log is not None else 3)
    rbus, dbus, obus = buses[:3]
    lbus = buses[3] if log is not None else None
    logger = None
    if log is not None:
        import can

        Path(log).parent.mkdir(parents=True, exist_ok=True)
        logger = can.Logger(str(log))
    logged = 0
    from hil.pacing import Pacer, gc_checkpoint, prepare_realtime, release_realtime

    pacer = Pacer(rate_hz, spin_us) if realtime else None
    rt_setup = None
    tx_total = 0
    world = PandaWorld(WorldConfig(physics_dt=0.001, steps_per_tick=4), gui=gui)
    cubes = np.array(PAPER_CUBES)
    ctl = Controller(
        ControllerConfig(rate_hz=rate_hz, mode=mode, model=model, **(controller or {}))
    )
    robot = RobotNode(rbus, world, RobotConfig(rate_hz=rate_hz))
    from hil.faults import FaultConfig, FaultyBus

    if isinstance(faults, str):
        faults = FaultConfig.parse(faults, seed=seed)
    fbus = FaultyBus(dbus, faults) if faults is not None else None
    driver = DriverNode(fbus if fbus is not None else dbus, ctl)
    cycles = 0
    rng = np.random.default_rng(seed)
    op_cfg = operator_cfg or OperatorConfig.draw(np.random.default_rng([seed, 1]))
    if switch and op_cfg.switch_fraction is None:
        from dataclasses import replace

        op_cfg = replace(op_cfg, switch_fraction=(0.2, 0.8))
    op = Operator(op_cfg)
    spt = ctl.cfg.steps_per_tick
    trials: list[Trial] = []
    traces: list[dict] = []
    bar = Progress(rounds * 4, desc=f"hil {mode}", unit="trial") if progress else None
    q_home = np.array(Q_READY, dtype=float)
    tx = 0
    try:
        if realtime:
            rt_setup = prepare_realtime(rt_priority, freeze_gc)
        t_wall0 = time.monotonic()
        out_of_time = False
        for r in range(rounds):
            if out_of_time:
                break
            remaining = list(range(4))
            bodies = world.place_objects(cubes, scale=1.0)
            order = [int(i) for i in rng.permutation(4)]
            for _ in range(4):
                # the next cube of the round's order still on the table (a switch or a wrong
                # grasp may have taken a later one already)
                pending = [i for i in order if i in remaining] or list(remaining)
                if not pending:
                    break
                g = pending[0]
                if g in order:
                    order.remove(g)
                world.reset_arm(q_home)
                driver.reset_robot()
                driver.enable()
                robot.cycle()
                driver.reset_state()
                ctl.reset(q_home)
                ctl.set_goals([tuple(cubes[i]) for i in remaining])
                if realtime and freeze_gc:
                    gc_checkpoint()
                x = world.grasp_pose()[0]
                start = x.copy()
                target = g
                switch_to = None
                if switch and len(remaining) > 1:
                    others = [i for i in remaining if i != g]
                    target = others[int(rng.integers(len(others)))]
                    switch_to = cubes[target]
                op.reset(cubes[g], rng, x, switch_to=switch_to)
                ticks: list[list[float]] = []
                pressed: list[list[int]] = []
                trace: dict[str, list] = {"x": [], "probs": [], "weights": [], "buttons": []}
                first, inputs, path, grasped = None, 0, 0.0, None
                max_steps = int(max_trial_s * rate_hz)
                for k in range(max_steps):
                    if k % spt == 0:
                        if record_paths:
                            ticks.append([float(v) for v in x])
                        b = op.tick(x)
                        if record_paths:
                            pressed.append([int(v) for v in b])
                        if b.any():
                            inputs += 1
                            if first is None:
                                first = k
                        obus.send(
                            _frame(P.BUTTONS, P.encode_byte(P.BUTTONS, P.buttons_to_bits(b), tx))
                        )
                        tx = (tx + 1) & 0xFF
                        tx_total += 1
                    if fbus is not None:
                        fbus.advance(cycles / rate_hz)
                    rec = driver.cycle()
                    robot.cycle()
                    cycles += 1
                    if logger is not None:  # bus time, not wall time: logs repeat for a seed
                        while (m := lbus.recv(timeout=0.0)) is not None:  # type: ignore[union-attr]
                            m.timestamp = cycles / rate_hz
                            m.channel = 0
                            logger.on_message_received(m)
                            logged += 1
                    if max_wall_s is not None and k % 250 == 0:
                        out_of_time = time.monotonic() - t_wall0 > max_wall_s
                        if out_of_time:
                            break
                    if pacer is not None:
                        pacer.wait()
                    x1 = world.grasp_pose()[0]
                    path += float(np.linalg.norm(x1 - x))
                    x = x1
                    if figure is not None and r == 0:
                        trace["x"].append(x.copy())
                        trace["weights"].append(rec.weights)
                        trace["buttons"].append(rec.buttons)
                        probs = np.zeros(4)
                        if rec.goal_probs is not None:
                            probs[remaining] = rec.goal_probs[: len(remaining)]
                        trace["probs"].append(probs)
                    grasped = grasp_trigger(x, cubes, remaining)
                    if grasped is not None:
                        break
                if out_of_time:  # a soak's time is up: drop the unfinished trial
                    break
                steps = k + 1
                straight = float(np.linalg.norm(np.array([*cubes[target, :2], 0.095]) - start))
                if figure is not None and r == 0:
                    traces.append({"goal": g, **{k: np.array(v) for k, v in trace.items()}})
                trials.append(
                    Trial(
                        round=r,
                        goal=g,
                        grasped=grasped,
                        success=grasped == target,
                        time_s=(steps - (first or 0)) / rate_hz,
                        inputs=inputs,
                        path_m=path,
                        straight_m=straight,
                        steps=steps,
                        robot_mode_end=P.MODE_NAMES[robot.mode],
                        robot_errors=robot.errors,
                        switch_goal=target if switch_to is not None else None,
                        switch_tick=None if op.switch_tick is None else op.switch_tick - 1,
                        path=ticks if record_paths else None,
                        buttons=pressed if record_paths else None,
                    )
                )
                if grasped is not None:
                    world.remove_object(bodies[grasped])
                    remaining.remove(grasped)
                if bar:
                    bar.update()
    finally:
        if bar:
            bar.close()
        if realtime:
            release_realtime(rt_setup)
        world.close()
        if logger is not None:
            logger.stop()
        for b in buses:
            b.shutdown()
    if figure is not None:
        from hil.figures import round_figure

        round_figure(traces, cubes, rate_hz, mode, figure)
    lat = np.array([s.compute_us for s in driver.log if s.status in ("ok", "idle")])
    return {
        "mode": mode,
        "model": model if mode == "rt" else None,
        "seed": seed,
        "rate_hz": rate_hz,
        "interface": interface,
        "channel": ch,
        "trials": [asdict(t) for t in trials],
        "summary": summarize([asdict(t) for t in trials], rounds),
        "robot": {
            "mode": P.MODE_NAMES[robot.mode],
            "accepted": robot.accepted,
            "rejected": robot.rejected,
            "rejected_by_reason": robot.counts,
            "late_commands": robot.late_commands,
        },
        "driver": asdict(driver.counters),
        "driver_log_steps": len(driver.log),
        "cycles": cycles,
        "faults": None if fbus is None else asdict(fbus.counters),
        "logged_frames": logged if log is not None else None,
        "frames": {
            "robot_sent": robot.frames_sent,
            "robot_received": robot.accepted + robot.rejected,
            "driver_sent": driver.counters.tx_command,
            "driver_received": driver.counters.rx_state + driver.counters.rx_buttons,
            "operator_sent": tx_total,
        },
        "realtime": None
        if pacer is None
        else {
            "deadline_misses": pacer.stats.misses,
            "worst_lateness_ms": pacer.stats.worst_lateness_ms,
            **pacer.stats.as_dict(),
            "setup": rt_setup,
        },
        "step_latency_us": {
            "p50": float(np.percentile(lat, 50)) if lat.size else None,
            "p99": float(np.percentile(lat, 99)) if lat.size else None,
            "max": float(lat.max()) if lat.size else None,
        },
    }


def _frame(fid: int, data: bytes):
    import can

    return can.Message(arbitration_id=fid, data=data, is_extended_id=False, is_fd=True)


def _print(res: dict) -> None:
    s = res["summary"]
    print(
        f"hil.run mode={res['mode']} seed={res['seed']} rate={res['rate_hz']:g} Hz "
        f"bus={res['interface']}:{res['channel']}"
    )
    for t in res["trials"]:
        print(
            f"  round {t['round']} cube {t['goal']}: {'ok ' if t['success'] else 'MISS'} "
            f"time {t['time_s']:5.2f} s  inputs {t['inputs']:3d}  path {t['path_m']:.3f} m "
            f"(straight {t['straight_m']:.3f})"
        )
    if s["time_s_mean"] is not None:
        print(
            f"  mean time {s['time_s_mean']:.2f} s, inputs {s['inputs_mean']:.1f}, path per round "
            f"{', '.join(f'{p:.3f}' for p in s['path_per_round_m'])} m, path/straight "
            f"{s['path_over_straight']:.3f}; {s['success']}/{s['trials']} trials succeeded"
        )
    if res.get("realtime"):
        rt = res["realtime"]
        print(
            f"  real time: {rt['deadline_misses']} of {rt['cycles']} cycles late "
            f"({100 * rt['miss_share']:.3f} %, {rt['episodes']} episodes), worst "
            f"{rt['worst_lateness_ms']:.2f} ms"
        )
    print(
        f"  robot accepted {res['robot']['accepted']} commands, "
        f"rejected {res['robot']['rejected']}; "
        f"step latency p50 {res['step_latency_us']['p50']:.0f} us, p99 "
        f"{res['step_latency_us']['p99']:.0f} us"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m hil.run", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    ap.add_argument("--mode", choices=("rt", "maxent", "teleop"), default="rt")
    ap.add_argument("--model", default="models/rt-traj100k.onnx", help="exported RT model")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=250.0, help="control and state rate [Hz]")
    ap.add_argument("--max-trial-s", type=float, default=40.0)
    ap.add_argument(
        "--interface",
        default=None,
        choices=("socketcan", "virtual", "local"),
        help="default: socketcan on vcan0 when the kernel has CAN and vcan0 exists, else virtual "
        "(local: machine-local sockets between processes, for --processes without CAN)",
    )
    ap.add_argument(
        "--processes",
        action="store_true",
        help="run robot, driver and operator as separate processes (python -m hil.robot, ...; "
        "real time; needs --interface socketcan or local; default local without CAN)",
    )
    ap.add_argument("--channel", default=None, help="socketcan device or virtual channel name")
    ap.add_argument(
        "--faults",
        default=None,
        help="inject faults into the driver's commands, e.g. "
        "drop=0.05,delay=2ms,corrupt=0.01,duplicate=0.01,reorder=0.01,silence=300ms@5s,estop=8s",
    )
    ap.add_argument("--figure", help="PNG of the first round (path, weights, goal belief)")
    ap.add_argument("--gui", action="store_true", help="open PyBullet's window (use --realtime)")
    ap.add_argument(
        "--log", help="python-can log of every frame (.asc, .blf, .log; bus time stamps)"
    )
    pace = ap.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", action="store_true", help="as fast as the CPU allows (default)")
    pace.add_argument(
        "--realtime", action="store_true", help="pace cycles by the monotonic clock, count misses"
    )
    ap.add_argument(
        "--spin-us",
        type=float,
        default=500.0,
        help="with --realtime: busy-wait the last SPIN_US before each deadline instead of "
        "sleeping (a sleeping core wakes with cold caches; default 500)",
    )
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="with --realtime: run under SCHED_FIFO at this priority 1..99 (needs root or "
        "CAP_SYS_NICE; refused -> reported, normal priority; default 0: off); with "
        "--processes: the robot process's priority (measured: the HIL then misses as few "
        "deadlines as an empty loop, results/hil_soak.json)",
    )
    ap.add_argument(
        "--no-gc-freeze",
        action="store_true",
        help="with --realtime: do not freeze the garbage collector after set-up and at each "
        "trial (hil/pacing.py says why it is frozen)",
    )
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args(argv)
    if args.interface is None:
        if args.processes:
            from hil.bus import socketcan_available

            ok, _ = socketcan_available(args.channel or "vcan0")
            args.interface = "socketcan" if ok else "local"
        else:
            args.interface, ch = default_interface(args.channel or "vcan0")
            args.channel = args.channel if args.interface == "socketcan" else None
    common = {
        "mode": args.mode,
        "model": args.model,
        "rounds": args.rounds,
        "seed": args.seed,
        "rate_hz": args.rate,
        "max_trial_s": args.max_trial_s,
        "interface": args.interface,
        "channel": args.channel,
        "faults": args.faults,
        "rt_priority": args.rt_priority,
        "spin_us": args.spin_us,
        "log": args.log,
    }
    if args.processes:
        from hil.processes import run_processes

        bad = [f for f in ("figure", "gui") if getattr(args, f)]
        if bad or args.lockstep:
            ap.error(
                f"--processes runs in real time and does not support "
                f"{', '.join('--' + b for b in bad) or '--lockstep'}"
            )
        res = run_processes(**common)
    else:
        res = run(
            **common,
            progress=not args.json and sys.stderr.isatty(),
            figure=args.figure,
            realtime=args.realtime,
            freeze_gc=not args.no_gc_freeze,
            gui=args.gui,
        )
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        _print(res)
        if args.figure:
            print(f"  wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
