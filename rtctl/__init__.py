"""rtctl: trajectory-prediction-based shared control for robot arms.

The deploy side of the Robot Trajectron (Song et al., ICRA 2024). It needs numpy, onnxruntime
and Pinocchio only; training (``export``) and the simulated robot (``hil``) live in sibling
packages that import this one, never the other way round.

Importing this package does no work: heavy modules (Pinocchio, onnxruntime) load when the
names that need them are first used.
"""

from rtctl.errors import (
    ConfigError,
    DataError,
    KinematicsError,
    PredictorInputError,
    RtctlError,
)
from rtctl.limits import PANDA, CartesianLimits, JointLimits, PandaLimits

__version__ = "0.1.0"

_LAZY = {
    "Predictor": "rtctl.predictor",
    "Prediction": "rtctl.predictor",
    "BatchPrediction": "rtctl.predictor",
    "Controller": "rtctl.controller",
    "StepOutput": "rtctl.controller",
    "Status": "rtctl.controller",
    "ControllerConfig": "rtctl.config",
    "Interpolator": "rtctl.interpolate",
    "AssistConfig": "rtctl.assist",
    "GoalConfig": "rtctl.goals",
    "MaxEntConfig": "rtctl.intent",
}


def __getattr__(name: str):  # PEP 562: onnx/onnxruntime load on first use, not on import
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rtctl' has no attribute {name!r}")


__all__ = [
    "PANDA",
    "AssistConfig",
    "CartesianLimits",
    "Controller",
    "ControllerConfig",
    "ConfigError",
    "DataError",
    "GoalConfig",
    "Interpolator",
    "JointLimits",
    "KinematicsError",
    "MaxEntConfig",
    "PandaLimits",
    "Prediction",
    "Predictor",
    "PredictorInputError",
    "RtctlError",
    "Status",
    "StepOutput",
    "__version__",
]
