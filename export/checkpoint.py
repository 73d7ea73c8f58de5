"""The ``.pt`` checkpoint format: weights plus everything needed to use them.

One file holds the model kind, its :class:`~export.model.RTConfig`, the state dict, the feature
and unit facts (dt, history, horizon, layout, scale) and where it came from (data manifest
hash, training record). ``rtctl export model.pt`` needs nothing else.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from export.dataset import data_hash, describe, identity
from export.model import DirectMLP, ExponentialVelocity, ResidualLSTM, RobotTrajectron, RTConfig
from rtctl.data import sha256_file
from rtctl.errors import ConfigError
from rtctl.features import INPUT_DIM, STATE_DIM

KIND = "rtctl.predictor-checkpoint"
VERSION = 1
MODELS = {
    "rt": RobotTrajectron,
    "lstm": ResidualLSTM,
    "mlp": DirectMLP,
    "exp": ExponentialVelocity,
}


def feature_facts(cfg: RTConfig) -> dict[str, Any]:
    """What the model expects, in SI, as stored in checkpoints and ONNX metadata."""
    return {
        "dt_s": cfg.dt,
        "history_frames": cfg.history,
        "min_history_frames": 3,
        "horizon_frames": cfg.horizon,
        "state_layout": ["px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az"],
        "units": "SI (m, m/s, m/s^2), base frame",
        "derivatives": "backward differences, v0 = v1, a0 = a1 = 0 (rtctl.features)",
        "internal_scale": cfg.scale,
        **(
            {
                "input_layout": ["ux", "uy", "uz", "input_known"],
                "input": "rtctl.features.input_frame",
            }
            if cfg.user_input
            else {}
        ),
    }


def save(path: str | Path, model: torch.nn.Module, kind: str, extra: dict[str, Any]) -> None:
    """Write a checkpoint atomically."""
    path = Path(path)
    blob = {
        "kind": KIND,
        "version": VERSION,
        "model": kind,
        "config": model.cfg.to_dict(),
        "features": feature_facts(model.cfg),
        "state_dict": model.state_dict(),
        **extra,
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)


def load(path: str | Path) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Load a checkpoint; returns the model (eval mode) and the whole blob.

    Raises:
        ConfigError: not a file of ours, or of another version, in one line.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such checkpoint file")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a foreign file
        raise ConfigError(f"{path}: not a PyTorch checkpoint ({type(exc).__name__})") from exc
    if not isinstance(blob, dict) or blob.get("kind") != KIND:
        raise ConfigError(f"{path}: not an rtctl predictor checkpoint (expected kind {KIND!r})")
    if blob.get("version") != VERSION:
        raise ConfigError(
            f"{path}: checkpoint version {blob.get('version')!r}, this rtctl reads {VERSION}"
        )
    if blob.get("model") not in MODELS:
        raise ConfigError(
            f"{path}: unknown model kind {blob.get('model')!r}; expected one of {sorted(MODELS)}"
        )
    cfg = RTConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in blob["config"].items()})
    model = MODELS[blob["model"]](cfg)
    model.load_state_dict(blob["state_dict"])
    model.eval()
    return model, blob


def read_init(path: str | Path, kind: str, config: dict[str, Any]) -> dict[str, Any]:
    """The weights ``--init`` starts from: a trained checkpoint (``model.pt``) of model
    ``kind`` and RT ``config`` (``RTConfig.to_dict()``), with its file hash and provenance.

    Raises:
        ConfigError: unreadable, the exp model, or another kind or config (naming the fields).
    """
    if kind == "exp":
        raise ConfigError(f"--init {path}: the exp model is fitted, not trained from weights")
    _, blob = load(path)
    if blob["model"] != kind:
        raise ConfigError(f"{path}: a {blob['model']!r} model; --init needs a {kind!r} one")
    have = json.loads(json.dumps(blob["config"]))
    want = json.loads(json.dumps(config))
    differ = sorted(k for k in set(have) | set(want) if have.get(k, False) != want.get(k, False))
    state_dict = blob["state_dict"]
    # a model without inputs or goals may start one with them (their new weights at 0), and a
    # model with fewer latent classes one with more (each new class a copy of class 0)
    grown = [k for k in ("user_input", "goal_input") if want.get(k) and not have.get(k)]
    if kind == "rt" and int(want.get("K", 0)) > int(have.get("K", 0)) > 0:
        grown.append("K")
    rest = [
        k for k in differ if k not in grown and not (k == "goal_hidden" and "goal_input" in grown)
    ]
    if kind != "rt" or rest:
        raise ConfigError(
            f"{path}: made with another model config ("
            + ", ".join(f"rt.{k}={have.get(k)!r} (this run: {want.get(k)!r})" for k in differ)
            + "); --init needs the same (--set rt.FIELD=VALUE)"
        )
    if "user_input" in grown:
        state_dict = widen_for_inputs(
            state_dict, STATE_DIM + 3 * bool(want.get("absolute_position"))
        )
    if "K" in grown:
        state_dict = grow_latent(state_dict, int(have["K"]), int(want["K"]))
    rec = blob.get("record") or {}
    return {
        "path": str(path),
        "sha256": sha256_file(path),
        "epoch": rec.get("epoch"),
        "val_t8_ml": rec.get("val_t8_ml"),
        "data_sha256": (rec.get("data") or {}).get("sha256"),
        **(
            {
                "widened": [
                    f"rt.K: {have['K']} -> {want['K']}, each new class a copy of class 0"
                    if k == "K"
                    else f"rt.{k}: its new weights start at 0"
                    for k in grown
                ]
            }
            if grown
            else {}
        ),
        "state_dict": state_dict,
    }


#: The RT weights that read a standardised history frame (their last axis is its channels).
FRAME_WEIGHTS = ("hist_cell.weight_ih", "fut_h0.weight", "fut_c0.weight", "a0.weight")


def widen_for_inputs(
    state_dict: dict[str, torch.Tensor], at: int | None = None
) -> dict[str, torch.Tensor]:
    """An RT ``state_dict`` without ``user_input`` widened to read the 4 input channels
    (after the state and absolute-position channels, at column ``at``, default: last;
    :func:`export.model.standardise`), their weights zero: the widened model predicts exactly
    what the original did, whatever the input, until training moves them."""
    out = dict(state_dict)
    for k in FRAME_WEIGHTS:
        w = out[k]
        c = w.shape[1] if at is None else at
        out[k] = torch.cat((w[:, :c], w.new_zeros(w.shape[0], INPUT_DIM), w[:, c:]), 1)
    return out


#: The RT weights whose rows are the latent classes, and those that read the one-hot class
#: (its columns first: ``cat(z, h_x)``, :meth:`export.model.RobotTrajectron.decode`).
LATENT_ROWS = ("p_z.3.weight", "p_z.3.bias", "q_z.weight", "q_z.bias")
LATENT_COLUMNS = ("dec_init.weight", "dec_cell.weight_ih")


def grow_latent(
    state_dict: dict[str, torch.Tensor], k_from: int, k_to: int, jitter: float = 1e-3
) -> dict[str, torch.Tensor]:
    """An RT ``state_dict`` of ``k_from`` latent classes widened to ``k_to``: every new class
    copies class 0 (its prior and posterior logits, its decoder columns), so the grown model's
    most-likely prediction is the original's. The copies' decoder columns get a seeded
    ``jitter`` (relative) so that training can tell the classes apart; the prior's logits are
    copied exactly, so the argmax stays class 0 until training moves it."""
    gen = torch.Generator().manual_seed(k_to)
    out = dict(state_dict)
    extra = k_to - k_from
    for k in LATENT_ROWS:
        w = out[k]
        out[k] = torch.cat((w, w[:1].expand(extra, *w.shape[1:])), 0)
    for k in LATENT_COLUMNS:
        w = out[k]
        col = w[:, :1]
        new = col + jitter * col.abs().mean() * torch.randn(
            w.shape[0], extra, generator=gen, dtype=w.dtype
        )
        out[k] = torch.cat((w[:, :k_from], new, w[:, k_from:]), 1)
    return out


def load_grown(model: torch.nn.Module, state_dict: dict[str, torch.Tensor]) -> None:
    """Load ``state_dict`` (from :func:`read_init`) into ``model``; a goal encoder the weights
    lack keeps its fresh init with its output layer at 0, so the goal context starts at 0 and
    the model predicts what the weights did."""
    missing, unexpected = model.load_state_dict(state_dict, strict=False)
    fresh = [k for k in missing if not k.startswith(("goal_key.", "goal_score.", "goal_out."))]
    if fresh or unexpected:
        raise ConfigError(
            f"--init: the weights do not fit the model (missing {fresh}, unexpected {unexpected})"
        )
    if missing:
        with torch.no_grad():
            model.goal_out.weight.zero_()
            model.goal_out.bias.zero_()


#: What a training checkpoint holds (``train``'s ``save_state``).
CHECKPOINT_KEYS = ("model", "optimizer", "torch_rng", "epoch", "batch", "iteration", "record")


def read_checkpoint(
    ckpt_path: Path, cfg: Any, data_path, expected: tuple[list[str], Any] | None = None
) -> dict[str, Any]:
    """A run's ``checkpoint.pt``, checked before any work: readable and whole, made with
    ``cfg`` (a ``TrainConfig``) and on the same datasets and mix (``expected``,
    :func:`export.dataset.identity`; by default the
    one dataset at ``data_path``, proportional).

    Raises:
        ConfigError: one line naming the file and what is wrong with it.
    """
    try:
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a truncated or foreign file
        raise ConfigError(
            f"{ckpt_path}: cannot be read as a training checkpoint ({type(exc).__name__}: "
            "truncated or corrupt); delete it to start the run over"
        ) from None
    try:
        made, trained_on = state["record"]["config"], identity(state["record"]["data"])
        whole = all(k in state for k in CHECKPOINT_KEYS)
    except (KeyError, TypeError, IndexError):
        whole = False
    if not whole:
        raise ConfigError(
            f"{ckpt_path}: lacks the fields of a training checkpoint ({', '.join(CHECKPOINT_KEYS)}"
            "); delete it to start the run over"
        )
    if made != json.loads(json.dumps(asdict(cfg))):
        raise ConfigError(f"{ckpt_path}: was made with other settings; cannot resume with these")
    now = expected if expected is not None else ([data_hash(data_path)], "proportional")
    if trained_on != now:
        if len(now[0]) == len(trained_on[0]) == 1 and now[1] == trained_on[1]:
            raise ConfigError(f"{ckpt_path}: was trained on other data than {data_path}")
        raise ConfigError(
            f"{ckpt_path}: was trained on {describe(trained_on)}; cannot resume on "
            f"{describe(now)} (the same --data in the same order and --mix resume it)"
        )
    return state
