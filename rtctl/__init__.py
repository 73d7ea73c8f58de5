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
    RtctlError,
)
from rtctl.limits import PANDA, CartesianLimits, JointLimits, PandaLimits

__version__ = "0.1.0"

__all__ = [
    "PANDA",
    "CartesianLimits",
    "ConfigError",
    "DataError",
    "JointLimits",
    "KinematicsError",
    "PandaLimits",
    "RtctlError",
    "__version__",
]
