"""The shared-autonomy benchmark's runs: methods, cells (scene x operator style), jobs, and a
resumable, parallel loop over them.

A **method** is a law and a belief (:data:`METHODS`):

* ``teleop``: the operator's command alone;
* ``maxent`` / ``maxent-frozen``: the MaxEnt-IOC law with its belief, state-updating
  (``MaxEntConfig()``) or as the authors released it (``MaxEntConfig(frozen_state=True)``);
* ``rt``: the shipped default ``ControllerConfig(mode="rt")`` on ``--model``;
* ``rt-paper``: the paper's configuration, the authors' arithmetic: their grid goal map
  (:data:`rtctl.goals.AUTHORS_GRID`: corner lattice, scaled units, both Gaussian bugs) and
  their unclipped goal weight (``AssistConfig(w_g_max=None)``);
* the **no-model bounds** of RT: ``rt-cv`` (the shipped law and belief, the learned
  most-likely trajectory replaced by a constant-velocity extrapolation of the history:
  :class:`hil.run.bounds.ConstantVelocityPath`) and ``rt-nomodel`` (no ONNX at all: the
  motion-only filter and a constant-velocity path); ``rt`` minus them is what the model adds;
* the **bounds** of each law: ``rt-oracle`` / ``maxent-oracle`` (the law fed the cube the
  operator is reaching for, certain: :class:`hil.run.bounds.OracleBelief`) and ``rt-uniform`` /
  ``maxent-uniform`` (every cube equally likely: :class:`hil.run.bounds.UniformBelief`); the RT
  bounds keep RT's predicted trajectory for the trajectory-following field;
* ``rt`` is the shipped default (:class:`rtctl.ControllerConfig` with ``mode="rt"``: issue 15's
  calibrated Bayes filter over the goals with the confidence goal weight) on ``--model``;
* further options as ``rt-<option>``: ``rt-grid`` (RT's own grid goal map as the belief with
  the max goal-weight rule: the default before issue 15), ``rt-fusion`` (those maps fused
  recursively, ``goal_fusion=0.9``), ``rt-analytic`` (normalised analytic goal
  probabilities), ``rt-filter`` (the filter and confidence weight without the approach guard:
  the shipped default before the guard), ``rt-approach`` (the approach guard,
  ``AssistConfig.approach_height``, for every goal, not only where another cube lies on the
  way as in the shipped default, ``rtctl.config.SHIPPED_ASSIST``), ``rt-descent`` (the
  shipped law with the user's final descent, ``AssistConfig.descent_height`` at
  :data:`DESCENT_HEIGHT`), ``rt-notrigger`` (the shipped law without its trigger guard,
  ``AssistConfig.trigger_radius=None``: the shipped default before the guard), ``rt-gate``
  (the shipped law following the model's path with the anchor's learned gate,
  ``ControllerConfig.path_gate=True``, instead of its regime gains).

A **cell** is ``"<scene>/<style>"``: a table (:mod:`hil.world.scenes`) and an
operator style (:mod:`hil.person.styles`). In every cell operator ``i`` has the seed ``seed + i``
(its parameters ``hil.person.styles.style_config(style, seed)``, its random table if the scene is
drawn) and every method of it runs with that run seed, so the methods see the same
first-round cube order. A **job** is one ``hil.run.run`` of (cell, operator seed, method).
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.world.scenes import Scene
from rtctl.errors import ConfigError
from studies.shared_autonomy.run import summarise_run

#: Every method the benchmark knows, in report order.
METHODS = (
    "teleop",
    "maxent-frozen",
    "maxent",
    "maxent-uniform",
    "maxent-oracle",
    "rt",
    "rt-paper",
    "rt-grid",
    "rt-fusion",
    "rt-analytic",
    "rt-filter",
    "rt-approach",
    "rt-descent",
    "rt-notrigger",
    "rt-gate",
    "rt-uniform",
    "rt-oracle",
    "rt-cv",
    "rt-nomodel",
    "rt-oracle-cv",
)
#: The operator styles of a default run: every style but ``single_axis`` (close to
#: ``six_button``'s greedy half) and ``hesitant`` (the slowest, 1.7x six_button's trial time),
#: which the 45-minute budget on 2 cores leaves out (measured: the 35-cell grid ran at ~5 runs
#: per minute, 60 min); ``--styles`` adds them.
DEFAULT_STYLES = ("six_button", "continuous", "noisy", "laggy", "switch")
#: Methods run only on request (``--methods``): the budget leaves them out of a default run.
ON_REQUEST = (
    "rt-grid", "rt-fusion", "rt-analytic", "rt-filter", "rt-approach", "rt-descent", "rt-notrigger",
    "rt-gate", "rt-oracle-cv",
)  # fmt: skip
#: The methods of a default run: every method but :data:`ON_REQUEST`, in report order.
DEFAULT_METHODS = tuple(m for m in METHODS if m not in ON_REQUEST)
#: ``rt-descent``'s height [m] below which the descent is the user's: the approach guard's
#: pre-grasp height, above the HIL's 0.10 m grasp trigger.
DESCENT_HEIGHT = 0.12
#: The law each method runs, whose oracle its captured share is measured against.
LAW = {m: ("teleop" if m == "teleop" else m.split("-")[0]) for m in METHODS}
BOUNDS = {"rt": ("rt-uniform", "rt-oracle"), "maxent": ("maxent-uniform", "maxent-oracle")}
#: The no-model bounds of RT (``hil.run.config.RunConfig.belief``): what the learned model adds
#: is ``rt`` minus these.
NO_MODEL = {"rt-cv": "cv", "rt-nomodel": "nomodel"}
#: The ceiling of the model contribution under RT's law (``ceiling`` in
#: :mod:`bench_analysis`): the oracle (the true goal, the learned path) minus each no-model
#: bound (what ``rt`` minus it would be with a perfect belief), and minus ``rt-oracle-cv``
#: (the true goal, a constant-velocity path: the path's own share once the goal is known).
CEILING = {"rt-oracle": (*NO_MODEL, "rt-oracle-cv")}
#: The beliefs of the bounds that are no belief of their own (:data:`NO_MODEL` and the oracle
#: over a constant-velocity path).
PHYSICS_PATH = NO_MODEL | {"rt-oracle-cv": "oracle-cv"}


def method_run_kwargs(method: str, model: str) -> dict[str, Any]:
    """The :class:`hil.run.config.RunConfig` fields of ``method`` (mode, model, belief,
    controller overrides)."""
    from dataclasses import replace

    from rtctl.assist import AssistConfig
    from rtctl.config import SHIPPED_ASSIST
    from rtctl.goals import AUTHORS_GRID, GoalConfig
    from rtctl.intent import MaxEntConfig

    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if method == "teleop":
        return {"mode": "teleop", "model": None, "belief": "own", "controller": {}}
    if LAW[method] == "maxent":
        frozen = method == "maxent-frozen"
        belief = method.split("-")[1] if method in BOUNDS["maxent"] else "own"
        ctl = {"maxent": MaxEntConfig(frozen_state=frozen)}
        return {"mode": "maxent", "model": None, "belief": belief, "controller": ctl}
    belief = method.split("-")[1] if method in BOUNDS["rt"] else PHYSICS_PATH.get(method, "own")
    grid = {"belief": "own", "assist": AssistConfig(w_g_rule="max")}  # the pre-issue-15 default
    overrides: dict[str, dict[str, Any]] = {
        "rt-paper": {
            "belief": "own",
            "goal": AUTHORS_GRID,
            "assist": AssistConfig(w_g_rule="max", w_g_max=None),
        },
        "rt-grid": grid,
        "rt-fusion": grid | {"goal_fusion": 0.9},
        "rt-analytic": grid | {"goal": GoalConfig(method="analytic")},
        "rt-filter": {"belief": "filter", "assist": AssistConfig(w_g_rule="confidence")},
        "rt-approach": {"assist": replace(SHIPPED_ASSIST, approach_clearance=None)},
        "rt-descent": {"assist": replace(SHIPPED_ASSIST, descent_height=DESCENT_HEIGHT)},
        "rt-notrigger": {"assist": replace(SHIPPED_ASSIST, trigger_radius=None)},
        "rt-gate": {"path_gate": True},
    }
    return {"mode": "rt", "model": model, "belief": belief, "controller": overrides.get(method, {})}


def parse_list(text: str, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    """``"a,b"`` -> ``("a", "b")``, each checked against ``known`` (one-line error)."""
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [t for t in items if t not in known]
    if bad or not items:
        raise ConfigError(f"{what} {','.join(bad) or text!r}: expected some of {', '.join(known)}")
    return items


def select_cells(scenes: list[Scene], styles: tuple[str, ...], patterns: str | None) -> list[str]:
    """Cell names ``scene/style`` of every scene x style, filtered by ``patterns`` (comma
    separated shell globs, e.g. ``"paper/*,*/noisy"``); an empty selection is an error."""
    import fnmatch

    cells = [f"{s.name}/{st}" for s in scenes for st in styles]
    if patterns is None:
        return cells
    pats = [p.strip() for p in patterns.split(",") if p.strip()]
    out = [c for c in cells if any(fnmatch.fnmatchcase(c, p) for p in pats)]
    if not out:
        raise ConfigError(f"--cells {patterns!r} selects none of {', '.join(cells)}")
    return out


def make_jobs(
    cells: list[str], scenes: dict[str, Scene], seeds: list[int], methods: tuple[str, ...],
    rounds: int, model: str, robot: str = "panda", engine: str = "lockstep",
) -> list[dict[str, Any]]:  # fmt: skip
    """One job per cell, operator seed and method (plain JSON-able dicts). Another ``robot``
    than the Panda, or the kinematic ``engine``, is named in each job (and so in its cache
    key); the Panda's lockstep jobs are what they were before robots were a setting."""
    arm = {} if robot == "panda" else {"robot": robot}
    arm |= {} if engine == "lockstep" else {"engine": engine}
    jobs = []
    for cell in cells:
        scene_name, style = cell.split("/")
        scene = scenes[scene_name]
        for seed in seeds:
            cubes = [list(c) for c in scene.cubes_for(seed)]
            # only a table with obstacles names them: an open table's jobs (and cache keys)
            # are what they were before obstacles
            walls = scene.obstacles_for(seed)
            boxes = {"obstacles": [b.to_json() for b in walls]} if walls else {}
            for m in methods:
                jobs.append(
                    {
                        "cell": cell,
                        "style": style,
                        "cubes": cubes,
                        **boxes,
                        "seed": seed,
                        "method": m,
                        "rounds": rounds,
                        "model": model,
                        **arm,
                    }
                )
    return jobs


