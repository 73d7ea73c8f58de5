"""The command line of ``python -m hil.run`` (its options, checks and messages; the run itself
is :func:`hil.run.run`): what the options mean, how an option's error reads, which bus."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.config import RunConfig

#: ``--model``'s default: the shipped model, found from this file (not the working directory).
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "models" / "rt-operators.onnx"
#: The option that sets each RunConfig field (the one-line errors name the option).
_OPTIONS = {
    "mode": "--mode",
    "rounds": "--rounds",
    "seed": "--seed",
    "rate_hz": "--rate",
    "max_trial_s": "--max-trial-s",
    "channel": "--channel",
    "faults": "--faults",
    "spin_us": "--spin-us",
    "rt_priority": "--rt-priority",
    "auth_key": "--auth-key",
}


def parser(description: str | None = None) -> argparse.ArgumentParser:
    """The options (``description``: hil.run's module docstring, the ``--help`` text)."""
    ap = argparse.ArgumentParser(
        prog="python -m hil.run",
        description=description,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--mode", choices=("rt", "maxent", "teleop"), default="rt")
    ap.add_argument(
        "--model",
        default=None,
        help="exported RT model (--mode rt; default: the repository's models/rt-operators.onnx)",
    )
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
    ap.add_argument(
        "--auth-key",
        metavar="SOURCE",
        help="authenticated frames (hil/secoc.py: freshness + truncated HMAC on every frame "
        "that moves the arm) under the key in this file, or env:NAME (an environment "
        "variable; 'env': RTCTL_CAN_KEY); make one with python -m hil.secoc --new-key FILE",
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
    ap.add_argument(
        "--quiet", action="store_true", help="no progress bar (--json implies it) and no notices"
    )
    ap.add_argument("--out", help="also write the JSON here")
    return ap


def bus(args: argparse.Namespace) -> tuple[str, str | None, str | None]:
    """The interface and channel: as given, else SocketCAN where the kernel has it; and the
    notice that says why not, shown after the run (None: none), so that an error stays the
    only line."""
    from hil.bus import choose_interface, socketcan_available, socketcan_help
    from rtctl.errors import ConfigError

    if args.interface == "socketcan":
        ch = args.channel or "vcan0"
        ok, why = socketcan_available(ch)
        if not ok:
            raise ConfigError(f"--interface {socketcan_help(ch, why)}")
        return "socketcan", ch, None
    if args.interface is not None:
        return args.interface, args.channel, None
    if args.processes:
        ok, _ = socketcan_available(args.channel or "vcan0")
        return ("socketcan" if ok else "local"), args.channel, None
    iface, _, notice = choose_interface(args.channel or "vcan0")
    return iface, args.channel if iface == "socketcan" else None, notice


def model_path(args: argparse.Namespace) -> str | None:
    """The model file of mode rt, checked (onnx only, fast) before anything is built."""
    if args.mode != "rt":
        return args.model
    from rtctl.errors import ConfigError
    from rtctl.predictor import load_model

    path = Path(args.model) if args.model is not None else DEFAULT_MODEL
    if not path.is_file():
        given = f"--model {args.model}" if args.model is not None else f"default model {path}"
        raise ConfigError(
            f"{given}: no such file; export one from a checkpoint with `rtctl export "
            "models/rt-operators.pt -o models/rt-operators.onnx` (the repository ships both), "
            "or run --mode teleop or maxent, which need none"
        )
    load_model(path)
    return str(path)


def option_error(e: Exception) -> str:
    """A RunConfig error as the command line's: ``RunConfig.rate_hz=333.0; ...`` reads
    ``--rate 333.0; ...``."""
    msg = str(e)
    field_name, eq, rest = msg.removeprefix("RunConfig.").partition("=")
    option = _OPTIONS.get(field_name) if msg.startswith("RunConfig.") and eq else None
    if option is None:
        return msg
    return rest[rest.index(option) :] if option in rest else f"{option} {rest}"


def join_hint(cfg: RunConfig) -> str:
    """Where the node processes meet, and how another python-can party joins them."""
    kind = "rtctl_local" if cfg.interface == "local" else cfg.interface
    return (
        f"{cfg.interface}:{cfg.channel} (join with can.Bus(interface={kind!r}, "
        f"channel={cfg.channel!r}) or python -m can.logger -i {kind} -c {cfg.channel})"
    )


def config(
    args: argparse.Namespace, model: str | None, interface: str, channel: str | None
) -> RunConfig:
    """The run the command line asks for (RunConfig validates it)."""
    return RunConfig(
        mode=args.mode,
        model=model,
        rounds=args.rounds,
        seed=args.seed,
        rate_hz=args.rate,
        max_trial_s=args.max_trial_s,
        interface=interface,
        channel=channel,
        faults=args.faults,
        log=args.log,
        realtime=args.realtime,
        spin_us=args.spin_us,
        rt_priority=args.rt_priority,
        freeze_gc=not args.no_gc_freeze,
        auth_key=args.auth_key,
    )
