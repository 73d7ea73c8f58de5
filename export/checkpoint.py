"""The ``.pt`` checkpoint format: weights plus everything needed to use them.

One file holds the model kind, its :class:`~export.model.RTConfig`, the state dict, the feature
and unit facts (dt, history, horizon, layout, scale) and where it came from (data manifest
hash, training record). ``rtctl export model.pt`` needs nothing else.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from export.model import DirectMLP, ExponentialVelocity, ResidualLSTM, RobotTrajectron, RTConfig
from rtctl.errors import ConfigError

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
