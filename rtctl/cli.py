"""The ``rtctl`` command line.

Subcommands import what they need when they run, so ``rtctl --help`` and the deploy-side
commands never load torch or pybullet.
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from rtctl import anchor_cli, generate_options, train_options
from rtctl.argtypes import nonneg_int as _nonneg_int
from rtctl.argtypes import positive_int as _positive_int
from rtctl.cli_support import check_output, with_defaults
from rtctl.cli_support import extra as _extra
from rtctl.errors import ConfigError, RtctlError
from rtctl.models import SHIPPED
from rtctl.progress import plural

#: Exit status of a refused input (argparse's too) and of an interrupted run (128 + SIGINT).
EXIT_REFUSED, EXIT_INTERRUPTED = 2, 130


def _cmd_generate(args: argparse.Namespace) -> int:
    generate_options.check(args, getattr(args, "argv", []))
    check_output(args.out, "--out", directory=True)
    if args.source == "operators":
        print(_extra("datagen.operators", "sim", "generate").command(args))
        return 0
    datagen = _extra("datagen.reaching", "sim", "generate")
    WorldConfig = _extra("hil.world.panda", "sim", "generate").WorldConfig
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


#: ``rtctl train``'s epochs without ``--epochs``; with ``--max-minutes`` alone, UNTIL_CAP.
DEFAULT_EPOCHS, UNTIL_CAP = 10, 1_000_000


def _epochs(args: argparse.Namespace) -> int:
    """``--epochs``, or its default: 10, or until the time cap when only that is given."""
    if args.epochs is not None:
        return int(args.epochs)
    return UNTIL_CAP if args.max_minutes is not None else DEFAULT_EPOCHS


def _cmd_train(args: argparse.Namespace) -> int:
    check_output(args.out, "--out", directory=True)
    training = _extra("export.train", "train", "train")
    cfg = training.TrainConfig(
        model=args.model,
        epochs=_epochs(args),
        seed=args.seed,
        max_minutes=args.max_minutes,
        threads=args.threads,
        batch_size=args.batch_size,
    )
    cfg = training.apply_overrides(cfg, args.set)
    command = "rtctl " + shlex.join(args.argv)
    resume = command if args.resume else command + " --resume"
    ckpt = Path(args.out) / "checkpoint.pt"
    try:
        rec = training.train(
            args.data,
            args.out,
            cfg,
            resume=args.resume,
            command=command,
            progress=not args.quiet,
            mix=args.mix,
            init=args.init,
        )
    except KeyboardInterrupt:  # a second Ctrl-C, or one before the training loop
        if ckpt.is_file():
            raise _Interrupted(
                f"{ckpt} keeps the last checkpoint; continue with: {resume}"
            ) from None
        raise _Interrupted("no checkpoint was written yet; rerun the same command") from None
    if rec["status"] == "interrupted":
        raise _Interrupted(f"{ckpt} keeps the run; continue with: {resume}")
    best = rec["best"]
    if best:
        m = best["val_t8_ml"]
        print(
            f"{args.out}: {rec['status']} after {plural(len(rec['epochs']), 'epoch')}, "
            f"{rec['wall_s']:.0f} s; best val ADE/FDE {m['ade_mm']:.2f}/{m['fde_mm']:.2f} mm "
            f"(epoch {best['epoch']}) -> {args.out}/model.pt"
        )
    else:
        print(f"{args.out}: {rec['status']} before the first epoch ended; continue with: {resume}")
    return 0


class _Interrupted(Exception):
    """A run stopped by Ctrl-C or SIGTERM; the message says what was kept and how to go on."""


#: Image formats ``--figure`` can write (matplotlib's, by file suffix; none means PNG).
FIGURE_SUFFIXES: tuple[str, ...] = ("", ".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg")
FIGURE_SUFFIXES += (".eps", ".ps", ".tif", ".tiff", ".webp")


def _check_evaluate_outputs(args: argparse.Namespace) -> None:
    """``rtctl evaluate``'s outputs and the --figure model, checked before the evaluation."""
    if args.out:
        if Path(args.out).suffix == ".md":
            raise ConfigError(
                f"{args.out}: --out names the JSON file (its Markdown goes beside it as .md); "
                "give it a .json name"
            )
        check_output(args.out, "--out")
        check_output(Path(args.out).with_suffix(".md"), "--out (its .md)")
    if args.figure:
        check_output(args.figure, "--figure")
        if Path(args.figure).suffix.lower() not in FIGURE_SUFFIXES:
            raise ConfigError(
                f"{args.figure}: --figure cannot write {Path(args.figure).suffix!r} images; "
                f"expected one of {', '.join(s for s in FIGURE_SUFFIXES if s)}"
            )
        if str(args.models[0]).endswith(".onnx") or args.models[0] in SHIPPED:
            raise ConfigError(
                f"--figure draws the first model, an RT checkpoint (.pt); {args.models[0]} is "
                "an ONNX graph"
            )


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    _check_evaluate_outputs(args)
    ev = _extra("export.evaluate", "train", "evaluate")
    if args.figure:
        fig = _extra("export.figures", "train", "evaluate")
        model, blob = _extra("export.checkpoint", "train", "evaluate").load(args.models[0])
        if blob["model"] != "rt":
            raise RtctlError(f"--figure draws an RT model; {args.models[0]} is {blob['model']!r}")
    result = ev.evaluate(
        args.models, args.data, args.samples, args.seed, not args.quiet, split=args.split
    )
    report = _extra("export.evaluate_report", "train", "evaluate")
    print(json.dumps(result, indent=1) if args.json else report.markdown(result))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
        Path(args.out).with_suffix(".md").write_text(report.markdown(result) + "\n")
    if args.figure:
        ts, _ = ev.evaluation_sets(args.data, args.split)
        w = ev.protocol_windows(ts, "t8")
        rows = [int(r) for r in np.linspace(0, len(w) - 1, 4)]
        names = {"model_name": args.models[0], "data_name": " + ".join(args.data)}
        print(f"wrote {fig.prediction_figure(model, w, rows, args.figure, **names)}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    out = Path(args.output) if args.output else Path(args.model).with_suffix(".onnx")
    check_output(out, "-o/--output")
    onnx_export = _extra("export.onnx", "train", "export")
    meta = onnx_export.export(
        args.model, out, horizon=args.decode_steps, decode_chunk=args.decode_chunk
    )
    print(
        f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB): K={meta['rtctl.K']}, "
        f"history {meta['rtctl.history']} x {meta['rtctl.dt_s']} s, "
        f"{plural(int(meta['rtctl.decode_steps']), 'decode step')}, opset {onnx_export.OPSET}"
    )
    return 0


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
        if "noise" in c:  # the MMC generator's (operator data: generate_options.info_lines)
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
    return "\n".join(lines + generate_options.info_lines(stats, manifest))