def run_bench_job(job: dict[str, Any]) -> dict[str, Any]:
    """One lockstep ``hil.run.run`` of ``job`` (or, for ``job["engine"] == "kinematic"``, its
    kinematic twin :func:`hil.run.kinematic.run` on ``job["robot"]``), summarised
    (:func:`summarise_run`); top level so that a process pool can call it."""
    from hil.nodes.trial import trial_dict
    from hil.person.styles import style_config
    from hil.run import RunConfig, run
    from hil.run.kinematic import run as run_kinematic

    kw = method_run_kwargs(job["method"], job["model"])
    if "robot" in job:
        kw["controller"] = {**kw["controller"], "robot": job["robot"]}
    cfg = RunConfig(
        rounds=job["rounds"],
        seed=job["seed"],
        operator=style_config(job["style"], job["seed"]),
        switch=job["style"] == "switch",
        record_paths=True,
        cubes=tuple(tuple(c) for c in job["cubes"]),
        obstacles=tuple(job.get("obstacles", ())),
        **kw,
    )
    t0 = time.monotonic()
    if job.get("engine") == "kinematic":
        res = {"trials": [trial_dict(t) for t in run_kinematic(cfg)]}
    else:
        res = run(cfg).to_dict()
    out = summarise_run(res, job["rounds"], cfg.max_trial_s)
    wall = round(time.monotonic() - t0, 2)
    return {"job": {k: job[k] for k in ("cell", "seed", "method")}, "wall_s": wall, **out}


