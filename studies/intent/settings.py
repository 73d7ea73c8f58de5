"""The change-of-intent study's fixed choices: noise levels, zone sizes, seed offsets, the
fusion's candidates, the estimators and their labels, the paper's claims, the participants."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

#: Noise half-widths eps [m] of the robustness zone (spec §3.2's recommendation).
EPSILONS = (0.0, 0.005, 0.01, 0.015, 0.02)
#: ``--quick``: two of them.
QUICK_EPSILONS = (0.0, 0.02)
#: Ticks a trial needs before and after the switch to be kept.
MIN_ZONE_TICKS = 5
#: The spec's switch fraction of the initial distance to goal A (§4.5).
SWITCH_FRACTION = (0.3, 0.6)
#: Tuning recordings use seeds ``--seed + TUNE_SEED_OFFSET + i`` (disjoint from the reported).
TUNE_SEED_OFFSET = 1000
#: Forgetting factors tried for ``estimators.fuse`` on the tuning recordings.
LAMBDAS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
#: Outlier mass per goal in ``estimators.fuse``'s likelihood (accuracy is flat over 1e-3 .. 0.1 on
#: exploratory seeds 100-109, used for nothing else).
OUTLIER = 0.01
#: Relative tolerance under which two goal probabilities are a tie.
TIE_RTOL = 1e-9
#: Stored positions are rounded to this many decimals of a metre (1 um).
POSITION_DECIMALS = 6
ESTIMATORS = (
    "rt",
    "rt_fused",
    "rt_filter",
    "maxent",
    "maxent_frozen",
    "maxent_buttons",
    "maxent_frozen_buttons",
)
#: ``--maxent-input`` -> the MaxEnt pair (state-updating, as released) fed that input.
MAXENT_INPUTS = {
    "positions": ("maxent", "maxent_frozen"),
    "buttons": ("maxent_buttons", "maxent_frozen_buttons"),
}
#: Every MaxEnt estimator, the spec's pair first.
ALL_MAXENT = tuple(m for pair in MAXENT_INPUTS.values() for m in pair)
#: The spec's protocol (§3.3): MaxEnt's input derived from the replayed positions.
DEFAULT_MAXENT_INPUT = "positions"
LABELS = {
    "rt": "RT (controller's grid goal map)",
    "rt_fused": "RT + recursive fusion (ours)",
    "rt_filter": "RT + the calibrated Bayes filter (rtctl.belief_filter, u from positions)",
    "maxent": "MaxEnt IOC, state-updating, u from positions (spec)",
    "maxent_frozen": "MaxEnt IOC, as released (frozen state), u from positions (spec)",
    "maxent_buttons": "MaxEnt IOC, state-updating, u from buttons",
    "maxent_frozen_buttons": "MaxEnt IOC, as released (frozen state), u from buttons",
}
#: Short names of the MaxEnt variants in the reading.
READ_NAMES = {
    "maxent": "state-updating, u from positions",
    "maxent_frozen": "as released, u from positions",
    "maxent_buttons": "state-updating, u from buttons",
    "maxent_frozen_buttons": "as released, u from buttons",
}
#: The paper's qualitative result (Sec. V, "Experiment of Intent Estimation"; no numbers given).
PAPER_CLAIMS = (
    {"zone": "robustness", "epsilons_m": [0.0, 0.005, 0.01], "paper": "RT > MaxEnt"},
    {"zone": "robustness", "epsilons_m": [0.02], "paper": "MaxEnt > RT"},
    {"zone": "adaptability", "epsilons_m": [], "paper": "RT > MaxEnt"},
)
PAPER = {
    "figure": "Fig. 8(b)",
    "trajectories": 10,
    "text": (
        "Adaptability of RT higher than MaxEnt IOC; for eps <= 0.01 m RT outperforms MaxEnt IOC; "
        "at eps = 0.02 m MaxEnt IOC outperforms RT (RT mistakes the high noise for an intent "
        "change). No numbers are given; the eps set is not stated."
    ),
}


def operator_config(seed: int):
    """The participant of ``seed`` (as ``hil.run`` draws it) with the spec's switch fraction."""
    from hil.person.operator import OperatorConfig

    return replace(
        OperatorConfig.draw(np.random.default_rng([seed, 1])), switch_fraction=SWITCH_FRACTION
    )
