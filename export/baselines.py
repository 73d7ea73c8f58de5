"""Non-learned predictors, numpy only. Each maps :class:`~export.windows.Windows` to future
positions ``(B, 12, 3) [m]``."""

from __future__ import annotations

import numpy as np

from export.windows import Windows
from rtctl.features import HORIZON, MODEL_DT


def _steps() -> np.ndarray:
    return MODEL_DT * np.arange(1, HORIZON + 1)[None, :, None]  # (1, 12, 1) [s]


def zero_velocity(w: Windows) -> np.ndarray:
    """Stay where you are."""
    return np.repeat(w.present[:, None, :3], HORIZON, axis=1)


def constant_velocity(w: Windows) -> np.ndarray:
    """Keep the last backward-difference velocity."""
    p, v = w.present[:, None, :3], w.present[:, None, 3:6]
    return p + v * _steps()


def exponential_velocity(w: Windows, k: float) -> np.ndarray:
    """Velocity decaying as ``exp(-k t)``: ``p + v (1 - exp(-k t)) / k`` (the MMC servo
    converges roughly exponentially). ``k`` [1/s] is fitted on training data."""
    p, v = w.present[:, None, :3], w.present[:, None, 3:6]
    t = _steps()
    return p + v * (1.0 - np.exp(-k * t)) / k
