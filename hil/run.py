"""Hardware-in-the-loop run: ``Controller.step()`` driving a PyBullet Panda over a CAN bus.

    python -m hil.run --mode rt [--rounds 1] [--seed 0] [--rate 250] [--json]

Three nodes on one bus: the robot (``hil.robot``), the driver running the controller
(``hil.driver``) and the simulated six-button operator (``hil.operator``), which watches the
arm in the simulator (as a person watches the real one) and publishes its buttons. The trials
around them are a ``hil.session.TrialSession``. The bus is python-can's ``virtual`` interface
(in-process) unless ``--interface socketcan`` is given and the kernel has CAN; with
``--processes`` each node is its own process (``hil.processes``).

Lockstep: each control cycle runs operator (every 0.1 s), driver, robot, in that order, as fast
as the CPU allows, so a seed gives the same run bit for bit. A round visits the cubes (the
paper's 4) in a seeded random order; a trial ends with the grasp trigger (grasp point within
7 cm of a cube in x-y and below 10 cm, the XY-nearest cube is "grasped" and removed) or after
``--max-trial-s``; the next trial starts from home.

Real time (``--realtime``): cycle ``n`` is due at ``t0 + n / rate``; the loop sleeps until
``--spin-us`` before it, then busy-waits. Sleeping through the whole gap costs more than it
saves on a VM: a core that slept wakes with cold caches (measured here: the encoder call takes
90 us back to back and 1.2 ms after a 180 ms sleep). A late cycle is counted as a miss and run at
once (no cycle is skipped, so a stall shows as a burst of misses).

A person at the controls (``--operator human --input keyboard|browser|gamepad|spacemouse``,
``hil/human/``): the simulated operator's node is replaced by one that reads the person's device
and tells them which cube to grasp; the loop is paced in real time (as ``--realtime``) in the
same lockstep node arrangement; ``q`` ends the session, a lost device stops the arm (a zero input)
and ends it; ``--record DIR`` writes the session in the operator-data format; ``--view`` serves a
live view in the browser (``hil.view``).

Per-trial metrics: time from the first press to the trigger [s], inputs (0.1 s operator ticks
with a button held), path length of the grasp point [m], success, grasped cube; per round: the
path summed over its trials.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hil.config import RunConfig
from hil.report import RunReport, realtime_report
from hil.runcli import DEFAULT_MODEL

__all__ = ["DEFAULT_MODEL", "RunConfig", "RunReport", "main", "run"]


@dataclass
class _Rig:
    """The nodes of a lockstep run on one bus, the session around them and the bus log."""

    cfg: RunConfig
    buses: list
    channel: str | None
    world: Any
    robot: Any  # hil.robot.RobotNode
    driver: Any  # hil.driver.DriverNode
    operator: Any  # hil.operator.OperatorNode, or hil.human.node.HumanOperatorNode
    session: Any  # hil.session.TrialSession
    fbus: Any = None  # hil.faults.FaultyBus on the driver's bus, or None
    logger: Any = None
    pacer: Any = None
    view: Any = None  # hil.view.LiveView, offered every cycle
    recorder: Any = None  # hil.human.recorder.Recorder, with a person recorded
    arm_speed_end: float | None = None  # a person's run: the fastest joint at the end [rad/s]
    cycles: int = 0
    logged: int = 0
    traces: list[dict] = field(default_factory=list)

    def drain_log(self) -> None:
        """Write the frames on the bus to the log, stamped with bus time (so a seed's logs
        are identical)."""
        if self.logger is None:
            return
        lbus = self.buses[3]
        while (m := lbus.recv(timeout=0.0)) is not None:
            m.timestamp = self.cycles / self.cfg.rate_hz
            m.channel = 0
            self.logger.on_message_received(m)
            self.logged += 1

    def close(self) -> None:
        self.world.close()
        if self.logger is not None:
            self.logger.stop()
        for b in self.buses:
            b.shutdown()


def _build(cfg: RunConfig, gui: bool, device=None) -> _Rig:
    from hil.bus import make_bus
    from hil.driver import DriverNode
    from hil.faults import FaultConfig, FaultyBus
    from hil.operator import Operator, OperatorNode
    from hil.pacing import Pacer
    from hil.robot import RobotConfig, RobotNode
    from hil.secoc import load_key, secure
    from hil.session import TrialSession
    from hil.world import PandaWorld, WorldConfig
    from rtctl import Controller
    from rtctl.limits import Q_READY

    key = None if cfg.auth_key is None else load_key(cfg.auth_key)  # before any bus opens
    buses, ch = make_bus(cfg.interface, cfg.channel, 4 if cfg.log is not None else 3)
    rbus, dbus, obus = buses[:3]
    logger = None
    try:
        if cfg.log is not None:
            import can

            Path(cfg.log).parent.mkdir(parents=True, exist_ok=True)
            logger = can.Logger(str(cfg.log))
        world = PandaWorld(WorldConfig(physics_dt=0.001, steps_per_tick=4), gui=gui)
    except BaseException:
        for b in buses:
            b.shutdown()
        raise
    rig = _Rig(cfg, buses, ch, world, None, None, None, None, logger=logger)
    try:
        ctl = Controller(cfg.controller_config(), belief=_bound_belief(cfg, rig))

        def bus_time_us() -> int:  # the freshness clock of the authenticated mode: bus time
            return int(rig.cycles * 1_000_000 / cfg.rate_hz)

        rig.robot = RobotNode(secure(rbus, key, bus_time_us), world, RobotConfig(cfg.rate_hz))
        if cfg.faults is not None:  # on the wire: under the authentication layer
            rig.fbus = FaultyBus(dbus, FaultConfig.parse(cfg.faults, seed=cfg.seed))
        driver_bus = rig.fbus if rig.fbus is not None else dbus
        rig.driver = DriverNode(secure(driver_bus, key, bus_time_us), ctl)
        rng = np.random.default_rng(cfg.seed)
        cubes = np.array(cfg.cubes)
        obus = secure(obus, key, bus_time_us)
        if cfg.human is not None:
            from hil.human.runner import person

            rig.operator, rig.recorder = person(cfg, obus, device, cubes, rng)
        else:
            op = Operator(cfg.operator_config())
            rig.operator = OperatorNode(
                obus, op, cubes, rng, cfg.rate_hz, switch=cfg.switch, record=cfg.record_paths
            )
        home = np.array(Q_READY, dtype=float)
        rig.session = TrialSession(rig.robot, cubes, home, cfg.rounds, cfg.max_trial_s)
        rig.pacer = (
            Pacer(cfg.rate_hz, cfg.spin_us, skip_missed=not cfg.catch_up) if cfg.realtime else None
        )
    except BaseException:
        rig.close()
        raise
    return rig


def _bound_belief(cfg: RunConfig, rig: _Rig):
    """The benchmark bound ``cfg.belief`` asks for, wrapping the mode's own belief (None:
    the controller builds its own). The oracle reads the operator's current goal every step,
    so it knows a change of mind the moment the operator makes it."""
    if cfg.belief == "own":
        return None
    from rtctl.belief import make_belief
    from rtctl.bounds import OracleBelief, UniformBelief

    ccfg = cfg.controller_config()
    inner = make_belief(ccfg, np.asarray(ccfg.goals, dtype=float).reshape(-1, 3))
    if cfg.belief == "uniform":
        return UniformBelief(inner)

    def intent():
        op = None if rig.operator is None else rig.operator.op
        return getattr(op, "goal", None) if op is not None and rig.operator.active else None

    return OracleBelief(inner, intent)


def _trial(rig: _Rig, t0: float, trace: dict | None, tick=None) -> bool:
    """One lockstep trial, operator -> driver -> robot each cycle; returns ``False`` when the
    session's wall-clock time ran out (the trial is dropped). ``tick(k)``: called every 250
    cycles of the trial (a progress bar's redraw)."""
    from hil.pacing import gc_checkpoint

    cfg, s, d, o = rig.cfg, rig.session, rig.driver, rig.operator
    s.begin()
    present = list(s.present)
    d.begin_trial(s.home, [cfg.cubes[i] for i in present])
    rig.robot.cycle()  # the robot takes the reset and the enable
    if cfg.realtime and cfg.freeze_gc:
        gc_checkpoint()
    s.start()
    o.begin_trial(s.round, present, s.x)
    person = cfg.human is not None
    if person:
        from hil.human.runner import at_rest, outcome, sample
    if rig.recorder is not None:
        rig.recorder.begin_trial(s.round, present, o.goal)
    going = True
    halted_at = None  # the cycle a person's session was halted at (q, a lost device)
    while going:
        if s.k % o.every == 0:
            o.tick(s.x)
            if person and halted_at is None and o.halt is not None:
                halted_at = s.k  # the input is zero from now on: bring the arm to rest
                if rig.recorder is not None:
                    rig.recorder.drop_trial()
        if rig.recorder is not None and halted_at is None:
            sample(rig)
        if rig.fbus is not None:
            rig.fbus.advance(rig.cycles / cfg.rate_hz)
        rec = d.cycle()
        going = s.cycle()
        rig.cycles += 1
        if tick is not None and s.k % 250 == 0:
            tick(s.k)
        rig.drain_log()
        if trace is not None:
            trace["x"].append(s.x.copy())
            w = rec.weights
            trace["weights"].append((w.w_g, w.w_g_prime, w.w_tr, w.w_tr_prime))
            trace["buttons"].append(rec.user)
            probs = np.zeros(len(cfg.cubes))
            if rec.goal_probs is not None:
                probs[present] = rec.goal_probs[: len(present)]
            trace["probs"].append(probs)
            trace["robot_mode"].append(rig.robot.mode)
            trace["status"].append(rec.status)
        if cfg.max_wall_s is not None and s.k % 250 == 0:
            if time.monotonic() - t0 > cfg.max_wall_s:
                s.finish()
                return False
        if rig.view is not None:
            rig.view.offer(rig)
        if halted_at is not None and (at_rest(rig) or s.k - halted_at >= cfg.rate_hz):
            break
        if rig.pacer is not None:
            rig.pacer.wait()
    if halted_at is not None:  # the trial in progress is dropped, the session ends
        s.finish()
        return False
    if rig.recorder is not None:
        sample(rig)
        rig.recorder.end_trial(s.grasped)
    trial = s.end(o.instruction())
    if person:
        o.say(outcome(trial))
    if trace is not None:
        rig.traces.append({"goal": o.goal, **{k: np.array(v) for k, v in trace.items()}})
    return True


def _redraw(bar, trial: int, rate_hz: float):
    """A trial's ``tick``: redraw ``bar`` with the trial's bus time."""
    return lambda k: bar.update(0, extra=f"trial {trial + 1}: {k / rate_hz:.0f} s")


def run(
    cfg: RunConfig,
    *,
    progress: bool = False,
    figure: str | None = None,
    gui: bool = False,
    device=None,
    view=None,
) -> RunReport:
    """Run ``cfg`` in lockstep (module docstring) and report it.

    ``progress``: a progress bar over trials on stderr. ``figure``: a PNG of the first round
    (path, blend weights, goal belief; :func:`hil.figures.round_figure`). ``gui``: open
    PyBullet's window (use ``cfg.realtime``). ``device``: with ``cfg.human``, the person's
    input device (:func:`hil.human.devices.open_device`; closed at the end). ``view``: offered
    the rig every cycle (``hil.view.LiveView``; the caller starts and closes it).
    """
    from hil.human.runner import person_report
    from hil.nodecli import auth_of
    from hil.pacing import prepare_realtime, release_realtime
    from rtctl.errors import ConfigError
    from rtctl.progress import Progress

    if cfg.robot_cpu is not None:
        if device is not None:
            device.close()
        raise ConfigError(
            f"RunConfig.robot_cpu={cfg.robot_cpu}: pins the robot's process of the separate "
            "processes (--processes); the lockstep loop is one process (use taskset for it)"
        )
    try:
        rig = _build(cfg, gui, device)
    except BaseException:
        if device is not None:
            device.close()
        raise
    rig.view = view
    total = cfg.rounds * len(cfg.cubes)
    bar = Progress(total, desc=f"hil {cfg.mode}", unit="trial") if progress else None
    setup = None
    try:
        if cfg.realtime:
            setup = prepare_realtime(cfg.rt_priority, cfg.freeze_gc)
        t0 = time.monotonic()
        while not rig.session.done:
            record = figure is not None and rig.session.round == 0
            keys = ("x", "probs", "weights", "buttons", "robot_mode", "status")
            trace: dict[str, list] | None = {k: [] for k in keys} if record else None
            tick = None if bar is None else _redraw(bar, len(rig.session.trials), cfg.rate_hz)
            if not _trial(rig, t0, trace, tick):
                break
            if bar:
                bar.update()
    finally:
        if bar:
            bar.close()
        if cfg.realtime:
            release_realtime(setup)
        if cfg.human is not None:
            rig.arm_speed_end = float(np.abs(rig.world.joint_state()[1]).max())
            rig.operator.close()
        if rig.recorder is not None:
            rig.recorder.close()
        rig.close()
    if figure is not None:
        from hil.figures import round_figure

        trials = rig.session.trials[: len(rig.traces)]
        cubes = np.array(cfg.cubes)
        round_figure(rig.traces, cubes, cfg.rate_hz, cfg.mode, figure, trials, cfg.faults)
    r, p = rig.robot, rig.pacer
    return RunReport.build(
        cfg,
        rig.channel,
        rig.session.trials,
        robot={**r.report(), "frames_sent": r.frames_sent},
        driver=rig.driver.report(),
        operator_sent=rig.operator.frames_sent,
        cycles=rig.cycles,
        faults=None if rig.fbus is None else asdict(rig.fbus.counters),
        logged_frames=rig.logged if cfg.log is not None else None,
        realtime=None if p is None else realtime_report(p.stats.as_dict(), setup),
        auth=auth_of({"robot": r.bus, "driver": rig.driver.bus, "operator": rig.operator.bus}),
        human=None if cfg.human is None else person_report(rig),
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.run``: a bad option value and any of the project's errors end it with
    one line on stderr and exit status 2 (argparse's own usage errors also exit with 2)."""
    from rtctl.errors import RtctlError

    try:
        return _main(argv)
    except RtctlError as e:
        print(f"hil.run: error: {e}", file=sys.stderr)
        return 2


def _main(argv: list[str] | None) -> int:
    from hil.runcli import bus, config, join_hint, model_path, option_error, parser
    from rtctl.errors import ConfigError

    ap = parser(__doc__)
    args = ap.parse_args(argv)
    if args.processes:
        bad = [f for f in ("figure", "gui") if getattr(args, f)]
        if bad or args.lockstep:
            ap.error(
                f"--processes runs in real time and does not support "
                f"{', '.join('--' + b for b in bad) or '--lockstep'}"
            )
    model = model_path(args)
    if args.auth_key:
        from hil.secoc import load_key

        load_key(args.auth_key)  # a missing or short key is one line before anything is built
    interface, channel, notice = bus(args)
    try:
        cfg = config(args, model, interface, channel)
    except ConfigError as e:
        raise ConfigError(option_error(e)) from None
    progress = not (args.json or args.quiet) and cfg.human is None
    if args.processes:
        from dataclasses import replace

        from hil.processes import default_channel, run_processes

        cfg = replace(cfg, channel=default_channel(cfg))
        if not args.quiet:  # now, so that a second party can join the run's bus while it runs
            print(f"hil.run: nodes on {join_hint(cfg)}", file=sys.stderr)
        report = run_processes(cfg, progress=progress)
    else:
        from hil.human.runner import run_command

        report = run_command(run, cfg, args, progress)
    res = report.to_dict()
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print("\n".join(report.lines()))
        if args.figure:
            print(f"  wrote {args.figure}")
    if notice is not None and not args.quiet:
        print(notice, file=sys.stderr)
    if report.human is not None and report.human["failed"]:
        print(f"hil.run: error: {report.human['halt']}; the arm was stopped", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
