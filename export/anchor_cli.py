"""``rtctl anchor``: fit an exported model's physics anchor (:mod:`rtctl.anchor`) on tuning
data, or set it by hand, and write the graph again with it in the metadata
(:mod:`export.anchor_fit` does the work)."""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from export.options import SPLITS
from rtctl.cli_support import check_output, extra
from rtctl.errors import ConfigError


def add_parser(sub) -> None:
    """Add ``anchor`` to ``rtctl``'s subcommands ``sub``."""
    a = sub.add_parser(
        "anchor",
        help="fit an exported model's physics anchor on tuning data and write it into a copy",
        description=(
            "Fit how far the model's most-likely path may depart from constant velocity, per "
            "input regime (unknown, rest, steady, changing: rtctl.anchor), as the least-squares "
            "blend of the two on the t = 8 windows of --data's --split, and write the graph "
            "again with the gains in its metadata; every rtctl.Predictor of the new file runs "
            "the anchored path. Fit on data kept for tuning, never on what you report."
        ),
    )
    a.add_argument("model", help="exported RT graph (.onnx)")
    a.add_argument(
        "--data",
        action="append",
        help="dataset to fit on (repeatable); DIR:SPLIT takes that split of it instead of "
        "--split's (e.g. a recording of your own driving, DIR:all)",
    )
    a.add_argument(
        "--gains",
        type=_gains,
        help="set the four gains by hand instead, U,R,S,C in [0, 1] (unknown, rest, steady, "
        "changing; 1,1,1,1 = the model's own path, 0,0,0,0 = constant velocity)",
    )
    a.add_argument(
        "--like",
        metavar="FILE.onnx",
        help="copy the anchor of another exported graph instead (its gains, rest speed and "
        "what they were fitted on), e.g. to keep a fitted anchor across a re-export; with "
        "--gate and --data, keep its regime gains and fit the gate alone",
    )
    a.add_argument(
        "--split",
        choices=SPLITS,
        default="val",
        help="the part of each set to fit on (default val)",
    )
    a.add_argument(
        "--gate",
        action="store_true",
        help="also fit the learned gate (rtctl.anchor_gate): a gain per window and path from "
        "the history and the path's shape, fitted on the blend's ADE; the regime gains stay for "
        "windows whose input is unknown",
    )
    a.add_argument(
        "--constant-weight",
        type=_constant_weight,
        default=1.0,
        metavar="C|auto",
        help="with --gate: weigh the windows whose input stays the same over the horizon C "
        "times in the gate's fit (>= 1; above 1 the gate leans to constant velocity where a "
        "held press may go on); 'auto': the first of 1, 2, 3, 5, 10, 20, 30 with which the "
        "gated path is no worse than constant velocity on every tuning set's constant-input "
        "windows (default 1)",
    )
    a.add_argument("-o", "--output", required=True, help="the anchored graph to write")
    a.add_argument("--report", help="also write the fit's record (JSON) here")
    a.add_argument(
        "--rest-speed",
        type=float,
        default=0.01,
        help="below this speed [m/s], with no input over the history, the arm is at rest "
        "(default 0.01)",
    )
    a.set_defaults(func=run)


def _gains(text: str) -> tuple[float, ...]:
    """``--gains``: four comma-separated numbers in [0, 1]."""
    try:
        g = tuple(float(v) for v in text.split(","))
    except ValueError:
        g = ()
    if len(g) != 4 or not all(0.0 <= v <= 1.0 for v in g):
        raise argparse.ArgumentTypeError(f"{text!r}: expected four gains in [0, 1], e.g. 1,0,0.5,1")
    return g


def _constant_weight(text: str) -> float | str:
    """``--constant-weight``: a number >= 1, or ``auto``."""
    if text == "auto":
        return text
    try:
        c = float(text)
    except ValueError:
        c = float("nan")
    if not c >= 1.0 or c == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number >= 1 or 'auto'")
    return c


