"""Start the three HIL node processes on one bus and merge their reports (``hil.run --processes``).

Each node is its own ``python -m hil.robot|hil.driver|hil.operator`` process (each module's
``main``); this module only launches them, waits, and folds the three JSON reports into the
:class:`hil.run.report.RunReport` the lockstep :func:`hil.run.run` gives, so a study or a test
reads both the same way. If a node fails, the others are stopped and the error names the node
and ends with its last stderr lines.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hil.bus.secoc import new_run_nonce
from hil.bus.transport import make_bus
from hil.nodes.cli import cubes_arg, merge_auth, obstacles_arg
from hil.nodes.trial import Trial
from hil.run.config import RunConfig
from hil.run.report import RunReport, realtime_report
from rtctl.config import PAPER_CUBES
from rtctl.errors import ConfigError, RtctlError

NODES = ("robot", "driver", "operator")


def _start_log(interface: str, channel: str, path: str):
    """A listener on the bus writing every frame to ``path`` (any python-can log format)."""
    import can

    class Count(can.Listener):
        n = 0

        def on_message_received(self, msg: can.Message) -> None:
            self.n += 1

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    (bus,), _ = make_bus(interface, channel, 1)
    logger, count = can.Logger(str(path)), Count()
    return can.Notifier(bus, [logger, count]), logger, bus, count


def _refuse_unsupported(cfg: RunConfig) -> None:
    """What the node processes cannot do (yet) is refused, naming the field."""
    if cfg.interface not in ("local", "socketcan"):
        raise ConfigError(
            f"RunConfig.interface={cfg.interface!r}: separate processes need a bus between "
            "processes (socketcan, or local)"
        )
    default = RunConfig(mode=cfg.mode, model=cfg.model)
    other = sorted(set(cfg.controller or {}) - {"split"})
    if other:  # the driver process takes only the split (hil.nodes.driver --split)
        raise ConfigError(
            f"RunConfig.controller={dict(cfg.controller or {})!r}: {', '.join(other)} not "
            "supported by the node processes (only 'split'; use the lockstep hil.run.run)"
        )
    for name in ("operator", "switch", "record_paths", "belief"):
        if getattr(cfg, name) != getattr(default, name):
            raise ConfigError(
                f"RunConfig.{name}={getattr(cfg, name)!r}: not supported by the node processes "
                f"(expected {getattr(default, name)!r}; use the lockstep hil.run.run)"
            )


def node_cpus(cfg: RunConfig) -> dict[str, set[int]] | None:
    """The CPUs of each node process for ``cfg.robot_cpu`` (None: no pinning): the robot on
    that CPU, the driver and the operator on the others this process may use."""
    if cfg.robot_cpu is None:
        return None
    mine = os.sched_getaffinity(0)
    if cfg.robot_cpu not in mine:
        raise ConfigError(
            f"RunConfig.robot_cpu={cfg.robot_cpu}: not a CPU this process may use "
            f"({', '.join(map(str, sorted(mine)))})"
        )
    rest = mine - {cfg.robot_cpu}
    if not rest:
        raise ConfigError(
            f"RunConfig.robot_cpu={cfg.robot_cpu}: the only CPU this process may use; the "
            "driver and the operator need another"
        )
    return {"robot": {cfg.robot_cpu}, "driver": rest, "operator": rest}


def _node_args(cfg: RunConfig, channel: str, timeout_s: float) -> dict[str, list[str]]:
    """Each node process's command-line arguments."""
    common = ["--interface", cfg.interface, "--channel", channel, "--rate", f"{cfg.rate_hz:g}"]
    common += ["--max-wall-s", f"{timeout_s:g}"]
    if cfg.auth_key:  # the key's source, never the key (command lines are public)
        common += ["--auth-key", cfg.auth_key, "--auth-run", new_run_nonce()]
    if cfg.cubes != PAPER_CUBES:
        common += ["--cubes", cubes_arg(cfg.cubes)]
    if cfg.obstacles:
        common += ["--obstacles", obstacles_arg(cfg.obstacles)]
    robot = ["--rounds", str(cfg.rounds), "--max-trial-s", f"{cfg.max_trial_s:g}"]
    robot += ["--rt-priority", str(cfg.rt_priority), "--spin-us", f"{cfg.spin_us:g}"]
    robot += ["--catch-up"] if cfg.catch_up else []
    if cfg.max_wall_s is not None:
        robot += ["--session-s", f"{cfg.max_wall_s:g}"]
    driver = ["--mode", cfg.mode, "--seed", str(cfg.seed)]
    driver += ["--split", str((cfg.controller or {}).get("split", "auto"))]
    # the driver one below the robot: it blocks between states, so it never starves the robot,
    # and the operator's and other processes cannot hold up a step (measured: 164 ms stalls)
    driver += ["--rt-priority", str(max(cfg.rt_priority - 1, 1) if cfg.rt_priority else 0)]
    driver += (["--model", str(cfg.model)] if cfg.model else []) + (
        ["--faults", cfg.faults] if cfg.faults else []
    )
    return {
        "robot": common + robot,
        "driver": common + driver,
        "operator": common + ["--seed", str(cfg.seed)],
    }


def default_channel(cfg: RunConfig) -> str:
    """The channel the nodes of ``cfg`` meet on: ``cfg.channel``, else a fresh local one
    (``hil-PID``) or ``vcan0``."""
    return cfg.channel or (f"hil-{os.getpid()}" if cfg.interface == "local" else "vcan0")


