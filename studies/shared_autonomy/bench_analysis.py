"""The shared-autonomy benchmark's numbers: per cell and overall, each method's success, time,
inputs and path, the share of its law's oracle gain it captures, and paired tests against
both MaxEnt variants.

Per cell (scene x style), per method: ``success`` is the fraction of the cell's trials that
grasped the intended cube; on a table with obstacles ``collisions`` the fraction of its trials
in which the arm touched one (overall: the mean over the cells with obstacles,
``n_obstacle_cells`` of them); ``time_s``, ``inputs`` are the mean over operators of each
operator's mean over its successful trials, ``path_m`` the same for the path per round (the
mean successful trial's path x the trials per round), ``time_penalised_s`` the mean over
operators of the time with a failure costing the 40 s time-out.
``captured_time = (teleop - method) / (teleop - oracle)`` (and ``captured_path``), with the
oracle of the method's own law (``rt-oracle`` for every ``rt*`` row, ``maxent-oracle`` for
``maxent*``): 0 is teleop, 1 is the oracle; ``None`` where a needed row was not run or the
oracle gains nothing (|teleop - oracle| < 1e-9). ``p_vs_<maxent>``: the exact sign-flip test
over operators of the per-operator time difference (``p_path_vs_<maxent>``, ``path_vs_<maxent>``:
the same for the path per round [m]); ``time_vs_<maxent>``: the mean
difference [s] over trials and its 95 % interval (normal approximation of the difference of
two means over successful trials; the operators' runs are seeded alike, so it is slightly
conservative). ``belief_gap``: per law, ``uniform - oracle`` time and path, what a perfect
belief is worth in this cell.

Overall: every cell weighted equally (the mean of the cell means; success the mean of the
cells' rates; captured shares from those means); the tests and intervals over the
(cell, operator) units, each unit's difference being that operator's per-trial mean
difference; besides both MaxEnt variants, every method of a law is also compared with that
law's uniform bound (``p_vs_rt-uniform``, ``time_vs_rt-uniform``: what its belief adds).

**Model contribution** (``rt``'s row, ``model_contribution``, per cell and overall): ``rt``
minus each no-model bound run (``rt-cv``: the learned trajectory replaced by constant velocity;
``rt-nomodel``: no model at all), for ``time_s``, ``path_m`` and ``success``, each
``{"diff", "ci95"}``: per cell over trials (time and path of the successful ones, as
``time_vs_<maxent>``; success the difference of rates, normal interval), overall over the
(cell, operator) units (path per round; with the sign-flip ``p`` for time and path). A
negative time or path, or a positive success, is what the model adds.

**Ceiling** (``rt-oracle``'s row, ``ceiling``, per cell and overall, where the bounds ran):
the same differences for ``rt-oracle`` minus each no-model bound (what ``rt`` minus it would
be if the model made the belief perfect: the ceiling of the model contribution under this law)
and
minus ``rt-oracle-cv`` (the goal known, the path from physics: what the learned path itself
adds once the goal is known).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from studies.shared_autonomy.bench import BOUNDS, CEILING, LAW, NO_MODEL
from studies.stats import sign_flip_test

BASELINES = ("maxent", "maxent-frozen")
#: What the learned model adds: ``rt`` minus each no-model bound (module doc).
MODEL = "rt"
_METRICS = ("time_s", "inputs", "path_m", "time_penalised_s")


def _nanmean(v: list[float]) -> float:
    a = np.asarray(v, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else float("nan")


def _num(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _captured(rows: dict[str, dict], m: str, key: str) -> float | None:
    law = LAW[m]
    if law == "teleop":
        return 0.0
    oracle = BOUNDS[law][1]
    if "teleop" not in rows or oracle not in rows:
        return None
    t, o, v = rows["teleop"][key], rows[oracle][key], rows[m][key]
    if not all(isinstance(x, float) and math.isfinite(x) for x in (t, o, v)) or abs(t - o) < 1e-9:
        return None
    return float((t - v) / (t - o))


def _welch(a: list[float], b: list[float]) -> dict[str, Any]:
    """Mean of ``a`` minus mean of ``b`` and its normal-approximation 95 % interval."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    if x.size < 2 or y.size < 2:
        return {"diff": None, "ci95": None}
    d = float(x.mean() - y.mean())
    h = 1.96 * math.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
    return {"diff": d, "ci95": [d - h, d + h]}


