"""Fit an exported model's physics anchor (:mod:`rtctl.anchor`) on data set aside for tuning,
and write the graph again with the anchor in its metadata (``rtctl anchor``).

The fit runs the deploy path (:class:`rtctl.Predictor`, the model's own path) on the t = 8
windows of each ``(dataset, split)`` given, splits them by input regime
(:func:`rtctl.anchor.regimes`) and takes each regime's least-squares blend of the model's
most-likely path and constant velocity (:func:`rtctl.anchor.fit_gains`). Fit on a validation
split (or data generated for tuning), never on the windows you report.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from export.baselines import constant_velocity
from export.evaluate import evaluation_set, protocol_windows
from export.windows import FRAME_DIM, Windows, concat_windows, window_goals
from rtctl.anchor import IDENTITY, METADATA_KEY, REGIMES, PhysicsAnchor, fit_gains, regimes
from rtctl.errors import ConfigError
from rtctl.models import resolve_model


def most_likely(predictor: Any, w: Windows, batch: int = 2048) -> np.ndarray:
    """``(B, 12, 3)`` [m] the predictor's most-likely paths on windows ``w``."""
    out = []
    for s in range(0, len(w), batch):
        h = w.history[s : s + batch]
        enc = predictor.encode_states(h, window_goals(h) if h.shape[-1] == FRAME_DIM else None)
        out.append(predictor.decode(enc, "ml").most_likely.astype(np.float64))
    return np.concatenate(out)


def fit(
    model: str | Path, data: list[tuple[str, str | None]], rest_speed: float = IDENTITY.rest_speed
) -> tuple[PhysicsAnchor, dict[str, Any]]:
    """The anchor of ``model`` (an ``.onnx``) fitted on the t = 8 windows of each
    ``(dataset path, split)`` in ``data`` (``split`` as ``rtctl evaluate --split``; ``None``:
    its default), and the fit's record: per regime its gain, window count and the mean squared
    error [m^2] of the model, constant velocity and the anchored path on those windows.

    Each dataset weighs the same in the fit, whatever its window count (its windows weighted
    ``1 / count``): a short recording of a person counts as much as a large simulated set."""
    from rtctl.predictor import Predictor

    if not data:
        raise ConfigError("anchor fit: no data; give at least one --data")
    p = Predictor(model, anchor=IDENTITY)
    parts, used = [], []
    for path, split in data:
        ts, which = evaluation_set(path, split)
        parts.append(protocol_windows(ts, "t8"))
        used.append(f"{path} ({which}, {len(parts[-1])} windows)")
    w = concat_windows(parts)
    weight = np.concatenate([np.full(len(x), 1.0 / max(len(x), 1)) for x in parts])
    ml = most_likely(p, w)
    cv = constant_velocity(w)
    reg = regimes(w.history[..., : p.frame_channels], rest_speed)  # what the model reads
    per = fit_gains(ml, cv, w.future, reg, weight)
    anchor = PhysicsAnchor(
        **{name: per[name]["gain"] for name in REGIMES},
        rest_speed=rest_speed,
        fitted_on="; ".join(used),
    )
    return anchor, {"model": str(model), "windows": len(w), "data": used, "regimes": per}


def write(model: str | Path, anchor: PhysicsAnchor, out: str | Path) -> Path:
    """Write ``model``'s graph to ``out`` with ``anchor`` in its metadata (replacing any it
    had); the file appears whole or not at all. The graph itself is unchanged."""
    import onnx

    from rtctl.predictor import Predictor

    proto = onnx.load(str(resolve_model(model)))
    keep = [(m.key, m.value) for m in proto.metadata_props if m.key != METADATA_KEY]
    del proto.metadata_props[:]
    for k, v in keep:
        proto.metadata_props.add(key=k, value=v)
    proto.metadata_props.add(key=METADATA_KEY, value=anchor.to_json())
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        onnx.save(proto, str(tmp))
        if Predictor(tmp).anchor != anchor:  # read back as a consumer will
            raise ConfigError(f"{out}: the anchor did not read back as written")
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out