def _data(text: str, split: str) -> tuple[str, str]:
    """``--data DIR`` or ``DIR:SPLIT`` as ``(path, split)``."""
    path, sep, own = text.rpartition(":")
    if sep and own in SPLITS:
        return path, own
    return text, split


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    check_output(out, "-o/--output")
    if args.report:
        check_output(args.report, "--report")
    fit = extra("export.anchor_fit", "train", "anchor")
    if args.constant_weight != 1.0 and not args.gate:
        raise ConfigError("--constant-weight weighs the gate's fit; give it with --gate")
    keep = None
    if args.like is not None:
        refit = bool(args.gate and args.data)
        if args.gains is not None or (not refit and (args.data or args.gate)):
            raise ConfigError(
                "--like copies another graph's anchor: give it alone, or with --data and --gate "
                "to keep its regime gains and fit the gate; never with --gains"
            )
        from rtctl.anchor import METADATA_KEY, PhysicsAnchor
        from rtctl.graph import load_model

        meta = {m.key: m.value for m in load_model(args.like)[0].metadata_props}
        if METADATA_KEY not in meta:
            raise ConfigError(f"--like {args.like}: the graph carries no anchor ({METADATA_KEY})")
        keep = PhysicsAnchor.from_json(meta[METADATA_KEY], args.like)
    if keep is not None and not args.gate:
        anchor = keep
        fit.write(args.model, anchor, out)
        print(f"wrote {out} (the anchor of {args.like})")
        return 0
    if args.gains is not None:
        if args.data or args.gate:
            raise ConfigError("--gains sets the anchor by hand; give it without --data or --gate")
        from rtctl.anchor import REGIMES, PhysicsAnchor

        anchor = PhysicsAnchor(
            **dict(zip(REGIMES, args.gains, strict=True)),
            rest_speed=args.rest_speed,
            fitted_on="set by hand (rtctl anchor --gains)",
        )
        fit.write(args.model, anchor, out)
        set_ = ", ".join(f"{n} {g:g}" for n, g in zip(REGIMES, args.gains, strict=True))
        print(f"wrote {out} (gains {set_})")
        return 0
    if not args.data:
        raise ConfigError("give --data to fit on (or --gains to set the gains by hand)")
    data = [_data(d, args.split) for d in args.data]
    anchor, record = fit.fit(
        args.model,
        data,
        args.rest_speed,
        gate=args.gate,
        constant_weight=args.constant_weight,
        keep=keep,
    )
    fit.write(args.model, anchor, out)
    if keep is not None:
        print(f"regime gains kept from {args.like}")
    for name, r in record["regimes"].items():
        if keep is not None:
            break
        if r["windows"]:
            rms = {k: 1000 * r[k] ** 0.5 for k in ("mse_model", "mse_cv", "mse_anchored")}
            print(
                f"{name:9s} gain {r['gain']:.3f}  {r['windows']:5d} windows  RMS [mm]: model "
                f"{rms['mse_model']:.2f}, const. velocity {rms['mse_cv']:.2f}, anchored "
                f"{rms['mse_anchored']:.2f}"
            )
        else:
            print(f"{name:9s} gain 1 (no windows)")
    if "gate" in record:
        g = {k: 1000 * v for k, v in record["gate"]["ade_m"].items()}
        print(
            f"gate      {record['gate']['windows']:5d} windows with a known input, "
            "ADE [mm] weighted as in the fit: "
            f"model {g['model']:.2f}, const. velocity {g['cv']:.2f}, gated {g['gated']:.2f}"
        )
        rec = record["gate"]
        met = rec.get("constant_weight_met")
        print(
            f"gate      constant-input windows weighted {rec['constant_weight']:g}x"
            + ("" if met is None else " (auto: " + ("met" if met else "none met; the best") + ")")
        )
        for r in rec["by_data"]:
            if r["constant_windows"]:
                print(
                    f"  {r['data']}: gated {r['gated_ratio']:.3f}x constant velocity, "
                    f"{r['gated_ratio_constant']:.3f}x on {r['constant_windows']} "
                    "constant-input windows"
                )
    if args.report:
        record["anchor"] = json.loads(anchor.to_json())
        record["command"] = "rtctl " + shlex.join(args.argv)
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out}")
    return 0
