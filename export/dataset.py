"""Training windows for the RT model (docs/sources.md#protocol), numpy only.

Every training trajectory gives two 10 Hz sequences (phases 0 and 1 of the 20 Hz ticks); their
states come from :func:`rtctl.features.state_sequence` on the whole sequence. Each epoch draws
a present index ``t ~ U{3, ..., len - 12}`` per sequence: history = frames ``[t-8, t)``
(left-padded with NaN when ``t < 8``), future = frames ``[t, t+12)``. Sequences shorter than 15
frames at 10 Hz cannot give a window and are dropped (the authors' fallback there was a bug,
spec §7.8).

Windows are in SI units; the ×15 "model units" of the original code live in the model only.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from export.options import weights_ok
from export.windows import FRAME_DIM, Windows, concat_windows, trajectory_frames
from rtctl import data
from rtctl.data import TrajectorySet
from rtctl.errors import ConfigError
from rtctl.features import HISTORY, HORIZON, MIN_HISTORY
from rtctl.progress import plural


@dataclass(frozen=True)
class SequenceBank:
    """All 10 Hz state sequences of a split, concatenated.

    Attributes:
        states: ``(sum L, 37)`` frames: states ``[p, v, a]`` (SI), the operator's input frame
            and the goal candidates (:func:`export.windows.trajectory_frames`).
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
            s = trajectory_frames(ts, i, phase=ph)
            if s.shape[0] >= need:
                seqs.append(s)
                traj.append(i)
    lengths = np.array([s.shape[0] for s in seqs], dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
    return SequenceBank(
        states=np.concatenate(seqs).astype(np.float32)
        if seqs
        else np.zeros((0, FRAME_DIM), np.float32),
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


def concat_banks(banks: Sequence[SequenceBank]) -> SequenceBank:
    """The sequences of ``banks`` one after another (one bank: itself, unchanged)."""
    if len(banks) == 1:
        return banks[0]
    offsets = np.cumsum([0] + [b.states.shape[0] for b in banks[:-1]])
    return SequenceBank(
        states=np.concatenate([b.states for b in banks]),
        starts=np.concatenate([b.starts + o for b, o in zip(banks, offsets, strict=True)]),
        lengths=np.concatenate([b.lengths for b in banks]),
        traj=np.concatenate([b.traj for b in banks]),
    )


def allocate(n: int, weights: np.ndarray) -> np.ndarray:
    """``n`` split into whole counts in proportion to ``weights`` (largest remainder, ties to
    the lower index); they sum to ``n``."""
    raw = n * np.asarray(weights, dtype=np.float64) / float(np.sum(weights))
    counts = np.floor(raw).astype(np.int64)
    extra = np.argsort(-(raw - counts), kind="stable")[: n - int(counts.sum())]
    counts[extra] += 1
    return counts


def _draw(bank: SequenceBank, n: int, rng: np.random.Generator) -> Windows:
    """``n`` windows of ``bank`` in random order: one per sequence per pass (each pass with
    fresh present indices), as many passes as ``n`` needs, the last one cut short."""
    if n and not len(bank):
        raise ValueError("cannot draw windows from an empty bank")
    parts = [sample_windows(bank, rng, np.zeros(0, dtype=np.int64))]
    got = 0
    while got < n:
        w = sample_windows(bank, rng)
        parts.append(w.take(rng.permutation(len(bank))[: n - got]))
        got += len(parts[-1])
    return concat_windows(parts)


class Mix:
    """The train banks of one or more datasets, and how an epoch samples them.

    An epoch has ``len(self)`` windows (the banks' sequences together) in
    ``ceil(len / batch)`` batches. Without ``weights`` (proportional to size) the banks are
    joined and an epoch is one window per sequence in random order: with one dataset exactly
    what training always did. With ``weights`` each dataset gets its share of the epoch's
    windows (:func:`allocate`; a dataset smaller than its share is drawn in several passes),
    and a random order spreads them over the batches, so every batch holds each dataset at
    its weight on average. Everything comes from the epoch's ``rng``.
    """

    def __init__(self, banks: Sequence[SequenceBank], weights: Sequence[float] | None = None):
        self.banks = tuple(banks)
        self.sizes = np.array([len(b) for b in banks], dtype=np.int64)
        self.given = weights is not None and len(banks) > 1
        w = np.asarray(weights if self.given else self.sizes, dtype=np.float64)  # type: ignore[arg-type]
        self.weights = w / w.sum()
        self._joined = None if self.given else concat_banks(self.banks)

    def __len__(self) -> int:
        return int(self.sizes.sum())

    def epoch(self, rng: np.random.Generator) -> tuple[Windows, np.ndarray, np.ndarray]:
        """``(windows, order, source)``: batch ``b`` is ``windows.take(order[b*B:(b+1)*B])``;
        ``source[i]`` is the dataset (index) window ``i`` came from."""
        k = len(self.banks)
        if self._joined is not None:
            w = sample_windows(self._joined, rng)
            return w, rng.permutation(len(w)), np.repeat(np.arange(k), self.sizes)
        counts = allocate(len(self), self.weights)
        labels = rng.permutation(np.repeat(np.arange(k), counts))  # the dataset of each slot
        w = concat_windows([_draw(b, int(n), rng) for b, n in zip(self.banks, counts, strict=True)])
        order = np.empty(len(labels), dtype=np.int64)
        order[np.argsort(labels, kind="stable")] = np.arange(len(labels))
        return w, order, np.repeat(np.arange(k), counts)


def data_hash(path: str | Path) -> str:
    """Content hash of a dataset: sha256 of a ``.npz`` file, or of a directory's generator
    settings plus its shard hashes (stable when the same command regenerates it; the
    manifest's timing fields are left out)."""
    p = Path(path)
    if not p.is_dir():
        return data.sha256_file(p)
    m = data.read_manifest(p)
    key = json.dumps(
        {"config": m.get("config"), "shards": [s["sha256"] for s in m["shards"]]}, sort_keys=True
    )
    return hashlib.sha256(key.encode()).hexdigest()


@dataclass(frozen=True)
class Source:
    """One training dataset: where it is, its content hash, its split and what training uses
    of it (the train split's sequences, the validation split's windows)."""

    path: str
    sha256: str
    operators: bool
    trajectories: int
    split: dict[str, np.ndarray]
    bank: SequenceBank
    val: Windows


@dataclass(frozen=True)
class Validation:
    """The pooled validation windows of every dataset and the dataset of each (``source``)."""

    windows: Windows
    source: np.ndarray
    names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.windows)


def mix_spec(weights: list[float] | None, n: int) -> str | list[float]:
    """What the record keeps of ``--mix``: ``"proportional"`` or the normalised weights."""
    if weights is None or n == 1:
        return "proportional"
    w = np.asarray(weights, dtype=np.float64)
    return [round(float(x), 6) for x in w / w.sum()]


def identity(data_rec: dict[str, Any]) -> tuple[list[str], Any]:
    """The datasets (hashes, in order) and mix a run trains on: what ``--resume`` compares
    (a record from before mixes names one dataset, proportional)."""
    if "datasets" in data_rec:
        return [d["sha256"] for d in data_rec["datasets"]], data_rec["mix"]
    return [data_rec["sha256"]], "proportional"


def describe(identity: tuple[list[str], Any]) -> str:
    shas, mix = identity
    return f"{plural(len(shas), 'dataset')} {', '.join(h[:12] for h in shas)}, mix {mix}"


def data_record(sources: list[Source], mix: Mix, spec: Any) -> dict[str, Any]:
    """The record's ``data``: every dataset (path, hash, kind, weight, split sizes) and the
    totals; with one dataset its path and hash head it, as before mixes."""
    entries = [
        {
            "path": s.path,
            "sha256": s.sha256,
            "kind": "operators" if s.operators else "mmc",
            "weight": round(float(w), 6),
            "trajectories": s.trajectories,
            "split": {k: len(v) for k, v in s.split.items()},
            "train_sequences": len(s.bank),
            "val_windows": len(s.val),
        }
        for s, w in zip(sources, mix.weights, strict=True)
    ]
    if len(sources) == 1:
        head = {"path": sources[0].path, "sha256": sources[0].sha256}
    else:
        key = json.dumps([[s.sha256 for s in sources], spec])
        head = {
            "path": " + ".join(s.path for s in sources),
            "sha256": hashlib.sha256(key.encode()).hexdigest(),
        }
    return head | {
        "trajectories": sum(s.trajectories for s in sources),
        "train_sequences": len(mix),
        "val_windows": sum(len(s.val) for s in sources),
        "mix": spec,
        "datasets": entries,
    }


def check_mix(paths: list, weights: list[float] | None) -> None:
    if len({str(Path(p).resolve()) for p in paths}) < len(paths):
        raise ConfigError("--data: the same dataset is given twice; give each once")
    if weights is None:
        return
    if len(weights) != len(paths):
        raise ConfigError(
            f"--mix: {plural(len(weights), 'weight')} for {plural(len(paths), 'dataset')}; "
            "give one weight per --data, in the same order"
        )
    if not weights_ok([float(w) for w in weights]):
        raise ConfigError(
            f"--mix {weights}: weights must be finite, >= 0 and not all 0, with a finite sum"
        )
