"""The recorded trials: lockstep HIL teleop runs (so the inputs do not depend on any assistant),
one per (scene, style, operator seed), each run's trials kept with the cubes on the table, the
intended goal per tick, the grasp-point path and the operator's inputs; cached per run."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Bumped when what a cached run holds changes.
CACHE_VERSION = 1


@dataclass(frozen=True)
class Trial:
    """One recorded reach.

    Attributes:
        scene, style, seed, round, index: where it came from (``index``: in the run's trials).
        cubes: ``(G, 3)`` [m] the cubes on the table at its start, in the controller's order.
        goal: index into ``cubes`` of the first goal; ``switch_goal``, ``switch_tick``: the
            switched-to goal and the first tick aimed at it (None without a switch).
        path: ``(T, 3)`` [m] grasp point at every 0.1 s operator tick.
        inputs: ``(T, 3)`` the input chosen at each tick: buttons in {-1, 0, 1}, or a twist
            [m/s] (``twist``).
        success: the grasped cube is the final intended one.
    """

    scene: str
    style: str
    seed: int
    round: int
    index: int
    cubes: np.ndarray
    goal: int
    switch_goal: int | None
    switch_tick: int | None
    path: np.ndarray
    inputs: np.ndarray
    twist: bool
    success: bool

    def truth(self) -> np.ndarray:
        """``(T,)`` the intended goal's index at each tick."""
        t = np.full(len(self.path), self.goal)
        if self.switch_goal is not None and self.switch_tick is not None:
            t[self.switch_tick :] = self.switch_goal
        return t


def trials_from_run(res: dict[str, Any], scene: str, style: str, cubes: list) -> list[Trial]:
    """The trials of one ``hil.run.run(...).to_dict()``; the cubes on the table are rebuilt per
    round (all at the start, minus each earlier trial's grasped cube)."""
    out: list[Trial] = []
    remaining: dict[int, list[int]] = {}
    for i, t in enumerate(res["trials"]):
        on_table = remaining.setdefault(t["round"], list(range(len(cubes))))
        ids = list(on_table)
        if t["grasped"] is not None and t["grasped"] in on_table:
            on_table.remove(t["grasped"])
        sw = t["switch_goal"] if t["switch_tick"] is not None else None
        final = t["goal"] if sw is None else sw
        inputs = np.array(t["buttons"], dtype=np.float64).reshape(-1, 3)
        out.append(
            Trial(
                scene=scene,
                style=style,
                seed=int(res["seed"]),
                round=int(t["round"]),
                index=i,
                cubes=np.array([cubes[j] for j in ids], dtype=np.float64).reshape(-1, 3),
                goal=ids.index(t["goal"]),
                switch_goal=None if sw is None else ids.index(sw),
                switch_tick=None if sw is None else int(t["switch_tick"]),
                path=np.array(t["path"], dtype=np.float64).reshape(-1, 3),
                inputs=inputs,
                twist=style == "continuous",
                success=t["grasped"] == final,
            )
        )
    return out


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """One teleop lockstep run of ``job`` (scene, style, seed, rounds, cubes); its result's
    trials, JSON-able (top level so that a process pool can call it)."""
    from hil.person.styles import style_config
    from hil.run import RunConfig, run

    cfg = RunConfig(
        mode="teleop",
        model=None,
        rounds=job["rounds"],
        seed=job["seed"],
        operator=style_config(job["style"], job["seed"]),
        switch=job["style"] == "switch",
        record_paths=True,
        cubes=tuple(tuple(c) for c in job["cubes"]),
    )
    res = run(cfg).to_dict()
    keep = ("round", "goal", "grasped", "switch_goal", "switch_tick", "path", "buttons")
    return {"seed": res["seed"], "trials": [{k: t[k] for k in keep} for t in res["trials"]]}


def make_jobs(spec) -> list[dict[str, Any]]:
    """Jobs of ``(scene, style, seeds, rounds)`` specs (:mod:`studies.belief.settings`)."""
    from hil.world.scenes import builtin

    scenes = builtin()
    return [
        {
            "scene": sc,
            "style": st,
            "seed": s,
            "rounds": r,
            "cubes": [list(c) for c in scenes[sc].cubes_for(s)],
        }
        for sc, st, seeds, r in spec
        for s in seeds
    ]


def _key(job: dict[str, Any]) -> str:
    blob = json.dumps({**job, "v": CACHE_VERSION}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def record(
    jobs: list[dict[str, Any]], cache: Path | None, workers: int, desc: str, progress: bool
) -> list[Trial]:
    """Every job's trials (in job order); each run is cached as ``cache/<key>.json`` (None: no
    cache), so a rerun replays without simulating. Every run is seeded: neither the cache nor
    ``workers`` changes a trial."""
    from rtctl.progress import Progress

    results: dict[int, dict[str, Any]] = {}
    todo = []
    for i, j in enumerate(jobs):
        f = cache / f"{_key(j)}.json" if cache is not None else None
        if f is not None and f.is_file():
            try:
                results[i] = json.loads(f.read_text())
                continue
            except (OSError, json.JSONDecodeError):
                pass
        todo.append(i)
    bar = Progress(len(jobs), desc=desc, unit="run", initial=len(results)) if progress else None

    def keep(i: int, r: dict[str, Any]) -> None:
        results[i] = r
        if cache is not None:
            cache.mkdir(parents=True, exist_ok=True)
            tmp = cache / f".{_key(jobs[i])}.tmp"
            tmp.write_text(json.dumps(r))
            os.replace(tmp, cache / f"{_key(jobs[i])}.json")
        if bar:
            bar.update()

    try:
        if workers <= 1 or len(todo) <= 1:
            for i in todo:
                keep(i, run_job(jobs[i]))
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(workers) as pool:
                for i, r in zip(todo, pool.imap(run_job, [jobs[i] for i in todo]), strict=True):
                    keep(i, r)
    finally:
        if bar:
            bar.close()
    out: list[Trial] = []
    for i, j in enumerate(jobs):
        out += trials_from_run(results[i], j["scene"], j["style"], j["cubes"])
    return out
