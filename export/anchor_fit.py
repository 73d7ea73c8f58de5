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
from export.windows import FRAME_DIM, Windows, concat_windows, constant_input, window_goals
from rtctl.anchor import IDENTITY, METADATA_KEY, REGIMES, PhysicsAnchor, fit_gains, regimes
from rtctl.anchor_gate import AnchorGate, history_features, path_features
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


#: Gradient-descent steps, step size and L2 weight of the gate's fit (standardised features).
GATE_STEPS, GATE_RATE, GATE_L2 = 3000, 0.5, 1e-3


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def fit_blend(
    x: np.ndarray, ml: np.ndarray, cv: np.ndarray, future: np.ndarray, weight: np.ndarray
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, list[float]]:
    """The gain ``g = sigmoid(w . (x - mean) / scale + b)`` that minimises the ``weight
    (B,)``-weighted mean ADE of the blend ``cv + g (ml - cv)``, from features ``x (B, F)``, the
    model's and constant velocity's paths ``ml``, ``cv`` and the true ``future`` ``(B, T, 3)``
    [m]. Plain gradient descent from zero (g = 0.5), the ADE's exact gradient; a feature that is
    constant on these windows keeps weight 0. Returns ``(w, b, mean, scale, [ADE at the start,
    ADE at the end])`` [m]."""
    mean, sd = x.mean(0), x.std(0)
    scale = np.where(sd > 1e-6, sd, 1.0)
    a = (x - mean) / scale
    w, b = np.zeros(a.shape[1]), 0.0
    wn = weight / weight.sum()
    d, e = ml - cv, future - cv

    def ade(g: np.ndarray) -> tuple[float, np.ndarray]:
        r = g[:, None, None] * d - e  # blended path minus the truth
        n = np.linalg.norm(r, axis=-1)
        slope = (np.einsum("btk,btk->bt", r, d) / np.maximum(n, 1e-12)).mean(-1)
        return float((wn * n.mean(-1)).sum()), slope

    start, ref = (
        ade(np.full(len(x), 0.5))[0],
        float((wn * np.linalg.norm(e, axis=-1).mean(-1)).sum()),
    )
    for _ in range(GATE_STEPS):
        g = _sigmoid(a @ w + b)
        grad = wn * ade(g)[1] * g * (1 - g) / max(ref, 1e-12)
        w -= GATE_RATE * (a.T @ grad + GATE_L2 * w)
        b -= GATE_RATE * float(grad.sum())
    return w, b, mean, scale, [start, ade(_sigmoid(a @ w + b))[0]]


def _gate_features(ml: np.ndarray, states: np.ndarray, reg: np.ndarray) -> np.ndarray:
    """``(B, 17)`` the gate's features of windows with a known input (``reg > 0``)."""
    origin, velocity = states[:, -1, :3], states[:, -1, 3:6]
    return np.column_stack(
        [history_features(states, reg), path_features(ml[:, None], origin, velocity)[:, 0]]
    )


def fit_gate(
    ml: np.ndarray, cv: np.ndarray, w: Windows, states: np.ndarray, reg: np.ndarray,
    weight: np.ndarray,
) -> tuple[AnchorGate, dict[str, Any]]:  # fmt: skip
    """The learned gate (:mod:`rtctl.anchor_gate`) fitted by :func:`fit_blend` on the windows
    whose input is known (``reg > 0``), and its record (windows, ADE of the model, constant
    velocity and the gated blend on them [m])."""
    known = reg > 0
    if not known.any():
        raise ConfigError("anchor fit --gate: no window with a known input to fit the gate on")
    x = _gate_features(ml[known], states[known], reg[known])
    wt = weight[known]
    coef, bias, mean, scale, (start, end) = fit_blend(x, ml[known], cv[known], w.future[known], wt)
    gate = AnchorGate(tuple(mean), tuple(scale), tuple(coef), bias)
    wn = wt / wt.sum()

    def ade(p: np.ndarray) -> float:
        return float((wn * np.linalg.norm(p - w.future[known], axis=-1).mean(-1)).sum())

    record = {
        "windows": int(known.sum()),
        "ade_m": {"model": ade(ml[known]), "cv": ade(cv[known]), "start": start, "gated": end},
    }
    return gate, record


#: The weights of the constant-input windows ``--constant-weight auto`` tries, in order.
CONSTANT_WEIGHTS = (1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0)


def _ratio(path: np.ndarray, cv: np.ndarray, future: np.ndarray, idx: np.ndarray) -> float | None:
    """ADE of ``path`` over constant velocity's on the windows ``idx`` (None: no window)."""
    if not idx.any():
        return None
    e = np.linalg.norm(path[idx] - future[idx], axis=-1).mean()
    c = np.linalg.norm(cv[idx] - future[idx], axis=-1).mean()
    return float(e / max(c, 1e-12))


def _per_set(paths, ml, cv, future, const, sets) -> list[dict[str, Any]]:
    """Each tuning set's gated, model and constant-velocity ratios, all / constant windows."""
    out = []
    for name, idx in sets:
        c = idx & const
        out.append(
            {
                "data": name,
                "windows": int(idx.sum()),
                "constant_windows": int(c.sum()),
                "gated_ratio": _ratio(paths, cv, future, idx),
                "gated_ratio_constant": _ratio(paths, cv, future, c),
                "model_ratio": _ratio(ml, cv, future, idx),
                "model_ratio_constant": _ratio(ml, cv, future, c),
            }
        )
    return out