def run_processes(
    cfg: RunConfig, *, timeout_s: float | None = None, progress: bool = False
) -> RunReport:
    """Run ``cfg`` with every node in its own process; the :class:`~hil.run.report.RunReport` of
    :func:`hil.run.run`, with ``processes`` true and ``nodes`` the three node reports. Real time
    only (``cfg.realtime`` is implied): the result is not bit-reproducible.

    ``cfg.interface`` must cross processes (``"local"`` or ``"socketcan"``); ``operator``,
    ``switch``, ``record_paths``, ``belief`` and ``controller`` overrides other than ``split``
    are lockstep-only and refused. With ``cfg.rt_priority`` the robot runs under
    ``SCHED_FIFO`` at that priority and the driver one below it. ``cfg.robot_cpu`` pins the
    robot to that CPU and the other nodes to the rest (:func:`node_cpus`).
    ``cfg.max_wall_s`` ends the session after that long (the robot drops the unfinished trial
    and announces the end; for soaks), whatever ``rounds`` says. ``cfg.log``: a python-can log
    of every frame on the bus (wall-clock time stamps), written by a listener in this process.
    ``timeout_s``: wall-clock limit for the whole run (default: generous, from ``rounds`` and
    ``max_trial_s``); past it the nodes are stopped and :class:`~rtctl.errors.RtctlError`
    raised. ``progress``: a progress bar over the trials the robot reports, on stderr.
    """
    _refuse_unsupported(cfg)
    channel = default_channel(cfg)
    if timeout_s is None:
        per_round = len(cfg.cubes) * (cfg.max_trial_s + 5.0)
        timeout_s = 60.0 + (cfg.max_wall_s or cfg.rounds * per_round)
    args = _node_args(cfg, channel, timeout_s)
    cpus = node_cpus(cfg)
    logging = _start_log(cfg.interface, channel, cfg.log) if cfg.log else None
    try:
        rep = _launch(args, timeout_s, cfg.rounds * len(cfg.cubes) if progress else None, cpus)
    finally:
        if logging is not None:
            notifier, logger, bus, _ = logging
            notifier.stop()
            logger.stop()
            bus.shutdown()
    r, d, o = rep["robot"], rep["driver"], rep["operator"]
    if not r["done"] or (cfg.max_wall_s is None and r["rounds_completed"] < cfg.rounds):
        raise RtctlError(f"hil.robot stopped before the last trial ({len(r['trials'])} done)")
    stats = dict(r["realtime"])
    setup = stats.pop("setup", None)
    return RunReport.build(
        cfg,
        channel,
        [Trial(**t) for t in r["trials"]],
        robot=r,
        driver=d,
        operator_sent=o["frames_sent"],
        cycles=stats["cycles"],
        faults=d["faults"],
        logged_frames=None if logging is None else logging[3].n,
        realtime=realtime_report(stats, setup),
        processes=True,
        nodes=rep,
        auth=merge_auth({n: r.get("auth") for n, r in rep.items()}),
    )


def _trials_done(f) -> int:
    """Trials the robot process has reported on its stderr so far (``hil.robot: trial N: ``)."""
    f.flush()
    with open(f.name, "rb") as g:
        return sum(line.startswith(b"hil.robot: trial ") for line in g)


def _tail(f) -> str:
    f.seek(0)
    return " | ".join(f.read().decode(errors="replace").strip().splitlines()[-5:])


def _launch(
    args: dict[str, list[str]],
    timeout_s: float,
    trials: int | None,
    cpus: dict[str, set[int]] | None = None,
) -> dict[str, dict]:
    """Start the node processes, wait for them, return their JSON reports by node; with
    ``trials``, a progress bar over that many trials (counted in the robot's stderr); with
    ``cpus``, each node pinned to its CPUs as it starts (before its imports are done, so the
    driver's prediction child, started later, inherits the driver's)."""
    from rtctl.progress import Progress

    bar = Progress(trials, desc="hil processes", unit="trial") if trials else None
    with tempfile.TemporaryDirectory(prefix="rtctl-hil-") as tmp:
        out = {n: Path(tmp) / f"{n}.json" for n in NODES}
        procs: dict[str, subprocess.Popen] = {}
        errs = {n: open(Path(tmp) / f"{n}.err", "w+b") for n in out}  # noqa: SIM115
        try:
            for n in ("driver", "operator", "robot"):
                cmd = [sys.executable, "-m", f"hil.{n}", *args[n], "--out", str(out[n])]
                procs[n] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errs[n])
                if cpus is not None:
                    os.sched_setaffinity(procs[n].pid, cpus[n])
            t0 = time.monotonic()
            while any(p.poll() is None for p in procs.values()):
                failed = [n for n, p in procs.items() if p.returncode not in (None, 0)]
                if failed or time.monotonic() - t0 > timeout_s + 30:
                    n = failed[0] if failed else "robot"
                    why = f"exited with {procs[n].returncode}" if failed else "timed out"
                    raise RtctlError(f"hil.{n} {why}: {_tail(errs[n])}")
                if bar is not None:
                    bar.update(_trials_done(errs["robot"]) - bar.done)
                time.sleep(0.1)
            for n, p in procs.items():
                if p.returncode != 0 or not out[n].exists():
                    raise RtctlError(f"hil.{n} exited with {p.returncode}: {_tail(errs[n])}")
            return {n: json.loads(out[n].read_text()) for n in out}
        finally:
            if bar is not None:
                bar.close()
            for p in procs.values():
                if p.poll() is None:
                    p.terminate()
                    try:
                        p.wait(5)
                    except subprocess.TimeoutExpired:
                        p.kill()
            for f in errs.values():
                f.close()
