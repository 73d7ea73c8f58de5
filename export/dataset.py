"""Training windows for the RT model (specs/rt-model.md §2), numpy only.

Every training trajectory gives two 10 Hz sequences (phases 0 and 1 of the 20 Hz ticks); their
states come from :func:`rtctl.features.state_sequence` on the whole sequence. Each epoch draws
a present index ``t ~ U{3, ..., len - 12}`` per sequence: history = frames ``[t-8, t)``
(left-padded with NaN when ``t < 8``), future = frames ``[t, t+12)``. Sequences shorter than 15
frames at 10 Hz cannot give a window and are dropped (the authors' fallback there was a bug,
spec §7.8).

Windows are in SI units; the ×15 "model units" of the original code live in the model only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from export.windows import Windows
from rtctl.data import TrajectorySet
from rtctl.features import HISTORY, HORIZON, MIN_HISTORY, decimate, state_sequence

#: Shortest history the model is trained on (frames).


@dataclass(frozen=True)
class SequenceBank:
    """All 10 Hz state sequences of a split, concatenated.

    Attributes:
        states: ``(sum L, 9)`` states ``[p, v, a]`` (SI).
        starts: ``(S,)`` first row of each sequence.
        lengths: ``(S,)`` frames per sequence.
        traj: ``(S,)`` source trajectory index.
    """

    states: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    traj: np.ndarray

    def __len__(self) -> int:
        return int(self.starts.shape[0])


def sequence_bank(ts: TrajectorySet, phases: tuple[int, ...] = (0, 1)) -> SequenceBank:
    """Decimate every trajectory at each phase and keep those long enough for a window."""
    need = MIN_HISTORY + HORIZON
    seqs, traj = [], []
    for i in range(len(ts)):
        for ph in phases:
            s = state_sequence(decimate(ts.positions(i), ts.frequency_hz, phase=ph))
            if s.shape[0] >= need:
                seqs.append(s)
                traj.append(i)
    lengths = np.array([s.shape[0] for s in seqs], dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
    return SequenceBank(
        states=np.concatenate(seqs).astype(np.float32) if seqs else np.zeros((0, 9), np.float32),
        starts=starts,
        lengths=lengths,
        traj=np.asarray(traj, dtype=np.int64),
    )


def sample_windows(
    bank: SequenceBank, rng: np.random.Generator, index: np.ndarray | None = None
) -> Windows:
    """One window per sequence (or per ``index``) with a random present index.

    ``t`` is uniform on ``{3, ..., L - 12}``; the history holds ``min(t, 8)`` valid frames.
    """
    idx = np.arange(len(bank)) if index is None else np.asarray(index)
    L = bank.lengths[idx]
    t = rng.integers(MIN_HISTORY, L - HORIZON + 1)  # inclusive upper bound L - 12
    base = bank.starts[idx] + t  # row of the first future frame
    h_rows = base[:, None] + np.arange(-HISTORY, 0)[None, :]  # (B, 8)
    valid = np.arange(-HISTORY, 0)[None, :] >= -t[:, None]
    history = bank.states[np.where(valid, h_rows, 0)]
    history[~valid] = np.nan
    f_rows = base[:, None] + np.arange(HORIZON)[None, :]
    return Windows(
        history=history,
        n_history=np.minimum(t, HISTORY).astype(np.int64),
        future=bank.states[f_rows, :3],
        traj=bank.traj[idx],
    )
