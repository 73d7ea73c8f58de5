"""Assistance laws behind one signature, so the controller picks one at construction and
``Controller.step()`` never branches on the mode.

A law turns the grasp point ``x (3,)`` [m], the user's velocity ``v_u (3,)`` [m/s] (non-zero:
the controller does not call a law without input), the goals ``(G, 3)`` [m], the
:class:`~rtctl.belief.GoalBelief` and the :class:`~rtctl.history.HistoryBuffer` into an assisted
velocity ``(3,)`` [m/s] and the :class:`~rtctl.assist.AssistWeights` that made it. The
arithmetic is in :mod:`rtctl.assist`; this module only wires the belief's outputs to it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from rtctl.assist import AssistWeights, maxent_blend, rt_blend

if TYPE_CHECKING:
    from rtctl.belief import GoalBelief
    from rtctl.config import ControllerConfig
    from rtctl.history import HistoryBuffer

#: ``law(x, v_u, goals, belief, history, cfg) -> (v, weights)``.
AssistLaw = Callable[
    [np.ndarray, np.ndarray, np.ndarray, "GoalBelief", "HistoryBuffer", "ControllerConfig"],
    tuple[np.ndarray, AssistWeights],
]

#: The weights of a law without a blend (frozen, so one instance serves every step).
NO_WEIGHTS = AssistWeights()


def rt_law(x, v_u, goals, belief, history, cfg) -> tuple[np.ndarray, AssistWeights]:
    """The RT potential field (:func:`rtctl.assist.rt_blend`) on the belief's goal
    probabilities and most-likely trajectory; ``N_past`` is the history's pressed samples."""
    return rt_blend(
        x,
        v_u,
        goals,
        belief.probs,
        belief.prediction,
        history.active_samples,
        belief.n_pred,
        cfg.v_max,
        cfg.assist,
    )


def maxent_law(x, v_u, goals, belief, history, cfg) -> tuple[np.ndarray, AssistWeights]:
    """RT_ws's MaxEnt blend (:func:`rtctl.assist.maxent_blend`) on the belief's probabilities."""
    return maxent_blend(x, v_u, goals, belief.probs, cfg.v_max), NO_WEIGHTS


def teleop_law(x, v_u, goals, belief, history, cfg) -> tuple[np.ndarray, AssistWeights]:
    """The user's command, unassisted."""
    return v_u, NO_WEIGHTS


#: The law each controller mode runs.
LAWS: dict[str, AssistLaw] = {"rt": rt_law, "maxent": maxent_law, "teleop": teleop_law}
