"""``rtctl generate``: the generators' command, registered with ``rtctl`` by this package
(the ``rtctl.commands`` entry point), and its options. argparse only at import: the
generators load when the command runs."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from rtctl import vocab
from rtctl.argtypes import nonneg_int, positive_int
from rtctl.cli_support import check_output, extra
from rtctl.errors import ConfigError
from rtctl.progress import plural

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
    styles, modes = names_of(vocab.OPERATOR_STYLES), names_of(vocab.ASSIST_MODES)
    g.add_argument(
        "--styles",
        type=styles,
        help="operators: styles, A,B (default the project's seven, rtctl.vocab.DATA_STYLES)",
    )
    g.add_argument("--modes", type=modes, help="operators: assistance modes (default all)")
    g.add_argument(
        "--families",
        type=names_of(vocab.SCENE_FAMILIES),
        help="operators: scene families, A,B (default the five open tables, "
        "rtctl.vocab.DATA_FAMILIES; obstacles on request)",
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


def register(sub) -> None:
    """Add ``rtctl generate`` to the ``rtctl`` subcommands ``sub``."""
    g = sub.add_parser(
        "generate",
        help="generate Traj100k-style reaching trajectories (PyBullet Panda + MMC)",
        description=(
            "Generate noisy 20 Hz MMC reaching motions of a PyBullet Panda into a directory of "
            ".npz shards plus manifest.json. Same seed and shard size -> identical shard files, "
            "whatever the number of workers. Interrupted runs resume: rerun the same command; "
            "finished shards are verified by sha256 and kept."
        ),
    )
    g.add_argument("--n", type=positive_int, help="mmc: trajectories to keep")
    g.add_argument("--out", required=True, help="output directory")
    g.add_argument("--workers", type=positive_int, default=1, help="worker processes (default 1)")
    g.add_argument("--seed", type=nonneg_int, default=0, help="master seed (default 0)")
    g.add_argument(
        "--noise",
        choices=("code", "paper", "none"),
        default="code",
        help="twist noise: 'code' = v*(1+0.5U(-1,1)) per component (authors' code, default); "
        "'paper' = v + z|v| (as the paper writes); 'none'",
    )
    g.add_argument(
        "--shard-size", type=positive_int, help="trajectories per shard (500; operators 100)"
    )
    g.add_argument(
        "--steps-per-tick",
        type=positive_int,
        default=5,
        help="10 ms physics steps per 20 Hz tick (default 5; 6-7 mimic the authors' GUI lag)",
    )
    add_options(g)
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_generate, on_interrupt="rerun the same command to resume")


def _cmd_generate(args: argparse.Namespace) -> int:
    check(args, getattr(args, "argv", []))
    check_output(args.out, "--out", directory=True)
    if args.source == "operators":
        print(extra("datagen.operators", "sim", "generate").command(args))
        return 0
    datagen = extra("datagen.reaching", "sim", "generate")
    WorldConfig = extra("hil.world.panda", "sim", "generate").WorldConfig
    config = datagen.GeneratorConfig(
        n=args.n,
        seed=args.seed,
        noise=args.noise,
        shard_size=args.shard_size or 500,
        world=WorldConfig(steps_per_tick=args.steps_per_tick),
    )
    datagen.check_out(args.out, config)
    m = datagen.generate(
        config, args.out, workers=args.workers, progress=not args.quiet, ray=args.ray
    )
    print(
        f"{args.out}: {plural(m['count'], 'trajectory', 'trajectories')} in "
        f"{plural(len(m['shards']), 'shard')}, "
        f"{m['discarded']} of {plural(m['attempts'], 'attempt')} discarded "
        f"({100 * m['discard_rate']:.1f} %), "
        f"this run {m['wall_s_last_run']:.1f} s"
    )
    return 0