def _fit_weighted_gate(ml, cv, w, states, reg, weight, const, sets, c: float, rest_speed: float):
    """The gate fitted with the constant-input windows weighted ``c`` times, and its record
    with each tuning set's ratios (of the gated path as a Predictor runs it, the model's own
    where the input is unknown)."""
    gate, rec = fit_gate(ml, cv, w, states, reg, weight * np.where(const, c, 1.0))
    anchor = PhysicsAnchor(rest_speed=rest_speed, gate=gate)
    paths = anchor.rows(states).apply(ml[:, None])[:, 0]
    rec["constant_weight"] = c
    rec["by_data"] = _per_set(paths, ml, cv, w.future, const, sets)
    worst = [r["gated_ratio_constant"] for r in rec["by_data"] if r["constant_windows"]]
    rec["worst_constant_ratio"] = max(worst) if worst else None
    return gate, rec


def fit(
    model: str | Path,
    data: list[tuple[str, str | None]],
    rest_speed: float = IDENTITY.rest_speed,
    gate: bool = False,
    constant_weight: float | str = 1.0,
    keep: PhysicsAnchor | None = None,
) -> tuple[PhysicsAnchor, dict[str, Any]]:
    """The anchor of ``model`` (an ``.onnx``) fitted on the t = 8 windows of each
    ``(dataset path, split)`` in ``data`` (``split`` as ``rtctl evaluate --split``; ``None``:
    its default), and the fit's record: per regime its gain, window count and the mean squared
    error [m^2] of the model, constant velocity and the anchored path on those windows. With
    ``gate``, the learned gate is fitted too (:func:`fit_gate`; the regime gains stay for the
    windows whose input is unknown) and its record is ``"gate"``.

    Each dataset weighs the same in the fit, whatever its window count (its windows weighted
    ``1 / count``): a short recording of a person counts as much as a large simulated set.
    ``constant_weight`` multiplies the weight of the windows whose input stays the same over
    the horizon (:func:`export.windows.constant_input`) in the gate's fit: above 1 the gate
    leans to constant velocity where a held press may go on. ``"auto"`` takes the first of
    :data:`CONSTANT_WEIGHTS` with which the gated path is at most constant velocity's ADE on
    every tuning set's constant-input windows (the most conservative one where none is; the
    record says which, ``"gate"["constant_weight_met"]``, with every weight tried). ``keep``:
    an anchor whose regime gains and rest speed are kept as they are (the gate alone is
    fitted; the record's ``"regimes"`` still says what a fit would have given)."""
    from rtctl.predictor import Predictor

    if not data:
        raise ConfigError("anchor fit: no data; give at least one --data")
    if not (constant_weight == "auto" or (
        isinstance(constant_weight, (int, float)) and constant_weight >= 1.0
    )):  # fmt: skip
        raise ConfigError(
            f"anchor fit: constant_weight={constant_weight!r}; expected a number >= 1 or 'auto'"
        )
    if keep is not None:
        rest_speed = keep.rest_speed
    p = Predictor(model, anchor=IDENTITY)
    parts, used, consts = [], [], []
    for path, split in data:
        ts, which = evaluation_set(path, split)
        parts.append(protocol_windows(ts, "t8"))
        used.append(f"{path} ({which}, {len(parts[-1])} windows)")
        try:
            consts.append(constant_input(ts, parts[-1]))
        except ValueError:  # no recorded input (MMC data): no constant-input window
            consts.append(np.zeros(len(parts[-1]), dtype=bool))
    w = concat_windows(parts)
    weight = np.concatenate([np.full(len(x), 1.0 / max(len(x), 1)) for x in parts])
    const = np.concatenate(consts)
    bounds = np.cumsum([0] + [len(x) for x in parts])
    sets = [
        (f"{d[0]}:{d[1] or 'default'}", (np.arange(len(w)) >= a) & (np.arange(len(w)) < b))
        for d, a, b in zip(data, bounds[:-1], bounds[1:], strict=True)
    ]
    ml = most_likely(p, w)
    cv = constant_velocity(w)
    states = w.history[..., : p.frame_channels]  # what the model reads
    reg = regimes(states, rest_speed)
    per = fit_gains(ml, cv, w.future, reg, weight)
    record: dict[str, Any] = {"model": str(model), "windows": len(w), "data": used, "regimes": per}
    learned = None
    if gate:
        args = (ml, cv, w, states, reg, weight, const, sets)
        if constant_weight == "auto":
            tried = [_fit_weighted_gate(*args, c, rest_speed) for c in CONSTANT_WEIGHTS]
            ok = [t for t in tried if (t[1]["worst_constant_ratio"] or 0.0) <= 1.0]
            learned, rec = ok[0] if ok else min(tried, key=lambda t: t[1]["worst_constant_ratio"])
            rec["constant_weight_met"] = bool(ok)
            rec["tried"] = [
                {k: t[1][k] for k in ("constant_weight", "worst_constant_ratio", "by_data")}
                for t in tried
            ]
        else:
            learned, rec = _fit_weighted_gate(*args, float(constant_weight), rest_speed)
        record["gate"] = rec
    gains = {name: per[name]["gain"] for name in REGIMES}
    fitted_on = "; ".join(used)
    if keep is not None:
        gains = {name: getattr(keep, name) for name in REGIMES}
        kept = keep.fitted_on
        if kept.startswith("gains: ") and "; gate: " in kept:  # itself a kept anchor's
            kept = kept[len("gains: ") : kept.index("; gate: ")]
        fitted_on = f"gains: {kept}; gate: {fitted_on}"
        record["gains_kept"] = gains
    anchor = PhysicsAnchor(**gains, rest_speed=rest_speed, fitted_on=fitted_on, gate=learned)
    return anchor, record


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