def cell_table(runs: dict[str, list[dict]]) -> dict[str, dict[str, Any]]:
    """``runs``: method -> its runs in the cell (one per operator, same operator order) ->
    the cell's rows (module doc)."""
    rows: dict[str, dict[str, Any]] = {}
    for m, rs in runs.items():
        trials = [t for r in rs for t in r["trials"]]
        rows[m] = {
            "success": float(np.mean([t["success"] for t in trials])) if trials else float("nan"),
            **(
                {"collisions": float(np.mean([t["collision"] for t in trials]))}
                if trials and "collision" in trials[0]
                else {}
            ),
            **{k: _nanmean([r["means"][k] for r in rs]) for k in _METRICS},
            "n_trials": len(trials),
            "n_operators": len(rs),
        }
    for m in rows:
        rows[m]["captured_time"] = _captured(rows, m, "time_s")
        rows[m]["captured_path"] = _captured(rows, m, "path_m")
        for base in BASELINES:
            if base not in runs or m == base:
                continue
            d = [
                a["means"]["time_s"] - b["means"]["time_s"]
                for a, b in zip(runs[m], runs[base], strict=True)
            ]
            d = [v for v in d if math.isfinite(v)]
            rows[m][f"p_vs_{base}"] = sign_flip_test(np.array(d)) if d else None
            ok = [
                [t["time_s"] for r in runs[x] for t in r["trials"] if t["success"]]
                for x in (m, base)
            ]
            rows[m][f"time_vs_{base}"] = _welch(*ok)
    if MODEL in runs:
        rows[MODEL]["model_contribution"] = {
            b: _cell_contribution(runs[MODEL], runs[b]) for b in NO_MODEL if b in runs
        }
    for top, under in CEILING.items():
        if top in runs and any(b in runs for b in under):
            rows[top]["ceiling"] = {
                b: _cell_contribution(runs[top], runs[b]) for b in under if b in runs
            }
    for row in rows.values():
        for k, v in row.items():
            if isinstance(v, float):
                row[k] = _num(v)
    return rows


def _rate_diff(a: list[bool], b: list[bool]) -> dict[str, Any]:
    """Success rate of ``a`` minus that of ``b`` and its normal-approximation 95 % interval."""
    if not a or not b:
        return {"diff": None, "ci95": None}
    pa, pb = float(np.mean(a)), float(np.mean(b))
    h = 1.96 * math.sqrt(pa * (1 - pa) / len(a) + pb * (1 - pb) / len(b))
    return {"diff": pa - pb, "ci95": [pa - pb - h, pa - pb + h]}


def _cell_contribution(model: list[dict], bound: list[dict]) -> dict[str, Any]:
    """One cell's ``model - bound``: time [s] and path [m] over successful trials (difference
    of means, 95 % interval as ``time_vs_<maxent>``), success rate (module doc)."""
    out: dict[str, Any] = {}
    for key in ("time_s", "path_m"):
        ok = [
            [t[key] for r in rs for t in r["trials"] if t["success"] and t.get(key) is not None]
            for rs in (model, bound)
        ]
        out[key] = _welch(*ok)
    ok = [[bool(t["success"]) for r in rs for t in r["trials"]] for rs in (model, bound)]
    out["success"] = _rate_diff(*ok)
    return out


def units_mean(d: np.ndarray) -> dict[str, Any]:
    """The mean of unit differences ``d`` and its 95 % interval (normal, over the units)."""
    if d.size < 2:
        return {"diff": float(d.mean()) if d.size else None, "ci95": None, "n_units": int(d.size)}
    h = 1.96 * float(d.std(ddof=1)) / math.sqrt(d.size)
    return {"diff": float(d.mean()), "ci95": [float(d.mean() - h), float(d.mean() + h)],
            "n_units": int(d.size)}  # fmt: skip


def _rate(run: dict) -> float:
    """A run's success rate."""
    return float(np.mean([t["success"] for t in run["trials"]]))


def _overall_contribution(
    runs: dict[str, dict[str, list[dict]]], bound: str, model: str = MODEL
) -> dict[str, Any]:
    """Pooled ``model - bound`` over the (cell, operator) units: time and path per round (each
    unit that operator's mean difference, with the sign-flip test's p), success rate."""
    out: dict[str, Any] = {}
    for key in ("time_s", "path_m"):
        d = _paired(runs, model, bound, key)
        out[key] = units_mean(d) | {"p": sign_flip_test(d) if d.size else None}
    succ = np.array(
        [
            _rate(a) - _rate(b)
            for c in runs
            for a, b in zip(runs[c][model], runs[c][bound], strict=True)
            if a["trials"] and b["trials"]
        ]
    )
    out["success"] = units_mean(succ)
    return out


