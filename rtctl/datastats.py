"""Summary figures of a trajectory set (:class:`rtctl.data.TrajectorySet`): what
``rtctl data info`` prints and a generator's manifest records."""

from __future__ import annotations

from typing import Any

import numpy as np

from rtctl.data import TrajectorySet
from rtctl.vocab import ASSIST_MODES, OPERATOR_STYLES, SCENE_FAMILIES


def _named_counts(codes: np.ndarray, names: tuple[str, ...]) -> dict[str, int]:
    values, counts = np.unique(codes, return_counts=True)
    return {
        (names[v] if 0 <= v < len(names) else f"code {v}"): int(c)
        for v, c in zip(values, counts, strict=True)
    }


def operator_statistics(ts: TrajectorySet) -> dict[str, Any]:
    """What operator data holds: trajectories per style, assistance mode and scene family,
    success, time-outs, intent switches, cubes per table, ticks with a non-zero input, and where
    the data has them the obstacles (trajectories with boxes, boxes per table, their tops [m])."""
    e = ts.extras
    out: dict[str, Any] = {
        k: _named_counts(e[k], names)
        for k, names in (
            ("style", OPERATOR_STYLES),
            ("assist_mode", ASSIST_MODES),
            ("scene_family", SCENE_FAMILIES),
        )
        if k in e
    }
    if "success" in e:
        out["success_rate"] = round(float(np.mean(e["success"])), 4)
    if "grasped" in e:
        out["timeouts"] = int(np.sum(e["grasped"] < 0))
    if "switch_tick" in e:
        out["switches"] = int(np.sum(e["switch_tick"] >= 0))
    if "cubes" in e:
        n = np.sum(~np.isnan(e["cubes"][:, :, 0]), axis=1)
        out["cubes"] = {"min": int(n.min()), "max": int(n.max())}
    if "obstacles" in e:  # (N, B, 6): centre and half extents, NaN rows pad
        b = e["obstacles"]
        there = ~np.isnan(b[:, :, 0])
        top = (b[..., 2] + b[..., 5])[there]
        out["obstacles"] = {
            "trajectories": int(np.sum(there.any(axis=1))),
            "max_boxes": int(there.sum(axis=1).max()),
            "top_m": [round(float(top.min()), 3), round(float(top.max()), 3)] if top.size else None,
        }
    if "user" in e:
        out["input_share"] = round(float(np.mean(np.any(e["user"] != 0, axis=1))), 4)
    return out


def statistics(ts: TrajectorySet) -> dict[str, Any]:
    """Summary figures of a trajectory set (what ``rtctl data info`` prints).

    Speeds are taken at 10 Hz (every second tick of a 20 Hz set, phase 0), the model's rate:
    ``|p[k] - p[k-1]| / dt`` pooled over all frames of all trajectories.
    """
    lengths = ts.lengths
    if len(ts) == 0:
        return {"count": 0, "frequency_hz": ts.frequency_hz}
    starts = ts.ee[ts.offsets[:-1], :3]
    ends = ts.ee[ts.offsets[1:] - 1, :3]
    stride = max(1, round(ts.frequency_hz / 10))
    dt = stride / ts.frequency_hz
    speeds = np.concatenate(
        [
            np.linalg.norm(np.diff(ts.positions(i)[::stride], axis=0), axis=1) / dt
            for i in range(len(ts))
        ]
    )
    pct = (5, 50, 95)

    def rng3(a: np.ndarray) -> dict[str, list[float]]:
        return {
            f"p{p}": [round(float(x), 4) for x in np.percentile(a, p, axis=0)] for p in (5, 95)
        } | {
            "min": [round(float(x), 4) for x in a.min(0)],
            "max": [round(float(x), 4) for x in a.max(0)],
        }

    return {
        "count": len(ts),
        "frequency_hz": ts.frequency_hz,
        "ticks": int(lengths.sum()),
        "length": {
            "min": int(lengths.min()),
            "median": float(np.median(lengths)),
            "mean": round(float(lengths.mean()), 2),
            "max": int(lengths.max()),
            **{f"p{p}": float(np.percentile(lengths, p)) for p in pct},
        },
        "start_xyz": rng3(starts),
        "end_xyz": rng3(ends),
        "end_height": {f"p{p}": round(float(np.percentile(ends[:, 2], p)), 4) for p in pct}
        | {"min": round(float(ends[:, 2].min()), 4), "max": round(float(ends[:, 2].max()), 4)},
        "speed_10hz": {f"p{p}": round(float(np.percentile(speeds, p)), 4) for p in (5, 50, 95, 99)}
        | {"max": round(float(speeds.max()), 4)},
    } | ({"operator": operator_statistics(ts)} if "style" in ts.extras else {})
