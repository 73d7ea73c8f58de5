"""``rtctl generate``'s options for operator data (``--source operators``,
:mod:`datagen.operators`), apart from :mod:`rtctl.cli` so it stays small. argparse only: the
generator itself is imported by the command when it runs."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from rtctl import data
from rtctl.argtypes import positive_int
from rtctl.errors import ConfigError

SOURCES = ("mmc", "operators")
#: Options of one source only: name -> source.
_ONLY = {"n": "mmc", "trials": "operators", "styles": "operators", "modes": "operators"}
_ONLY |= {"families": "operators", "rate": "operators", "model": "operators"}


def names_of(known: tuple[str, ...]) -> Callable[[str], tuple[str, ...]]:
    """An argparse type: a comma-separated list of distinct names among ``known``."""

    def parse(text: str) -> tuple[str, ...]:
        got = tuple(s.strip() for s in text.split(",") if s.strip())
        bad = [g for g in got if g not in known]
        if not got or bad or len(set(got)) < len(got):
            what = f"unknown {', '.join(bad)}; " if bad else ""
            raise argparse.ArgumentTypeError(
                f"{what}expected distinct names among {','.join(known)} (comma-separated)"
            )
        return got

    return parse


def rate_hz(text: str) -> float:
    """An argparse type: a control rate [Hz] that is a multiple of 20 Hz, at least 40."""
    try:
        r = float(text)
    except ValueError:
        r = float("nan")
    if not (r >= 40 and r % 20 == 0):
        raise argparse.ArgumentTypeError(
            f"expected a multiple of 20 Hz >= 40 (the 20 Hz record), got {text!r}"
        )
    return r


def split_address(text: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``--ray`` cluster address (``HOST:PORT``, ``[IPv6]:PORT`` or
    ``ray://HOST:PORT``); ``None`` for ``auto`` and ``local``, which name no address.

    Raises:
        ValueError: not ``HOST:PORT``, or a port outside 1..65535.
    """
    if text in ("auto", "local"):
        return None
    host, colon, port = text.removeprefix("ray://").rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    digits = port.isascii() and port.isdigit()
    if not colon or not host or not digits or not 1 <= int(port) <= 65535:
        raise ValueError(f"expected auto, local or HOST:PORT (a port in 1..65535), got {text!r}")
    return host, int(port)


def ray_address(text: str) -> str:
    """An argparse type: ``--ray``'s address (:func:`split_address`), as given."""
    try:
        split_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_options(g: argparse.ArgumentParser) -> None:
    """Add ``--source`` and the operator generator's options to ``rtctl generate``."""
    g.add_argument(
        "--source",
        choices=SOURCES,
        default="mmc",
        help="mmc: the MMC reaching motions (default); operators: the simulated operator "
        "styles drive the Panda in teleop and assisted modes (datagen/operators.py)",
    )
    g.add_argument("--trials", type=positive_int, help="operators: trials (trajectories) to make")
    styles, modes = names_of(data.OPERATOR_STYLES), names_of(data.ASSIST_MODES)
    g.add_argument(
        "--styles",
        type=styles,
        help="operators: styles, A,B (default the project's seven, rtctl.data.DATA_STYLES)",
    )
    g.add_argument("--modes", type=modes, help="operators: assistance modes (default all)")
    g.add_argument(
        "--families", type=names_of(data.SCENE_FAMILIES), help="operators: scene families"
    )
    g.add_argument("--rate", type=rate_hz, default=100.0, help="operators: control rate [Hz]")
    g.add_argument("--model", help="operators: RT model (default rt-traj100k)")
    g.add_argument(
        "--ray",
        nargs="?",
        const="auto",
        type=ray_address,
        metavar="auto|local|ADDRESS",
        help="one Ray task per shard (the scale extra): auto = the cluster `ray start` made "
        "(default), ADDRESS = its head's host:port, local = a Ray on this machine of --workers "
        "CPUs; shards come back here, byte-identical to --workers N",
    )


def check(args: argparse.Namespace, given: list[str]) -> None:
    """Refuse options of the other source and a missing count, in one line each. ``given``:
    the command line (what was typed, not argparse's defaults)."""
    for name, source in _ONLY.items():
        typed = any(a == f"--{name}" or a.startswith(f"--{name}=") for a in given)
        if typed and args.source != source:
            raise ConfigError(f"--{name} is for --source {source}, not --source {args.source}")
    workers = any(a == "--workers" or a.startswith("--workers=") for a in given)
    if getattr(args, "ray", None) not in (None, "local") and workers:
        raise ConfigError(
            f"--workers is for the local pool or --ray local; with --ray {args.ray} the "
            "cluster's CPUs set the parallelism"
        )
    count = "n" if args.source == "mmc" else "trials"
    if getattr(args, count) is None:
        raise ConfigError(f"--source {args.source} needs --{count} (how many to make)")


def info_lines(stats: dict, manifest: dict | None) -> list[str]:
    """``rtctl data info``'s lines for operator data (none for other sets)."""
    op = stats.get("operator")
    if op is None:
        return []

    def counts(key: str) -> str:
        return "  ".join(f"{k} {v}" for k, v in op.get(key, {}).items())

    lines = [
        f"  styles            {counts('style')}",
        f"  assist modes      {counts('assist_mode')}",
        f"  scene families    {counts('scene_family')}",
        f"  trials            success {100 * op['success_rate']:.1f} %  time-outs "
        f"{op['timeouts']}  intent switches {op['switches']}  cubes {op['cubes']['min']}-"
        f"{op['cubes']['max']}  input held {100 * op['input_share']:.0f} % of ticks",
    ]
    if manifest is not None and manifest.get("generator") == "hil.human":
        lines.append("  recorded          a person at the controls (hil.run --record, the HIL)")
    elif manifest is not None:
        c = manifest["config"]
        lines.append(
            f"  generator         operators v{c['generator_version']}  seed {c['seed']}  "
            f"{c['rate_hz']:g} Hz  (datagen.operators, kinematic)"
        )
    if "split" in stats:
        sp = stats["split"]
        lines.append(
            f"  held out (test)   {sp['test_heldout']}: styles {','.join(data.HELDOUT_STYLES)}, "
            f"families {','.join(data.HELDOUT_FAMILIES)}; test also {sp['test_seen']} seen"
        )
    return lines