def _cmd_data_info(args: argparse.Namespace) -> int:
    from rtctl import data, datastats

    p = Path(args.path)
    ts = data.require(data.load(p), p, 1, "`rtctl data info`")
    stats = datastats.statistics(ts)
    if len(ts) >= 3:
        split = data.split(ts)
        stats["split"] = {"seed": data.SPLIT_SEED} | {k: len(v) for k, v in split.items()}
    manifest = data.read_manifest(p) if p.is_dir() else None
    if args.json:
        out = {"path": str(p), "statistics": stats}
        if manifest is not None:
            out |= {k: manifest[k] for k in ("attempts", "discarded", "discard_rate", "config")}
        print(json.dumps(out, indent=1))
    else:
        print(_format_info(str(p), stats, manifest))
    return 0


STUDIES = ("accuracy", "shared-autonomy", "intent", "belief")


def _cmd_study(args: argparse.Namespace) -> int:
    module = _extra(f"studies.{args.study.replace('-', '_')}.cli", "all", "study")
    return int(module.main(args.args))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs)."""
    parser = argparse.ArgumentParser(
        prog="rtctl",
        description="Robot Trajectron shared control: data, training, export and deployment.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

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
    g.add_argument("--n", type=_positive_int, help="mmc: trajectories to keep")
    g.add_argument("--out", required=True, help="output directory")
    g.add_argument("--workers", type=_positive_int, default=1, help="worker processes (default 1)")
    g.add_argument("--seed", type=_nonneg_int, default=0, help="master seed (default 0)")
    g.add_argument(
        "--noise",
        choices=("code", "paper", "none"),
        default="code",
        help="twist noise: 'code' = v*(1+0.5U(-1,1)) per component (authors' code, default); "
        "'paper' = v + z|v| (as the paper writes); 'none'",
    )
    g.add_argument(
        "--shard-size", type=_positive_int, help="trajectories per shard (500; operators 100)"
    )
    g.add_argument(
        "--steps-per-tick",
        type=_positive_int,
        default=5,
        help="10 ms physics steps per 20 Hz tick (default 5; 6-7 mimic the authors' GUI lag)",
    )
    generate_options.add_options(g)
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_generate, on_interrupt="rerun the same command to resume")

    t = sub.add_parser(
        "train",
        help="train the Robot Trajectron (or the residual-LSTM baseline)",
        description=(
            "Train on the fixed train split of one dataset or a mix (--data repeated, --mix), "
            "select on the validation split, and "
            "write OUT/model.pt (best), OUT/checkpoint.pt (resume point) and OUT/record.json. "
            "A killed run continues with --resume and ends identical to an uninterrupted one."
        ),
    )
    train_options.add_train_data(t)
    t.add_argument("--out", required=True, help="run directory, e.g. runs/rt-100k")
    t.add_argument(
        "--model",
        choices=("rt", "lstm", "mlp", "exp"),
        default="rt",
        help="rt = Robot Trajectron (default); lstm = residual LSTM; mlp = direct MLP "
        "regressor; exp = exponential-decay extrapolation (k fitted, seconds)",
    )
    t.add_argument(
        "--epochs",
        type=_positive_int,
        default=None,
        help=f"epochs to train (default {DEFAULT_EPOCHS}; with --max-minutes alone, until the "
        "time cap)",
    )
    t.add_argument("--batch-size", type=_positive_int, default=256, help="(default 256)")
    t.add_argument(
        "--max-minutes", type=float, default=None, help="stop (resumably) after this (default none)"
    )
    t.add_argument("--seed", type=_nonneg_int, default=0, help="(default 0)")
    t.add_argument(
        "--threads", type=_positive_int, default=2, help="torch intra-op threads (default 2)"
    )
    t.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting, e.g. rt.absolute_position=true, loss.prior_nll=1, lr=5e-4 "
        "(repeatable; the fields of TrainConfig, RTConfig and LossConfig)",
    )
    t.add_argument("--resume", action="store_true", help="continue the run in --out")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser(
        "evaluate",
        help="ADE/FDE, best-of-N and NLL of trained models against the baselines",
        description=(
            "Evaluate checkpoints on a dataset's test split (a directory), every trajectory of an "
            "MMC .npz file, or operator data's held-out styles and family (--split picks "
            "another part), under the t = 8 and t = 3..7 protocols; operator data also on its "
            "constant-input windows and per style. Prints a Markdown table."
        ),
    )
    e.add_argument("models", nargs="+", help="checkpoint files (.pt) or exported RT graphs (.onnx)")
    e.add_argument(
        "--data",
        action="append",
        required=True,
        help="dataset directory or .npz file; repeat it to evaluate on several joined (e.g. "
        "each of your recordings, each split by its own fixed split)",
    )
    train_options.add_evaluate_split(e)
    e.add_argument("--samples", type=_positive_int, default=20, help="N of best-of-N samples")
    e.add_argument("--seed", type=_nonneg_int, default=0, help="seed of the samples")
    e.add_argument("--json", action="store_true", help="print JSON instead of Markdown")
    e.add_argument("--out", help="also write JSON here (and the Markdown next to it)")
    e.add_argument("--figure", help="PNG of 4 t=8 windows: past, truth, most likely, samples")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_evaluate)

    x = sub.add_parser(
        "export",
        help="write an RT checkpoint as an ONNX graph for rtctl.Predictor",
        description=(
            "Export a trained RT checkpoint (.pt) to ONNX: encoder and decoder halves in one "
            "stateless graph with SI inputs and outputs, metadata naming units, dt, history and "
            "horizon, checked with onnx.checker (full check). The output appears whole or not "
            "at all."
        ),
    )
    x.add_argument("model", help="RT checkpoint, e.g. models/rt-operators/model.pt")
    x.add_argument("-o", "--output", help="output file (default: MODEL with .onnx)")
    x.add_argument(
        "--decode-steps",
        type=_positive_int,
        default=30,
        help="decoder steps in the graph (default 30 = 3 s; the first 12 are the prediction, "
        "the rest feed the table-plane goal inference)",
    )
    x.add_argument(
        "--decode-chunk",
        type=_positive_int,
        default=10,
        help="steps per call of the chunked decoder parts, which let a control loop spread "
        "one decode over several steps (default 10)",
    )
    x.set_defaults(func=_cmd_export)

    anchor_cli.add_parser(sub)

    s = sub.add_parser(
        "study",
        help="reproduce one of the paper's experiments (accuracy, shared-autonomy, intent)",
        description=(
            "Run one of the paper's studies end to end and write "
            "results/studies/study_NAME.{json,md} and its figures, the paper's numbers beside "
            "ours. `rtctl study NAME --help` lists a study's options; --quick is a small "
            "version for tests."
        ),
    )
    s.add_argument("study", choices=STUDIES, help="which study")
    s.add_argument("args", nargs=argparse.REMAINDER, help="the study's own options")
    s.set_defaults(func=_cmd_study)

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
    except _Interrupted as exc:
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
