"""Start the three HIL node processes on one bus and merge their reports (``hil.run --processes``).

Each node is its own ``python -m hil.robot|hil.driver|hil.operator`` process (hil/nodes.py);
this module only launches them, waits, and folds the three JSON reports into the shape
:func:`hil.run.run` returns, so a study or a test reads both the same way. If a node fails, the
others are stopped and the error names the node and ends with its last stderr lines.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rtctl.errors import RtctlError


def _start_log(interface: str, channel: str, path: str):
    """A listener on the bus writing every frame to ``path`` (any python-can log format)."""
    import can

    from hil.bus import make_bus

    class Count(can.Listener):
        n = 0

        def on_message_received(self, msg: can.Message) -> None:
            self.n += 1

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    (bus,), _ = make_bus(interface, channel, 1)
    logger, count = can.Logger(str(path)), Count()
    return can.Notifier(bus, [logger, count]), logger, bus, count


def run_processes(
    mode: str = "rt",
    model: str | None = "models/rt-traj100k.onnx",
    rounds: int = 1,
    seed: int = 0,
    rate_hz: float = 250.0,
    max_trial_s: float = 40.0,
    interface: str = "local",
    channel: str | None = None,
    faults: str | None = None,
    rt_priority: int = 0,
    spin_us: float = 500.0,
    timeout_s: float | None = None,
    session_s: float | None = None,
    log: str | None = None,
) -> dict:
    """Run ``rounds`` rounds with every node in its own process; returns :func:`hil.run.run`'s
    keys (``trials``, ``summary``, ``robot``, ``driver``, ``realtime``, ...) plus
    ``processes: True``. Real time only: the result is not bit-reproducible.

    ``timeout_s``: wall-clock limit for the whole run (default: generous, from ``rounds`` and
    ``max_trial_s``); past it the nodes are stopped and :class:`~rtctl.errors.RtctlError` raised.
    ``session_s``: end the session after this long instead (the robot drops the unfinished trial
    and announces the end; for soaks), whatever ``rounds`` says. ``log``: a python-can log of
    every frame on the bus (wall-clock time stamps), written by a listener in this process.
    """
    import json

    from hil.trial import summarize

    if interface not in ("local", "socketcan"):
        raise RtctlError(
            f"interface {interface!r}: separate processes need a bus between processes "
            "(socketcan, or local)"
        )
    channel = channel or (f"hil-{os.getpid()}" if interface == "local" else "vcan0")
    if timeout_s is None:
        timeout_s = 60.0 + (session_s if session_s else 4 * rounds * (max_trial_s + 5.0))
    common = ["--interface", interface, "--channel", channel, "--rate", f"{rate_hz:g}"]
    common += ["--max-wall-s", f"{timeout_s:g}"]
    with tempfile.TemporaryDirectory(prefix="rtctl-hil-") as tmp:
        out = {n: Path(tmp) / f"{n}.json" for n in ("robot", "driver", "operator")}
        args = {
            "robot": [
                "--rounds",
                str(rounds),
                "--max-trial-s",
                f"{max_trial_s:g}",
                "--rt-priority",
                str(rt_priority),
                "--spin-us",
                f"{spin_us:g}",
            ]
            + (["--session-s", f"{session_s:g}"] if session_s else []),
            "driver": ["--mode", mode, "--seed", str(seed)]
            + (["--model", str(model)] if model else [])
            + (["--faults", faults] if faults else []),
            "operator": ["--seed", str(seed)],
        }
        procs: dict[str, subprocess.Popen] = {}
        logging = _start_log(interface, channel, log) if log else None
        errs = {n: open(Path(tmp) / f"{n}.err", "w+b") for n in out}  # noqa: SIM115
        try:
            for n in ("driver", "operator", "robot"):
                cmd = [sys.executable, "-m", f"hil.{n}", *common, *args[n], "--out", str(out[n])]
                procs[n] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errs[n])
            t0 = time.monotonic()
            while any(p.poll() is None for p in procs.values()):
                failed = [n for n, p in procs.items() if p.returncode not in (None, 0)]
                if failed or time.monotonic() - t0 > timeout_s + 30:
                    n = failed[0] if failed else "robot"
                    errs[n].seek(0)
                    tail = errs[n].read().decode(errors="replace").strip().splitlines()[-5:]
                    why = f"exited with {procs[n].returncode}" if failed else "timed out"
                    raise RtctlError(f"hil.{n} {why}: " + " | ".join(tail))
                time.sleep(0.1)
            for n, p in procs.items():
                if p.returncode != 0 or not out[n].exists():
                    errs[n].seek(0)
                    tail = errs[n].read().decode(errors="replace").strip().splitlines()[-5:]
                    raise RtctlError(f"hil.{n} exited with {p.returncode}: " + " | ".join(tail))
            rep = {n: json.loads(out[n].read_text()) for n in out}
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.terminate()
                    try:
                        p.wait(5)
                    except subprocess.TimeoutExpired:
                        p.kill()
            for f in errs.values():
                f.close()
            if logging is not None:
                notifier, logger, bus, count = logging
                notifier.stop()
                logger.stop()
                bus.shutdown()
    r, d, o = rep["robot"], rep["driver"], rep["operator"]
    if not r["done"] or (session_s is None and r["rounds_completed"] < rounds):
        raise RtctlError(f"hil.robot stopped before the last trial ({len(r['trials'])} done)")
    trials = r["trials"]
    return {
        "mode": mode,
        "model": model if mode == "rt" else None,
        "seed": seed,
        "rate_hz": rate_hz,
        "interface": interface,
        "channel": channel,
        "processes": True,
        "trials": trials,
        "summary": summarize(trials, rounds),
        "robot": {
            "mode": r["mode"],
            "accepted": r["accepted"],
            "rejected": r["rejected"],
            "rejected_by_reason": r["rejected_by_reason"],
            "late_commands": r["late_commands"],
        },
        "driver": d["driver"],
        "driver_log_steps": d["driver_log_steps"],
        "cycles": r["realtime"]["cycles"],
        "faults": d["faults"],
        "frames": {
            "robot_sent": r["frames_sent"],
            "robot_received": r["accepted"] + r["rejected"],
            "driver_sent": d["driver"]["tx_command"],
            "driver_received": d["driver"]["rx_state"] + d["driver"]["rx_buttons"],
            "operator_sent": o["frames_sent"],
        },
        "realtime": {
            "deadline_misses": r["realtime"]["misses"],
            "worst_lateness_ms": r["realtime"]["worst_lateness_ms"],
            **r["realtime"],
        },
        "step_latency_us": d["step_latency_us"],
        "nodes": rep,
        "logged_frames": None if logging is None else logging[3].n,
    }