def job_key(job: dict[str, Any], model_sha: str) -> str:
    """A job's cache key: the hash of everything that decides its result."""
    blob = json.dumps({**job, "model": model_sha}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def run_cached(
    jobs: list[dict[str, Any]], workers: int, cache: Path, model_sha: str,
    fn: Callable[[dict[str, Any]], dict[str, Any]] = run_bench_job,
) -> list[dict[str, Any]]:  # fmt: skip
    """``fn`` over ``jobs`` (in order), each result also written to ``cache/<key>.json``
    (atomically) as it arrives, so an interrupted benchmark resumes where it stopped; results
    already in the cache are not rerun. Every run is seeded, so neither the cache nor
    ``workers`` changes a result. Ctrl-C or SIGTERM stops the workers and keeps what finished."""
    from rtctl.progress import Progress

    cache.mkdir(parents=True, exist_ok=True)
    keys = [job_key(j, model_sha) for j in jobs]
    done: dict[str, dict[str, Any]] = {}
    for k in keys:
        f = cache / f"{k}.json"
        if f.is_file():
            try:
                done[k] = json.loads(f.read_text())
            except (OSError, json.JSONDecodeError):
                pass  # a torn file from a kill: rerun it
    todo = [(k, j) for k, j in zip(keys, jobs, strict=True) if k not in done]
    bar = Progress(len(jobs), desc="shared-autonomy benchmark", unit="run", initial=len(done))

    def keep(k: str, j: dict[str, Any], r: dict[str, Any]) -> None:
        tmp = cache / f".{k}.tmp"
        tmp.write_text(json.dumps(r))
        os.replace(tmp, cache / f"{k}.json")
        done[k] = r
        bar.update(extra=f"{j['cell']} {j['method']} seed {j['seed']}")

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        if workers <= 1 or len(todo) <= 1:
            for k, j in todo:
                keep(k, j, fn(j))
        else:
            import multiprocessing as mp

            # leaving the with-block (also by Ctrl-C or SIGTERM) terminates the workers
            with mp.get_context("spawn").Pool(workers, _ignore_sigint) as pool:
                results = pool.imap(fn, [j for _, j in todo], chunksize=1)
                for (k, j), r in zip(todo, results, strict=True):
                    keep(k, j, r)
    finally:
        bar.close()
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    return [done[k] for k in keys]


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM stops a benchmark like Ctrl-C: finished runs stay in the cache."""
    raise KeyboardInterrupt


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
