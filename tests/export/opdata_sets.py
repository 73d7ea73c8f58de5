"""Tiny trajectory sets made in memory for the mix and operator-evaluation tests: MMC-like
reaches, and operator-format trials (style, scene family, round seed, input) whose rounds fall
in every part of :func:`rtctl.splits.operator_split`."""

from __future__ import annotations

import numpy as np

from rtctl import data, splits, vocab


def reaches(n: int, ticks: int = 60, seed: int = 0) -> data.TrajectorySet:
    """``n`` smooth 20 Hz reaches of ``ticks`` ticks (60: one 20-frame window at 10 Hz)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, ticks)[:, None]
    s = 3 * s**2 - 2 * s**3
    ee, targets = [], []
    for _ in range(n):
        p0 = rng.uniform([0.3, -0.2, 0.3], [0.6, 0.2, 0.5])
        p1 = rng.uniform([0.3, -0.3, 0.05], [0.7, 0.3, 0.1])
        ee.append(np.hstack([p0 + (p1 - p0) * s, np.tile([0.0, 0.0, 0.0, 1.0], (ticks, 1))]))
        targets.append(p1)
    return data.TrajectorySet(
        ee=np.concatenate(ee).astype(np.float32),
        offsets=np.arange(n + 1, dtype=np.int64) * ticks,
        target=np.asarray(targets, np.float32).reshape(n, 3),
        frequency_hz=20,
    )


def round_seeds(part: str, n: int) -> list[int]:
    """``n`` operator seeds whose rounds :func:`rtctl.splits.operator_split` puts in ``part``
    (``train``, ``val`` or ``test_seen``, for a style and family that are not held out)."""
    seeds = np.arange(1_000_000, 1_020_000)
    u = splits._unit_hash(splits.SPLIT_SEED, seeds)
    lo, hi = {"test_seen": (0.0, 0.1), "val": (0.1, 0.145), "train": (0.2, 1.0)}[part]
    return [int(x) for x in seeds[(u >= lo) & (u < hi)][:n]]


def axis_moves(trials: list[tuple[str, str, int]], ticks: int = 80, seed: int = 0):
    """Operator-format trials ``(style, family, operator_seed)``: button-like motion along one
    axis at a time (with 0.5 mm noise), the axis switching at random ticks; ``user`` is the
    pressed direction."""
    rng = np.random.default_rng(seed)
    ee, user, target = [], [], []
    for _ in trials:
        u = np.zeros((ticks, 3), np.float32)
        t, axis = 0, 0
        while t < ticks:
            k = int(rng.integers(15, 45))
            u[t : t + k, axis] = rng.choice([-1.0, 1.0])
            t, axis = t + k, (axis + 1) % 3
        p = np.array([0.4, 0.0, 0.4]) + np.concatenate(([[0, 0, 0]], np.cumsum(u[:-1] * 0.005, 0)))
        p = p + rng.normal(0.0, 5e-4, p.shape)  # so constant velocity is not exact
        ee.append(np.hstack([p, np.tile([0.0, 0.0, 0.0, 1.0], (ticks, 1))]))
        user.append(u)
        target.append(p[-1])
    n = len(trials)
    style = [vocab.OPERATOR_STYLES.index(s) for s, _, _ in trials]
    family = [vocab.SCENE_FAMILIES.index(f) for _, f, _ in trials]
    return data.TrajectorySet(
        ee=np.concatenate(ee).astype(np.float32),
        offsets=np.arange(n + 1, dtype=np.int64) * ticks,
        target=np.asarray(target, np.float32),
        frequency_hz=20,
        extras={
            "user": np.concatenate(user),
            "style": np.asarray(style, np.int64),
            "scene_family": np.asarray(family, np.int64),
            "operator_seed": np.asarray([s for _, _, s in trials], np.int64),
        },
    )


def operator_trials(per_part: int = 4) -> list[tuple[str, str, int]]:
    """Trials in every part of the split: train, val and seen test (six_button and
    continuous on the paper table), held out by style (hesitant) and by family (same_line)."""
    out = []
    for part in ("train", "val", "test_seen"):
        for i, s in enumerate(round_seeds(part, per_part)):
            out.append(("six_button" if i % 2 else "continuous", "paper", s))
    extra = round_seeds("train", 3 * per_part)[per_part:]
    out += [("hesitant", "wide", s) for s in extra[:per_part]]
    out += [("six_button", "same_line", s) for s in extra[per_part:]]
    return out


def with_cubes(ts: data.TrajectorySet, offsets: list[list[float]]) -> data.TrajectorySet:
    """``ts`` with a table per trial (``extras["cubes"]``, NaN-padded to 8 as the generator
    writes it): the trial's end point, then that point shifted by each of ``offsets`` [m]."""
    cubes = np.full((len(ts), 8, 3), np.nan, np.float32)
    cubes[:, 0] = ts.target
    for i, off in enumerate(offsets, 1):
        cubes[:, i] = ts.target + np.float32(off)
    ts.extras["cubes"] = cubes
    return ts
