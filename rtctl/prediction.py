"""What a prediction is: the encoding of histories (:class:`Encoding`), the decoded modes
of one history (:class:`Prediction`) and of a batch (:class:`BatchPrediction`), as
:class:`rtctl.Predictor` and its bounded jobs (:mod:`rtctl.jobs`) return them. Shapes and units
in each class; ``H`` is the training horizon, ``decode_steps`` what the graph decodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rtctl.anchor import AnchorRows

#: :class:`rtctl.Predictor`, which imports this module (so it is not imported here, not even
#: for its type)
Predictor = Any


@dataclass(frozen=True)
class Encoding:
    """Encoder output for ``B`` histories: ``probs (B, K)`` p(z|x), the decoder's inputs and,
    from a graph with :attr:`Predictor.goal_input`, ``goal_probs (B, M)``: the model's
    posterior over the goal candidates given (``None`` otherwise)."""

    probs: np.ndarray
    h_x: np.ndarray
    present: np.ndarray
    origin: np.ndarray
    goal_probs: np.ndarray | None = None
    #: With a :class:`~rtctl.anchor.PhysicsAnchor` (not the identity): each history's anchor.
    anchor: AnchorRows | None = None

    def __len__(self) -> int:
        return self.probs.shape[0]


class Prediction:
    """The prediction for one history (see the module docstring for the fields).

    ``modes`` holds the decoded latent classes ``mode_index`` (all K by default; only the
    most likely with ``Predictor.decode(enc, modes="ml")``), ``mode_probs`` is always the full
    ``(K,)`` prior p(z|x).
    """

    def __init__(self, predictor: Predictor, enc: Encoding, index: int, arrays: dict) -> None:
        self._predictor = predictor
        self._enc = enc
        self._i = index
        H = predictor.horizon
        self.mode_probs: np.ndarray = enc.probs[index]
        #: ``(S,)`` latent class of each decoded mode.
        self.mode_index: np.ndarray = arrays["mode_index"][index]
        #: ``(S, decode_steps, 3)`` [m] mean-feedback positions of the decoded modes, all steps.
        self.extended_means: np.ndarray = arrays["positions"][index]
        #: ``(S, decode_steps, 3, 3)`` [m^2] their position covariances, all steps.
        self.extended_covs: np.ndarray = arrays["position_cov"][index]
        self.modes: np.ndarray = self.extended_means[:, :H]
        self.position_means: np.ndarray = self.modes
        self.position_covs: np.ndarray = self.extended_covs[:, :H]
        self.best_mode: int = int(np.argmax(self.mode_probs))
        where = np.flatnonzero(self.mode_index == self.best_mode)
        self.most_likely: np.ndarray = self.modes[int(where[0]) if where.size else 0]

    @property
    def origin(self) -> np.ndarray:
        """The present position ``(3,)`` [m] the prediction starts from."""
        return self._enc.origin[self._i]

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` trajectories ``(n, H, 3)`` [m] drawn from the model: z ~ p(z|x) and Gaussian
        velocity noise fed back through the decoder. Seeded by ``rng`` alone."""
        one = row_of(self._enc, self._i)
        return self._predictor.sample(one, n, rng)[0]


class BatchPrediction:
    """Predictions for ``B`` histories; ``bp[i]`` is the :class:`Prediction` of history ``i``.
    ``most_likely (B, H, 3)``, ``modes (B, S, H, 3)``, ``position_covs (B, S, H, 3, 3)``,
    ``mode_probs (B, K)``, ``mode_index (B, S)`` as arrays."""

    def __init__(self, predictor: Predictor, enc: Encoding, arrays: dict) -> None:
        self._predictor, self._enc, self._arrays = predictor, enc, arrays
        H = predictor.horizon
        self.mode_probs = enc.probs
        self.mode_index = arrays["mode_index"]
        self.modes = arrays["positions"][:, :, :H]
        self.position_covs = arrays["position_cov"][:, :, :H]
        p = np.take_along_axis(enc.probs, self.mode_index, 1)
        best = np.argmax(p, -1)
        self.most_likely = self.modes[np.arange(len(best)), best]

    def __len__(self) -> int:
        return len(self._enc)

    def __getitem__(self, i: int) -> Prediction:
        return Prediction(self._predictor, self._enc, i, self._arrays)


def row_of(e: Encoding, i: int) -> Encoding:
    """Row ``i`` of ``e`` as an encoding of one history."""
    gp, a, r = e.goal_probs, e.anchor, slice(i, i + 1)
    return Encoding(
        e.probs[r], e.h_x[r], e.present[r], e.origin[r],
        goal_probs=None if gp is None else gp[r],
        anchor=None if a is None else a.row(i),
    )  # fmt: skip


def anchored(p: Predictor, enc: Encoding, arrays: dict) -> dict:
    """``arrays`` with the decoded ``positions`` anchored (:mod:`rtctl.anchor`) where
    ``enc`` carries gains."""
    if enc.anchor is not None:
        arrays["positions"] = enc.anchor.apply(arrays["positions"], p.dt)
    return arrays
