"""``rtctl train``'s settings: :class:`TrainConfig` (optimisation, the model's architecture, the
loss), ``--set section.field=value`` overrides (:func:`apply_overrides`) and the input and goal
hiding that teaches a model reading them to predict without them (:func:`hide_inputs`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from export import checkpoint
from export.losses import LossConfig
from export.model import RTConfig
from rtctl.errors import ConfigError
from rtctl.features import INPUT_DIM, STATE_DIM


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (defaults: the authors', with the LR floor of spec §7.6)."""

    model: str = "rt"
    epochs: int = 10
    batch_size: int = 256
    lr: float = 1e-3
    lr_decay: float = 0.9999
    lr_min: float = 1e-5
    grad_clip_value: float = 1.0
    seed: int = 0
    max_minutes: float | None = None
    checkpoint_every_s: float = 180.0
    threads: int = 2
    #: Share of training windows whose operator input is hidden ("input unknown"), so a model
    #: with ``rt.user_input`` also predicts where no input is given (e.g. replayed paths).
    input_dropout: float = 0.2
    #: Share of training windows whose goal candidates are hidden (``rt.goal_input``).
    goal_dropout: float = 0.2
    loss: LossConfig = field(default_factory=LossConfig)
    rt: RTConfig = field(default_factory=RTConfig)

    def __post_init__(self) -> None:
        if self.model not in checkpoint.MODELS:
            raise ConfigError(
                f"TrainConfig.model={self.model!r}; expected one of {sorted(checkpoint.MODELS)}"
            )
        if self.epochs < 1 or self.batch_size < 1:
            raise ConfigError("TrainConfig: epochs and batch_size must be >= 1")
        for name in ("input_dropout", "goal_dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(
                    f"TrainConfig.{name}={getattr(self, name)}; expected a share in [0, 1]"
                )

    def lr_at(self, it: int) -> float:
        return max(self.lr * self.lr_decay**it, self.lr_min)


def hide_inputs(history: np.ndarray, cfg: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """``history (B, 8, 37)`` with the input frames of a ``cfg.input_dropout`` share of windows
    set to zero ("input unknown") and the goal candidates of a ``cfg.goal_dropout`` share to
    NaN ("none known"), each drawn from ``rng`` only for a model that reads them (else
    unchanged, no draw)."""
    rt = cfg.rt if cfg.model == "rt" else None
    use_u = rt is not None and rt.user_input and cfg.input_dropout > 0
    use_g = rt is not None and rt.goal_input and cfg.goal_dropout > 0
    if not (use_u or use_g):
        return history
    out = history.copy()
    lo, hi = STATE_DIM, STATE_DIM + INPUT_DIM
    if use_u:
        hide = rng.random(history.shape[0]) < cfg.input_dropout
        out[hide, :, lo:hi] = np.where(np.isnan(out[hide, :, lo:hi]), np.nan, 0.0)
    if use_g:
        hide = rng.random(history.shape[0]) < cfg.goal_dropout
        out[hide, :, hi:] = np.nan
    return out


def apply_overrides(cfg: TrainConfig, items: list[str]) -> TrainConfig:
    """``cfg`` with ``section.field=value`` settings applied (``rt.K=10``,
    ``loss.use_wta_mse=false``, ``lr=5e-4``); values are parsed as the field's current type.
    Unknown fields and unparsable values raise :class:`ConfigError` naming them."""
    import dataclasses

    for item in items:
        key, sep, text = item.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) > 2:
            raise ConfigError(f"--set {item!r}: expected section.field=value or field=value")
        target = cfg if len(parts) == 1 else getattr(cfg, parts[0], None)
        name = parts[-1]
        if not dataclasses.is_dataclass(target) or name not in {
            f.name for f in dataclasses.fields(target)
        }:
            raise ConfigError(f"--set {item!r}: no setting {key!r}")
        old = getattr(target, name)
        try:
            if isinstance(old, bool):
                if text.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                new: Any = text.lower() in ("true", "1")
            elif isinstance(old, tuple):
                new = tuple(float(v) for v in text.split(","))
            elif old is None:
                new = float(text)
            else:
                new = type(old)(text)
        except ValueError:
            raise ConfigError(
                f"--set {item!r}: {text!r} is not a valid {type(old).__name__}"
            ) from None
        changed = dataclasses.replace(target, **{name: new})
        cfg = changed if len(parts) == 1 else dataclasses.replace(cfg, **{parts[0]: changed})
    return cfg
