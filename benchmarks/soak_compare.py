"""The soak's arithmetic (``benchmarks.hil_soak``): interleaved blocks merged into one run, and
each run compared with the floor of its own set-up: share ratios, ratios at every late-start
tolerance, and an exact test of whether the counts put a ratio over or under the target."""

from __future__ import annotations

import math

__all__ = [
    "FLOOR",
    "binomial_tails",
    "floor_ratios",
    "merge_blocks",
    "ratio_tests",
    "ratios_of",
    "tolerance_ratios",
]

#: the floor each variant's misses are compared with (the same process set-up, doing nothing)
FLOOR = {"processes_fifo": "empty_fifo", "fifo": "empty_fifo"}


def merge_blocks(blocks: list[dict]) -> dict:
    """One variant's interleaved blocks as one run: counts summed, the worst of the worst, the
    ten worst cycles over all blocks; each block's own record kept under ``blocks``."""
    first = blocks[0]
    keys = ("variant", "setup", "rate_hz", "spin_us", "catch_up", "cpu")
    out = {k: first[k] for k in keys if k in first}
    for k in ("seconds", "cycles", "deadline_misses", "episodes"):
        out[k] = sum(b[k] for b in blocks)
    out["miss_share"] = out["deadline_misses"] / max(out["cycles"], 1)
    if all("late_starts" in b for b in blocks):
        out["late_tolerance"] = first["late_tolerance"]
        out["late_starts"] = sum(b["late_starts"] for b in blocks)
        out["skipped"] = sum(b["skipped"] for b in blocks)
        out["late_start_share"] = out["late_starts"] / max(out["cycles"], 1)
        out["late_start_over"] = {
            k: sum(b["late_start_over"][k] for b in blocks) for k in first["late_start_over"]
        }
        out["worst_start_ms"] = max(b["worst_start_ms"] for b in blocks)
    out["late_periods"] = [sum(c) for c in zip(*(b["late_periods"] for b in blocks), strict=True)]
    out["worst_lateness_ms"] = max(b["worst_lateness_ms"] for b in blocks)
    for k in ("trials", "success", "late_commands", "robot_rejected", "driver_rejected"):
        if k in first and all(b.get(k) is not None for b in blocks):
            out[k] = sum(b[k] for b in blocks)  # success: a count of trials
    if all(b.get("steal_ms") is not None for b in blocks):
        out["steal_ms"] = round(sum(b["steal_ms"] for b in blocks), 1)
    if "step_latency_us" in first:  # per block (percentiles do not add up)
        out["step_latency_us"] = max((b["step_latency_us"] for b in blocks), key=_p99)
        out["step_latency_us_per_block"] = [b["step_latency_us"] for b in blocks]
    for node in ("robot_phases", "driver_phases"):
        if node in first:
            worst = [w for b in blocks for w in b[node]["worst_cycles"]]
            out[node] = {
                "worst_cycles": sorted(worst, key=lambda w: -w["total_us"])[:10],
                "phases_per_block": [b[node]["phases"] for b in blocks],
            }
    if all("trial_change_us" in b for b in blocks):  # the robot's change-overs (hil.nodes.robot)
        changes = [b["trial_change_us"] for b in blocks]
        out["trial_change_us"] = {
            "n": sum(c["n"] for c in changes),
            "max": max((c["max"] for c in changes if c["n"]), default=None),
            "p50_per_block": [c.get("p50") for c in changes],
        }
    for k in ("split", "worker"):
        if k in first:
            out[k] = first[k] if k == "split" else [b.get(k) for b in blocks]
    out["blocks"] = blocks
    return out


def _p99(lat: dict) -> float:
    return lat.get("p99") or 0.0


def _with_floors(runs: list[dict], field: str):
    """``(label, run, floor)`` for each run (not a floor itself) whose floor (:data:`FLOOR`;
    ``empty`` otherwise) ran at the same rate and length, where both measured ``field``;
    ``label`` is ``"variant@rateHz"``."""
    by = {(r["variant"], r["rate_hz"], r["seconds"]): r for r in runs}
    for r in runs:
        if r["variant"].startswith("empty") or field not in r:
            continue
        f = by.get((FLOOR.get(r["variant"], "empty"), r["rate_hz"], r["seconds"]))
        if f is not None and field in f:
            yield f"{r['variant']}@{r['rate_hz']:g}Hz", r, f


def floor_ratios(runs: list[dict], share: str = "miss_share") -> dict:
    """Each run's ``share`` (``"miss_share"``: overruns; ``"late_start_share"``: late starts)
    over its floor's (:func:`_with_floors`): ``{"variant@rate": ratio}`` (None where the
    floor's is 0)."""
    return {
        key: round(r[share] / f[share], 2) if f[share] else None
        for key, r, f in _with_floors(runs, share)
    }


def tolerance_ratios(runs: list[dict]) -> dict:
    """Late starts over the floor's at each of the pacer's lateness thresholds [periods], per
    cycle: ``{"variant@rate": {threshold: ratio}}``, so the ratio can be read at any
    tolerance."""
    return {
        key: {
            k: round(n / f["late_start_over"][k] * f["cycles"] / r["cycles"], 2)
            if f["late_start_over"][k]
            else None
            for k, n in r["late_start_over"].items()
        }
        for key, r, f in _with_floors(runs, "late_start_over")
    }


def binomial_tails(k: int, n: int, p: float) -> tuple[float, float]:
    """``(P(X >= k), P(X <= k))`` for ``X ~ Binomial(n, p)``, summed in logs (n in the
    thousands)."""
    if n == 0:
        return 1.0, 1.0
    if p <= 0.0 or p >= 1.0:
        at = 0 if p <= 0.0 else n
        return float(k <= at), float(k >= at)

    def pmf(i: int) -> float:
        log = math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1)
        return math.exp(log + i * math.log(p) + (n - i) * math.log1p(-p))

    pm = [pmf(i) for i in range(n + 1)]
    return min(1.0, sum(pm[k:])), min(1.0, sum(pm[: k + 1]))


def ratio_tests(runs: list[dict], target: float = 2.0) -> dict:
    """Whether each run's late starts lie above or below ``target`` x its floor's by more than
    chance: given ``a`` late starts in ``ca`` cycles and the floor's ``b`` in ``cb``, and both
    Poisson with the run's rate ``target`` x the floor's, ``a`` of the ``a + b`` is binomial
    with ``p = target ca / (target ca + cb)``. ``p_over``: P(at least ``a``), small where the
    ratio is over the target; ``p_under``: P(at most ``a``), small where it is under.
    ``{"variant@rate": {"late_starts", "floor_late_starts", "p_over", "p_under"}}``."""
    out = {}
    for key, r, f in _with_floors(runs, "late_starts"):
        a, b = r["late_starts"], f["late_starts"]
        p = target * r["cycles"] / (target * r["cycles"] + f["cycles"])
        over, under = binomial_tails(a, a + b, p)
        out[key] = {
            "late_starts": a,
            "floor_late_starts": b,
            "target": target,
            "p_over": round(over, 4),
            "p_under": round(under, 4),
        }
    return out


def ratios_of(runs: list[dict]) -> dict:
    """The result's comparisons with the same-run floor."""
    return {
        "late_start_share_over_floor": floor_ratios(runs, "late_start_share"),
        "late_start_ratio_test": ratio_tests(runs),
        "late_start_over_floor_by_tolerance": tolerance_ratios(runs),
        "miss_share_over_floor": floor_ratios(runs),
    }