def belief_gap(rows: dict[str, dict]) -> dict[str, dict[str, float | None]]:
    """Per law with both bounds run: ``uniform - oracle`` time [s] and path [m], and the time
    gap as a share of teleop - oracle (what a perfect belief adds over no information)."""
    out: dict[str, dict[str, float | None]] = {}
    for law, (uni, ora) in BOUNDS.items():
        if uni in rows and ora in rows:
            u, o = rows[uni], rows[ora]
            gt = None if u["time_s"] is None or o["time_s"] is None else u["time_s"] - o["time_s"]
            gp = None if u["path_m"] is None or o["path_m"] is None else u["path_m"] - o["path_m"]
            t = rows.get("teleop", {}).get("time_s")
            share = None
            if (
                gt is not None
                and t is not None
                and o["time_s"] is not None
                and t - o["time_s"] > 1e-9
            ):
                share = gt / (t - o["time_s"])
            out[law] = {"time_s": gt, "path_m": gp, "share_of_oracle_gain": share}
    return out


def _paired(runs: dict[str, dict[str, list[dict]]], m: str, base: str, key: str) -> np.ndarray:
    """Per-operator differences ``m - base`` of the mean ``key`` over every cell (finite only)."""
    d = np.array(
        [
            a["means"][key] - b["means"][key]
            for c in runs
            for a, b in zip(runs[c][m], runs[c][base], strict=True)
        ]
    )
    return d[np.isfinite(d)]


def overall_table(
    cells: dict[str, dict[str, dict]], runs: dict[str, dict[str, list[dict]]]
) -> dict[str, dict[str, Any]]:
    """Cells pooled, each weighted equally (module doc)."""
    methods = list(next(iter(cells.values())))
    rows: dict[str, dict[str, Any]] = {}
    for m in methods:
        col = [cells[c][m] for c in cells]
        hit = [r["collisions"] for r in col if r.get("collisions") is not None]
        rows[m] = {
            "success": _num(_nanmean([r["success"] for r in col])),
            **({"collisions": _num(_nanmean(hit)), "n_obstacle_cells": len(hit)} if hit else {}),
            **{
                k: _num(_nanmean([r[k] if r[k] is not None else math.nan for r in col]))
                for k in _METRICS
            },
            "n_trials": int(sum(r["n_trials"] for r in col)),
            "n_cells": len(col),
        }
    for m in rows:
        rows[m]["captured_time"] = _captured(rows, m, "time_s")
        rows[m]["captured_path"] = _captured(rows, m, "path_m")
        uniform = BOUNDS.get(LAW[m], (None,))[0]
        for base in (*BASELINES, uniform):
            if base is None or base not in rows or m == base:
                continue
            d = _paired(runs, m, base, "time_s")
            rows[m][f"p_vs_{base}"] = sign_flip_test(d) if d.size else None
            diff = units_mean(d)
            if d.size < 2:  # one unit: no interval, and no difference reported either
                diff["diff"] = None
            rows[m][f"time_vs_{base}"] = diff
            # the same paired test on the path per round (the issue asks for time and path)
            dp = _paired(runs, m, base, "path_m")
            rows[m][f"p_path_vs_{base}"] = sign_flip_test(dp) if dp.size else None
            rows[m][f"path_vs_{base}"] = float(dp.mean()) if dp.size else None
    if MODEL in rows:
        rows[MODEL]["model_contribution"] = {
            b: _overall_contribution(runs, b) for b in NO_MODEL if b in rows
        }
    for top, under in CEILING.items():
        if top in rows and any(b in rows for b in under):
            rows[top]["ceiling"] = {
                b: _overall_contribution(runs, b, top) for b in under if b in rows
            }
    return rows


def group_runs(results: list[dict], cells: list[str], methods: tuple[str, ...], seeds: list[int]):
    """``results`` (one per job) -> ``{cell: {method: [run per seed, in seed order]}}``."""
    by = {(r["job"]["cell"], r["job"]["method"], r["job"]["seed"]): r for r in results}
    return {c: {m: [by[(c, m, s)] for s in seeds] for m in methods} for c in cells}


def analyse(results: list[dict], cells: list[str], methods: tuple[str, ...], seeds: list[int]):
    """``(cells, overall, gaps)``: the per-cell rows, the overall rows and the per-cell belief
    gaps (module doc)."""
    runs = group_runs(results, cells, methods, seeds)
    tables = {c: cell_table(runs[c]) for c in cells}
    gaps = {c: belief_gap(tables[c]) for c in cells}
    return tables, overall_table(tables, runs), gaps


def precision(tables: dict[str, dict[str, dict]], method: str = "rt", base: str = "maxent"):
    """The median over cells of the 95 % interval's half-width of ``method - base`` time [s]
    (what one cell of this size can resolve), or None."""
    hw = []
    for rows in tables.values():
        ci = (rows.get(method, {}).get(f"time_vs_{base}") or {}).get("ci95")
        if ci:
            hw.append((ci[1] - ci[0]) / 2)
    return float(np.median(hw)) if hw else None
