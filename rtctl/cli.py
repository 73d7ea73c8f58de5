"""The ``rtctl`` command line.

Subcommands import what they need when they run, so ``rtctl --help`` and the deploy-side
commands never load torch or pybullet.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Sequence
from importlib.metadata import entry_points
from pathlib import Path

from rtctl.cli_support import Interrupted, with_defaults
from rtctl.errors import RtctlError
from rtctl.splits import HELDOUT_FAMILIES, HELDOUT_STYLES

#: Exit status of a refused input (argparse's too) and of an interrupted run (128 + SIGINT).
EXIT_REFUSED, EXIT_INTERRUPTED = 2, 130


def _format_info(path: str, stats: dict, manifest: dict | None) -> str:
    L, sp, eh = stats["length"], stats["speed_10hz"], stats["end_height"]
    s, e = stats["start_xyz"], stats["end_xyz"]
    lines = [
        f"{path}",
        f"  trajectories      {stats['count']}  "
        f"({stats['ticks']} ticks at {stats['frequency_hz']} Hz)",
        f"  length [ticks]    min {L['min']}  median {L['median']:g}  max {L['max']}"
        f"  (5-95 %: {L['p5']:g}-{L['p95']:g})",
        "  start xyz [m]     5 %: "
        + " ".join(f"{v:+.3f}" for v in s["p5"])
        + "   95 %: "
        + " ".join(f"{v:+.3f}" for v in s["p95"]),
        "  end xyz [m]       5 %: "
        + " ".join(f"{v:+.3f}" for v in e["p5"])
        + "   95 %: "
        + " ".join(f"{v:+.3f}" for v in e["p95"]),
        f"  end height [m]    min {eh['min']:.3f}  median {eh['p50']:.3f}  max {eh['max']:.3f}",
        f"  speed @10 Hz      median {sp['p50']:.3f}  95 % {sp['p95']:.3f}  "
        f"max {sp['max']:.3f} m/s",
    ]
    if manifest is not None:
        lines.append(
            f"  discarded         {manifest['discarded']} of {manifest['attempts']} attempts "
            f"({100 * manifest['discard_rate']:.1f} %)"
        )
        c = manifest["config"]
        if "noise" in c:  # the MMC generator's (operator data: _operator_lines)
            lines.append(
                f"  generator         v{c['generator_version']}  seed {c['seed']}  noise "
                f"{c['noise']}  steps/tick {c['world']['steps_per_tick']}"
            )
    else:
        lines.append("  discarded         unknown (a single file carries no generator record)")
    if "split" in stats:
        sp = stats["split"]
        lines.append(
            f"  split (seed {sp['seed']})   train {sp['train']}  val {sp['val']}  test {sp['test']}"
        )
    return "\n".join(lines + _operator_lines(stats, manifest))


def _cmd_data_info(args: argparse.Namespace) -> int:
    from rtctl import data, datastats, splits

    p = Path(args.path)
    ts = data.require(data.load(p), p, 1, "`rtctl data info`")
    stats = datastats.statistics(ts)
    if len(ts) >= 3:
        split = splits.split(ts)
        stats["split"] = {"seed": splits.SPLIT_SEED} | {k: len(v) for k, v in split.items()}
    manifest = data.read_manifest(p) if p.is_dir() else None
    if args.json:
        out = {"path": str(p), "statistics": stats}
        if manifest is not None:
            out |= {k: manifest[k] for k in ("attempts", "discarded", "discard_rate", "config")}
        print(json.dumps(out, indent=1))
    else:
        print(_format_info(str(p), stats, manifest))
    return 0


def _operator_lines(stats: dict, manifest: dict | None) -> list[str]:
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
    ob = op.get("obstacles")
    if ob is not None and ob["trajectories"]:
        lo, hi = ob["top_m"]
        lines.append(
            f"  obstacles         {ob['trajectories']} trajectories with boxes (up to "
            f"{ob['max_boxes']} a table), tops {lo:.2f}-{hi:.2f} m"
        )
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
            f"  held out (test)   {sp['test_heldout']}: styles {','.join(HELDOUT_STYLES)}, "
            f"families {','.join(HELDOUT_FAMILIES)}; test also {sp['test_seen']} seen"
        )
    return lines


#: The entry-point group through which each layer adds its subcommands (``register(sub)``):
#: the generators', the offline side's and the studies' (pyproject.toml).
COMMANDS_GROUP = "rtctl.commands"


def _register_layers(sub) -> None:
    """Each installed layer's subcommands, in the order of their entry points' names."""
    for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        ep.load()(sub)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs)."""
    parser = argparse.ArgumentParser(
        prog="rtctl",
        description="Robot Trajectron shared control: data, training, export and deployment.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    _register_layers(sub)

    d = sub.add_parser("data", help="inspect datasets", description="Inspect trajectory datasets.")
    dsub = d.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    dsub.required = True
    info = dsub.add_parser(
        "info",
        help="print statistics of a dataset directory or .npz file",
        description="Count, rate, lengths, start/end regions, 10 Hz speeds and discard rate of a "
        "dataset directory (manifest.json + shards) or a single interchange .npz file.",
    )
    info.add_argument("path", help="dataset directory or .npz file")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(func=_cmd_data_info)
    return with_defaults(parser)


def _lead() -> str:
    """A newline on a terminal, where a progress bar may hold the line; nothing elsewhere."""
    return "\n" if getattr(sys.stderr, "isatty", lambda: False)() else ""


def _raise_interrupt(signum: int, frame: object) -> None:
    """SIGTERM stops a command like Ctrl-C (a message, status 130), not silently."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rtctl`` console script.

    Exit status: 0 done; 2 a refused input or output (one line on stderr: ``rtctl: error:
    ...``, from argparse too); 130 stopped by Ctrl-C or SIGTERM (one line: what was kept, how
    to go on); 1 an operating-system error while writing (one line).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    own_sigterm = args.command != "study" and threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if own_sigterm else None
    try:
        return int(args.func(args))
    except RtctlError as exc:
        print(f"rtctl: error: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except Interrupted as exc:
        print(f"{_lead()}rtctl: interrupted; {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        hint = getattr(args, "on_interrupt", "nothing was written; rerun the same command")
        print(f"{_lead()}rtctl: interrupted; {hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:  # a disk that fills up, a file that vanishes mid-run
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"rtctl: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    finally:
        if own_sigterm:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
