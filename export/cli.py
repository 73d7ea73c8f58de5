"""``rtctl train``, ``rtctl evaluate``, ``rtctl export`` and ``rtctl anchor``: the offline
side's commands, registered with ``rtctl`` by this package (the ``rtctl.commands`` entry
point). argparse only at import: torch and the training code load when a command runs."""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from export import anchor_cli, options
from rtctl.argtypes import nonneg_int, positive_int
from rtctl.cli_support import FIGURE_SUFFIXES, Interrupted, check_output, extra
from rtctl.errors import ConfigError, RtctlError
from rtctl.models import is_graph
from rtctl.progress import plural

#: ``rtctl train``'s epochs without ``--epochs``; with ``--max-minutes`` alone, UNTIL_CAP.
DEFAULT_EPOCHS, UNTIL_CAP = 10, 1_000_000


def _epochs(args: argparse.Namespace) -> int:
    """``--epochs``, or its default: 10, or until the time cap when only that is given."""
    if args.epochs is not None:
        return int(args.epochs)
    return UNTIL_CAP if args.max_minutes is not None else DEFAULT_EPOCHS


def _cmd_train(args: argparse.Namespace) -> int:
    check_output(args.out, "--out", directory=True)
    training = extra("export.train", "train", "train")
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
            raise Interrupted(
                f"{ckpt} keeps the last checkpoint; continue with: {resume}"
            ) from None
        raise Interrupted("no checkpoint was written yet; rerun the same command") from None
    if rec["status"] == "interrupted":
        raise Interrupted(f"{ckpt} keeps the run; continue with: {resume}")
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
        if is_graph(args.models[0]):
            raise ConfigError(
                f"--figure draws the first model, an RT checkpoint (.pt); {args.models[0]} is "
                "an ONNX graph"
            )


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    _check_evaluate_outputs(args)
    ev = extra("export.evaluate", "train", "evaluate")
    if args.figure:
        fig = extra("export.figures", "train", "evaluate")
        model, blob = extra("export.checkpoint", "train", "evaluate").load(args.models[0])
        if blob["model"] != "rt":
            raise RtctlError(f"--figure draws an RT model; {args.models[0]} is {blob['model']!r}")
    result = ev.evaluate(
        args.models, args.data, args.samples, args.seed, not args.quiet, split=args.split
    )
    report = extra("export.evaluate_report", "train", "evaluate")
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
    onnx_export = extra("export.onnx", "train", "export")
    meta = onnx_export.export(
        args.model, out, horizon=args.decode_steps, decode_chunk=args.decode_chunk
    )
    print(
        f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB): K={meta['rtctl.K']}, "
        f"history {meta['rtctl.history']} x {meta['rtctl.dt_s']} s, "
        f"{plural(int(meta['rtctl.decode_steps']), 'decode step')}, opset {onnx_export.OPSET}"
    )
    return 0


def register(sub) -> None:
    """Add the offline side's commands to the ``rtctl`` subcommands ``sub``."""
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
    options.add_train_data(t)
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
        type=positive_int,
        default=None,
        help=f"epochs to train (default {DEFAULT_EPOCHS}; with --max-minutes alone, until the "
        "time cap)",
    )
    t.add_argument("--batch-size", type=positive_int, default=256, help="(default 256)")
    t.add_argument(
        "--max-minutes", type=float, default=None, help="stop (resumably) after this (default none)"
    )
    t.add_argument("--seed", type=nonneg_int, default=0, help="(default 0)")
    t.add_argument(
        "--threads", type=positive_int, default=2, help="torch intra-op threads (default 2)"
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
    options.add_evaluate_split(e)
    e.add_argument("--samples", type=positive_int, default=20, help="N of best-of-N samples")
    e.add_argument("--seed", type=nonneg_int, default=0, help="seed of the samples")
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
        type=positive_int,
        default=30,
        help="decoder steps in the graph (default 30 = 3 s; the first 12 are the prediction, "
        "the rest feed the table-plane goal inference)",
    )
    x.add_argument(
        "--decode-chunk",
        type=positive_int,
        default=10,
        help="steps per call of the chunked decoder parts, which let a control loop spread "
        "one decode over several steps (default 10)",
    )
    x.set_defaults(func=_cmd_export)

    anchor_cli.add_parser(sub)
