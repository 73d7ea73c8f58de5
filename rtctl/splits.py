"""The project's fixed split of a dataset into train, validation and test: by seed for MMC
data, by round and with held-out styles and scene families for operator data."""

from __future__ import annotations

import numpy as np

from rtctl.data import TrajectorySet
from rtctl.errors import DataError
from rtctl.vocab import OPERATOR_STYLES, SCENE_FAMILIES

#: Operator data's held-out part: every trial of these styles or scene families is test only.
HELDOUT_STYLES = ("hesitant", "single_axis")
HELDOUT_FAMILIES = ("same_line",)


#: Seed of the project's fixed split (the authors' train_test_split used random_state=42 too).
SPLIT_SEED = 42


def split_indices(
    n: int, seed: int = SPLIT_SEED, test_fraction: float = 0.1, val_fraction: float = 0.05
) -> dict[str, np.ndarray]:
    """A fixed train/val/test split of ``n`` trajectories.

    ``test_fraction`` of all trajectories are test; ``val_fraction`` of the rest are validation
    (carved out of train); the remainder is train. The same ``(n, seed)`` always gives the same
    split. Each index array is sorted.
    """
    if n < 3:
        raise DataError("<split>", f"need at least 3 trajectories to split, got {n}")
    perm = np.random.default_rng(seed).permutation(n)
    n_test = max(1, round(n * test_fraction))
    n_val = max(1, round((n - n_test) * val_fraction))
    return {
        "test": np.sort(perm[:n_test]),
        "val": np.sort(perm[n_test : n_test + n_val]),
        "train": np.sort(perm[n_test + n_val :]),
    }


def _unit_hash(seed: int, keys: np.ndarray) -> np.ndarray:
    """A fixed uniform number in [0, 1) per key (splitmix64 of ``seed`` and the key)."""
    x = np.asarray(keys, dtype=np.int64).astype(np.uint64)
    x = x ^ np.uint64((seed * 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF)
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def _codes(names: tuple[str, ...], chosen: tuple[str, ...]) -> list[int]:
    return [names.index(c) for c in chosen]


def operator_split(
    ts: TrajectorySet,
    seed: int = SPLIT_SEED,
    test_fraction: float = 0.1,
    val_fraction: float = 0.05,
) -> dict[str, np.ndarray]:
    """The fixed split of operator data (``rtctl generate --source operators``).

    ``test_heldout``: every trajectory of a style in :data:`HELDOUT_STYLES` or a scene family in
    :data:`HELDOUT_FAMILIES`: never trained or validated on. The rest is split at random by
    round (``operator_seed``: one participant on one table), so no table or participant is in
    two splits: ``test_fraction`` of the rounds are ``test_seen``, ``val_fraction`` of the
    others ``val``, the remainder ``train``. A round's split depends on ``(seed, its
    operator_seed)`` only, so adding shards never moves a trajectory. ``test`` is
    ``test_heldout`` and ``test_seen`` together. Each index array is sorted.

    Raises:
        DataError: ``ts`` has no ``style``, ``scene_family`` or ``operator_seed`` field.
    """
    missing = [k for k in ("style", "scene_family", "operator_seed") if k not in ts.extras]
    if missing:
        raise DataError("<split>", f"not operator data: no field {', '.join(map(repr, missing))}")
    e = ts.extras
    held = np.isin(e["style"], _codes(OPERATOR_STYLES, HELDOUT_STYLES))
    held |= np.isin(e["scene_family"], _codes(SCENE_FAMILIES, HELDOUT_FAMILIES))
    u = _unit_hash(seed, e["operator_seed"])
    seen_test = ~held & (u < test_fraction)
    val = ~held & ~seen_test & (u < test_fraction + val_fraction * (1.0 - test_fraction))
    train = ~held & ~seen_test & ~val
    return {
        "train": np.flatnonzero(train),
        "val": np.flatnonzero(val),
        "test": np.flatnonzero(held | seen_test),
        "test_heldout": np.flatnonzero(held),
        "test_seen": np.flatnonzero(seen_test),
    }


def split(ts: TrajectorySet, seed: int = SPLIT_SEED) -> dict[str, np.ndarray]:
    """The fixed split of a loaded set: :func:`operator_split` for operator data (it has a
    ``style`` field), else :func:`split_indices` of its length."""
    return operator_split(ts, seed) if "style" in ts.extras else split_indices(len(ts), seed)
