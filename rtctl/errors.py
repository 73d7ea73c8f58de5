"""One exception tree for the whole library.

Programming and configuration errors raise; expected run-time conditions (no prediction yet,
stale input, limit hit) come back as statuses instead.

::

    RtctlError
     ├── ConfigError       a bad value in a config, a CLI argument or a model file's metadata
     ├── DataError         a dataset file that is missing, truncated or of the wrong schema
     ├── KinematicsError   a robot model that cannot be found or built, a bad joint vector
     └── PredictorInputError  a history the predictor cannot use (shape, length, non-finite)
"""

from __future__ import annotations


class RtctlError(Exception):
    """Base of every exception rtctl raises on purpose."""


class ConfigError(RtctlError, ValueError):
    """A configuration value is out of range or inconsistent."""


class DataError(RtctlError):
    """A dataset file cannot be used.

    Args:
        path: the file (or directory) at fault.
        problem: what is wrong, e.g. ``"field 'offsets' has shape (3,), expected (N+1,)"``.
    """

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class KinematicsError(RtctlError):
    """The robot model cannot be loaded or was given an invalid configuration."""


class PredictorInputError(RtctlError, ValueError):
    """A history given to :class:`rtctl.Predictor` has the wrong shape, is too short or holds
    non-finite values."""
