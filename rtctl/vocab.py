"""The operator vocabularies of the dataset format: what the codes of operator data's
``style``, ``assist_mode`` and ``scene_family`` fields mean (a code keeps its meaning)."""

from __future__ import annotations

#: The codes of operator data's ``style``, ``assist_mode`` and ``scene_family`` (fixed: a code
#: keeps its meaning; :mod:`hil.person.styles`, ``rtctl.config.MODES``, :mod:`hil.world.scenes`).
OPERATOR_STYLES = (
    "six_button",
    "continuous",
    "noisy",
    "laggy",
    "single_axis",
    "hesitant",
    "switch",
    "reddy_laggy",
    "reddy_noisy",
    "single_dof",
    "mode_switch",
)
#: The styles operator data is made of unless ``--styles`` says otherwise: the project's own
#: seven (the field's four that follow them in :data:`OPERATOR_STYLES` are run on request).
DATA_STYLES = OPERATOR_STYLES[:7]
#: The styles whose ``user`` is a twist [m/s] (:mod:`hil.person.styles`' ``input="twist"``); every
#: other style's is six-button state in {-1, 0, 1}.
TWIST_STYLES = ("continuous",)
ASSIST_MODES = ("teleop", "maxent", "rt")
SCENE_FAMILIES = ("paper", "wide", "cluttered", "same_line", "random", "obstacles")
#: The families operator data is made of unless ``--families`` says otherwise: the five open
#: tables (``obstacles``, a board between home and some of the cubes, is run on request).
DATA_FAMILIES = SCENE_FAMILIES[:5]
