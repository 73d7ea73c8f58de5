"""What the three node processes (``python -m hil.robot|hil.driver|hil.operator``) share on
their command lines: the bus and rate options, the scene's cubes, the one-line error exit and
the JSON report. Each node's own ``main()`` lives in its module."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

from hil.bus.secoc import context, load_key, secure, wall_clock_us
from hil.bus.transport import INTERFACES
from rtctl.config import PAPER_CUBES
from rtctl.errors import ConfigError, RtctlError
from rtctl.obstacles import Box, check_boxes


def common_options(ap: argparse.ArgumentParser) -> None:
    """The options every node process takes (``hil.run.processes`` passes the same to all three)."""
    ap.add_argument(
        "--interface",
        choices=[i for i in INTERFACES if i != "virtual"],  # virtual lives in one process
        default="socketcan",
        help="socketcan (kernel CAN, e.g. vcan0) or local (hil/bus/localbus.py, no kernel CAN)",
    )
    ap.add_argument("--channel", default="vcan0", help="SocketCAN device or local channel name")
    ap.add_argument("--rate", type=float, default=250.0, help="control and state rate [Hz]")
    ap.add_argument("--max-wall-s", type=float, default=None, help="stop after this long")
    ap.add_argument("--idle-s", type=float, default=20.0, help="stop when the bus is silent")
    ap.add_argument(
        "--cubes",
        type=parse_cubes,
        default=PAPER_CUBES,
        help="the scene's cube centres [m] as JSON, e.g. '[[0.5, 0.1, 0.03], ...]' "
        "(default: the paper's four)",
    )
    ap.add_argument(
        "--obstacles",
        type=parse_obstacles,
        default=(),
        help="the scene's boxes [m] as JSON, e.g. '[{\"centre\": [0.5, 0, 0.1], "
        '"half_extents": [0.03, 0.1, 0.1]}]\' (default: none)',
    )
    ap.add_argument("--out", help="write this node's JSON report here")
    ap.add_argument(
        "--auth-key",
        metavar="SOURCE",
        help="authenticated frames (hil/bus/secoc.py) under the key in this file, or env:NAME "
        "(the environment variable NAME; 'env': RTCTL_CAN_KEY); never the key itself",
    )
    ap.add_argument(
        "--auth-run",
        metavar="HEX",
        help="the run's nonce, bound into every MAC with the channel (hil.run draws one per "
        "run; nodes started by hand: the same for all three, or none)",
    )


def secure_bus(bus, args: argparse.Namespace):
    """The node's bus: ``bus`` itself, or with ``--auth-key`` a :class:`hil.bus.secoc.SecureBus`
    over it, fresh by the wall clock, bound to ``--channel`` and ``--auth-run``."""
    if not args.auth_key:
        return bus

    try:
        key = load_key(args.auth_key)
        ctx = context(args.channel, args.auth_run)
    except BaseException:
        bus.shutdown()
        raise
    return secure(bus, key, wall_clock_us, ctx)


def auth_of(buses: dict) -> dict | None:
    """A run's ``auth`` report from its nodes' buses ({node: bus}): :func:`merge_auth` of
    their :func:`auth_report`."""
    return merge_auth({node: auth_report(bus) for node, bus in buses.items()})


def merge_auth(reports: dict) -> dict | None:
    """A run's ``auth`` report from its nodes' :func:`auth_report` ({node: report or None}):
    the key's id and each node's refusals by reason (``None``: plain mode)."""
    if all(r is None for r in reports.values()):
        return None
    key_ids = {r["key_id"] for r in reports.values() if r is not None}
    out: dict = {"key_id": key_ids.pop() if len(key_ids) == 1 else sorted(key_ids)}
    return out | {n: r and r["rejected_by_reason"] for n, r in reports.items()}


def auth_report(bus) -> dict | None:
    """What a node's authentication layer refused, by reason, and the key's id (``None``:
    plain mode)."""
    if not getattr(bus, "authenticates", False):
        return None
    return {"key_id": bus.auth.key_id, "rejected_by_reason": dict(bus.counts)}


def parse_cubes(text: str) -> tuple[tuple[float, float, float], ...]:
    """``--cubes`` JSON ``[[x, y, z], ...]`` [m] -> a tuple of triples."""
    try:
        rows = [[float(v) for v in c] for c in json.loads(text)]
    except (ValueError, TypeError) as e:
        raise ConfigError(f"--cubes {text!r}: expected JSON [[x, y, z], ...] ({e})") from None
    if not rows or any(len(c) != 3 for c in rows):
        raise ConfigError(f"--cubes {text!r}: expected one or more [x, y, z] triples")
    if len(rows) > 8:
        raise ConfigError(f"--cubes: {len(rows)} cubes; a Scene frame names at most 8")
    if not all(math.isfinite(v) for c in rows for v in c):
        raise ConfigError(f"--cubes {text!r}: expected finite coordinates [m]")
    return tuple((x, y, z) for x, y, z in rows)


def parse_obstacles(text: str) -> tuple[Box, ...]:
    """``--obstacles`` JSON ``[{"centre": [x, y, z], "half_extents": [hx, hy, hz]}, ...]``
    [m] -> checked boxes (:func:`rtctl.obstacles.check_boxes`)."""
    try:
        items = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"--obstacles {text!r}: expected JSON boxes ({e})") from None
    return check_boxes(items, "--obstacles box")


def obstacles_arg(boxes) -> str:
    """The ``--obstacles`` text of ``boxes``."""
    return json.dumps([b.to_json() for b in boxes])


def cubes_arg(cubes) -> str:
    """The ``--cubes`` text of ``cubes``."""
    return json.dumps([[float(v) for v in c] for c in cubes])


def guarded(node: str, fn: Callable[[list[str] | None], int], argv: list[str] | None) -> int:
    """Run a node's ``main``; the project's errors end it with one line and exit status 2."""
    try:
        return fn(argv)
    except RtctlError as e:
        sys.stderr.write(f"hil.{node}: {e}\n")
        return 2


def write_report(report: dict, out: str | None) -> None:
    """Write a node's JSON report to ``out`` (atomically) or to stdout, with the CPUs the
    node's process was allowed (``cpus``; ``hil.run --robot-cpu``)."""
    if hasattr(os, "sched_getaffinity"):
        report = {**report, "cpus": sorted(os.sched_getaffinity(0))}
    text = json.dumps(report, indent=1) + "\n"
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(out).with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(out)
    else:
        sys.stdout.write(text)
