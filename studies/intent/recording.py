"""The recorded change-of-intent trajectories: simulated teleop runs through the HIL (the
study's one call of ``hil.run.run``), the trials kept, and their JSON file."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.errors import RtctlError
from studies.intent.settings import MIN_ZONE_TICKS, POSITION_DECIMALS, operator_config


@dataclass(frozen=True)
class Recording:
    """One change-of-intent trajectory.

    Attributes:
        seed, round, trial: where it came from (``hil.run.run(seed=seed)``, trial index in the
            run's ``trials``).
        cubes: ids (indices into ``PAPER_CUBES``) of the cubes on the table, the goal order.
        goal_a, goal_b: indices into ``cubes`` of the first and the switched-to goal.
        switch_tick: index into ``path`` of the first tick aimed at B.
        path: ``(T, 3)`` [m] grasp point at every 0.1 s tick, base frame.
        buttons: ``(T, 3)`` int in {-1, 0, 1}, the direction chosen at each tick.
    """

    seed: int
    round: int
    trial: int
    cubes: tuple[int, ...]
    goal_a: int
    goal_b: int
    switch_tick: int
    path: np.ndarray
    buttons: np.ndarray

    @property
    def goals(self) -> np.ndarray:
        """``(G, 3)`` [m] centres of the cubes on the table."""
        from rtctl.config import PAPER_CUBES

        return np.array([PAPER_CUBES[i] for i in self.cubes], dtype=np.float64)

    def truth(self) -> np.ndarray:
        """``(T,)`` intended goal index per tick: A before the switch, B from it on."""
        t = np.full(len(self.path), self.goal_a)
        t[self.switch_tick :] = self.goal_b
        return t

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["cubes"] = list(self.cubes)
        d["path"] = self.path.tolist()
        d["buttons"] = self.buttons.astype(int).tolist()
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> Recording:
        return Recording(
            seed=int(d["seed"]),
            round=int(d["round"]),
            trial=int(d["trial"]),
            cubes=tuple(int(i) for i in d["cubes"]),
            goal_a=int(d["goal_a"]),
            goal_b=int(d["goal_b"]),
            switch_tick=int(d["switch_tick"]),
            path=np.array(d["path"], dtype=np.float64).reshape(-1, 3),
            buttons=np.array(d["buttons"], dtype=np.int64).reshape(-1, 3),
        )


def recordings_from_run(
    res: dict, min_ticks: int = MIN_ZONE_TICKS
) -> tuple[list[Recording], dict[str, int]]:
    """The kept switch trials of one ``hil.run.run`` result, and counts of the dropped by reason.

    The cubes on the table are rebuilt per round: all four at the start, minus each earlier
    trial's ``grasped`` (the run removes the grasped cube, whichever it was)."""
    kept: list[Recording] = []
    dropped = {"no_switch": 0, "missed_goal_b": 0, "short_zone": 0}
    remaining: dict[int, list[int]] = {}
    for i, t in enumerate(res["trials"]):
        on_table = remaining.setdefault(t["round"], [0, 1, 2, 3])
        cubes = tuple(on_table)
        if t["grasped"] is not None:
            on_table.remove(t["grasped"])
        if t["switch_tick"] is None or t["switch_goal"] is None:
            dropped["no_switch"] += 1
            continue
        if t["grasped"] != t["switch_goal"]:
            dropped["missed_goal_b"] += 1
            continue
        s, n = int(t["switch_tick"]), len(t["path"])
        if s < min_ticks or n - s < min_ticks:
            dropped["short_zone"] += 1
            continue
        kept.append(
            Recording(
                seed=int(res["seed"]),
                round=int(t["round"]),
                trial=i,
                cubes=cubes,
                goal_a=cubes.index(t["goal"]),
                goal_b=cubes.index(t["switch_goal"]),
                switch_tick=s,
                path=np.round(np.array(t["path"], dtype=np.float64), POSITION_DECIMALS),
                buttons=np.array(t["buttons"], dtype=np.int64),
            )
        )
    return kept, dropped


def record(n: int, first_seed: int, desc: str, progress: bool = True) -> tuple[list, list, dict]:
    """Run teleop rounds with a switch, seed ``first_seed``, ``first_seed + 1``, ..., until ``n``
    trajectories are kept. Returns the recordings, the seeds used and the drop counts."""
    from hil.run import RunConfig, run
    from rtctl.progress import Progress

    recs: list[Recording] = []
    seeds: list[int] = []
    dropped = {"no_switch": 0, "missed_goal_b": 0, "short_zone": 0}
    bar = Progress(n, desc=desc, unit="traj") if progress else None
    seed = first_seed
    try:
        while len(recs) < n:
            if seed - first_seed > 4 * n + 10:
                raise RtctlError(f"only {len(recs)} of {n} switch trajectories after {seed} seeds")
            res = run(
                RunConfig(
                    mode="teleop",
                    model=None,
                    rounds=1,
                    seed=seed,
                    switch=True,
                    record_paths=True,
                    operator=operator_config(seed),
                )
            ).to_dict()
            got, d = recordings_from_run(res)
            got = got[: n - len(recs)]
            recs += got
            seeds.append(seed)
            for k, v in d.items():
                dropped[k] += v
            if bar:
                bar.update(len(got))
            seed += 1
    finally:
        if bar:
            bar.close()
    return recs, seeds, dropped


def save_recordings(path: Path, sets: dict[str, tuple[list[Recording], list[int]]]) -> None:
    """Write the recordings (``{name: (recordings, seeds)}``) and their operators to JSON."""
    out = {
        name: {
            "seeds": seeds,
            "operators": {str(s): asdict(operator_config(s)) for s in seeds},
            "trajectories": [r.to_json() for r in recs],
        }
        for name, (recs, seeds) in sets.items()
    }
    out["units"] = "path [m] base frame, one row per 0.1 s tick; buttons in {-1,0,1} per tick"
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")


def load_recordings(path: str | Path, name: str = "reported") -> list[Recording]:
    """The recordings ``name`` ("reported" or "tuning") of a ``save_recordings`` file."""
    d = json.loads(Path(path).read_text())
    return [Recording.from_json(r) for r in d[name]["trajectories"]]
