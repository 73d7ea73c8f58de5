"""``rtctl train``'s, ``rtctl evaluate``'s and ``rtctl anchor``'s data options (several
``--data``, ``--mix``, ``--init``, ``--split``). argparse only: the training and evaluation
code is imported by the commands when they run."""

from __future__ import annotations

import argparse
import math

#: ``rtctl evaluate --split``: which part of a dataset's fixed split (:func:`rtctl.splits.split`).
SPLITS = ("test", "test_seen", "heldout", "val", "all")


def weights_ok(got: list[float]) -> bool:
    """Whether ``got`` can be normalised: each weight finite and >= 0, not all 0, and their sum
    finite (``1e308,1e308`` sums to inf, and every share would come out 0)."""
    return bool(got) and all(math.isfinite(w) and w >= 0 for w in got) and 0 < sum(got) < math.inf


def weights(text: str) -> list[float]:
    """An argparse type: comma-separated weights >= 0, not all 0, with a finite sum
    (``0.5,0.5``; :func:`weights_ok`)."""
    try:
        got = [float(v) for v in text.split(",")]
    except ValueError:
        got = []
    if not weights_ok(got):
        raise argparse.ArgumentTypeError(
            "expected comma-separated finite weights >= 0, not all 0, with a finite sum, one "
            f"per --data; got {text!r}"
        )
    return got


def add_train_data(t: argparse.ArgumentParser) -> None:
    """``--data`` (repeatable), ``--mix`` and ``--init`` of ``rtctl train``."""
    t.add_argument(
        "--data",
        required=True,
        action="append",
        help="dataset directory or .npz file; repeat it to train on a mix (each split by its "
        "own fixed split: operator data's held-out styles and family are never trained on)",
    )
    t.add_argument(
        "--mix",
        type=weights,
        help="weights of the --data sets per batch, in their order, e.g. 0.5,0.5 (default: "
        "proportional to their train sequences, which with one --data is plain training)",
    )
    t.add_argument(
        "--init",
        metavar="MODEL.pt",
        help="start from a trained checkpoint's weights (same model config; a new optimiser)",
    )


def add_evaluate_split(e: argparse.ArgumentParser) -> None:
    """``--split`` of ``rtctl evaluate``."""
    e.add_argument(
        "--split",
        choices=SPLITS,
        help="the part of the set's fixed split to evaluate on (default: operator data's "
        "held-out styles and family, 'heldout'; an MMC directory's 'test'; a whole MMC .npz); "
        "'all': every trajectory (e.g. a recording of your own driving, hil.run --record)",
    )
