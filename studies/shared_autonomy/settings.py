"""The shared-autonomy study's fixed choices: methods, metrics, seed ranges, the paper's
Table II, the participants' draws and the measurement logs under ``results/``."""

from __future__ import annotations

from typing import Any

import numpy as np

from studies import logs

NAME = "shared_autonomy"
METHODS = ("teleop", "maxent-frozen", "maxent", "rt")
METRICS = ("time_s", "inputs", "path_m")
METRIC_LABEL = {
    "time_s": "time per trial [s]",
    "inputs": "inputs per trial",
    "path_m": "path per round [m]",
}
#: First seed of the calibration operators (the reported ones must not reach it).
CAL_SEED0 = 1000
#: First seed of the operators any RT tuning may look at (disjoint from both).
TUNE_SEED0 = 2000
#: The paper's Table II (robot-trajectron.tex, ``\\label{tab:real}``): mean, sd over 10 people.
PAPER: dict[str, dict[str, tuple[float, float]]] = {
    "teleop": {"time_s": (9.36, 0.71), "inputs": (41.8, 2.8), "path_m": (2.452, 0.246)},
    "maxent": {"time_s": (7.24, 0.33), "inputs": (33.8, 1.2), "path_m": (2.007, 0.060)},
    "rt": {"time_s": (7.17, 0.43), "inputs": (33.8, 1.3), "path_m": (1.981, 0.092)},
}
#: Which paper row each of our methods is compared with (the paper ran MaxEnt as released).
PAPER_ROW = {"teleop": "teleop", "maxent-frozen": "maxent", "rt": "rt", "rt-tuned": "rt"}
#: The straight-line sum per round the paper's ratio uses (home to each cube, spec §3.1) [m].
PAPER_STRAIGHT_M = 1.82
TARGET_RATIO = 1.35
GOAL_REDUCTION_PCT = 20.0
#: The offline calibration (hil/person/operator.py): teleop path / straight, pooled over the trials
#: of operators 1000-1009, one round each, ``OperatorConfig.draw`` variants.
CALIBRATION_LOG = "shared_autonomy_calibration_log.json"
#: The search for a better RT setting, on the tuning operators only (seeds 2000-2009, one round
#: each, calibrated operators; per-operator means, then the mean over the 10): time per trial
#: [s], inputs per trial, path per round [m], success rate. No setting beat the defaults on all
#: three metrics without losing success (a wrong cube grasped), so no tuned variant is reported.
TUNING_LOG = "shared_autonomy_tuning_log.json"


def calibration_log() -> dict[str, Any]:
    """The offline calibration log (:data:`CALIBRATION_LOG` under ``results/``)."""
    return logs.load(CALIBRATION_LOG)


def tuning_log() -> dict[str, Any]:
    """The RT tuning search's log (:data:`TUNING_LOG` under ``results/``)."""
    return logs.load(TUNING_LOG)


def operator_config(seed: int, calibrated: bool = True):
    """The participant of ``seed`` (as ``hil.run.run(seed=seed)`` draws it)."""
    from hil.person.operator import OperatorConfig

    rng = np.random.default_rng([seed, 1])
    return OperatorConfig.draw(rng) if calibrated else OperatorConfig.draw_uncalibrated(rng)


def method_order(seed: int, methods: tuple[str, ...]) -> list[str]:
    """The operator's randomised order of ``methods`` (seeded by ``[seed, 2]``)."""
    perm = np.random.default_rng([seed, 2]).permutation(len(methods))
    return [methods[int(i)] for i in perm]
