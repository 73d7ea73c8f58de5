"""Replaying the recordings into every estimator, with and without position noise, and what the
study concludes from the counts: accuracies, paired differences, the paper's claims."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from studies.intent.estimators import (
    correct,
    filter_probs,
    fuse,
    maxent_probs,
    rt_scores,
    ties,
)
from studies.intent.recording import Recording
from studies.intent.settings import (
    ALL_MAXENT,
    DEFAULT_MAXENT_INPUT,
    LABELS,
    MAXENT_INPUTS,
    PAPER_CLAIMS,
)
from studies.stats import bootstrap_ratio_ci, sample_sd


def recording_stats(recs: list[Recording]) -> dict[str, float]:
    """What the position-fed MaxEnt works from, over the ticks before the switch: the per-tick
    displacement ``|x_{t+1} - x_t|`` [mm] (median and mean) and the shares of ticks with a
    non-zero displacement and with a button held."""
    steps, moved, pressed = [], 0, 0
    for r in recs:
        s = r.switch_tick
        d = np.linalg.norm(np.diff(r.path[: s + 1], axis=0), axis=1)
        steps.append(d)
        moved += int((d > 0).sum())
        pressed += int(np.any(r.buttons[:s] != 0, axis=1).sum())
    d = np.concatenate(steps) if steps else np.zeros(0)
    n = max(len(d), 1)
    return {
        "pre_switch_ticks": int(len(d)),
        "step_mm_median": round(1000 * float(np.median(d)), 3) if len(d) else 0.0,
        "step_mm_mean": round(1000 * float(d.mean()), 3) if len(d) else 0.0,
        "share_moving": round(moved / n, 4),
        "share_button_held": round(pressed / n, 4),
    }


@dataclass
class Counts:
    """Correct ticks per estimator.

    Attributes:
        robust: ``{name: (E, J, K)}`` correct ticks before the switch per eps, noise draw and
            trajectory.
        robust_ticks: ``(K,)`` ticks before the switch.
        adapt: ``{name: (K,)}`` correct ticks from the switch on (no noise).
        adapt_ticks: ``(K,)`` ticks from the switch on.
        robust_ties: ``{name: (K,)}`` ticks before the switch with a tie, without noise.
        adapt_ties: ``{name: (K,)}`` ticks from the switch on with a tie.
    """

    robust: dict[str, np.ndarray]
    robust_ticks: np.ndarray
    adapt: dict[str, np.ndarray]
    adapt_ticks: np.ndarray
    robust_ties: dict[str, np.ndarray]
    adapt_ties: dict[str, np.ndarray]

    def alias(self, name: str, source: str) -> None:
        """Make estimator ``name`` the same counts as ``source`` (e.g. ``rt_fused@0.6``)."""
        for d in (self.robust, self.adapt, self.robust_ties, self.adapt_ties):
            d[name] = d[source]


def noise_unit(rec: Recording, noise_seed: int, j: int) -> np.ndarray:
    """``(T, 3)`` i.i.d. U(-1, 1) draws for noise draw ``j`` of ``rec`` (scaled by eps)."""
    rng = np.random.default_rng([noise_seed, rec.seed, rec.round, rec.trial, j])
    return rng.uniform(-1.0, 1.0, rec.path.shape)


def _replay(
    predictor, cfg, rec: Recording, path: np.ndarray, lambdas, n: int | None = None
) -> dict[str, np.ndarray]:
    """Every estimator's ``(n, G)`` belief on the first ``n`` ticks (default all) of ``path``, a
    prefix of the recording, maybe noisy. Positions after ``n`` serve only as the successors
    position-fed MaxEnt needs (RT is causal and never sees them)."""
    from rtctl.intent import MaxEntConfig

    n = len(path) if n is None else n
    goals, buttons = rec.goals, rec.buttons[: len(path)]
    s = rt_scores(predictor, path[:n], goals, cfg)
    out = {"rt": s}
    for suffix, source in (("", "positions"), ("_buttons", "buttons")):
        for name, frozen in (("maxent", False), ("maxent_frozen", True)):
            mcfg = MaxEntConfig(frozen_state=frozen)
            p = maxent_probs(path, buttons, goals, mcfg, cfg.v_max, source=source)
            out[name + suffix] = p[:n]
    for lam in lambdas:
        out[f"rt_fused@{lam:g}"] = fuse(s, lam)
    out["rt_filter"] = filter_probs(s, path, goals, cfg.v_max, cfg.belief_filter)[:n]
    return out


def evaluate(
    recs: list[Recording],
    predictor,
    cfg,
    epsilons,
    noise_draws: int,
    noise_seed: int,
    lambdas,
    desc: str = "replay",
    progress: bool = True,
) -> Counts:
    """Replay every recording into every estimator (the package doc, steps 2-4)."""
    from rtctl.progress import Progress

    E, J, K = len(epsilons), noise_draws, len(recs)
    robust: dict[str, np.ndarray] = {}
    adapt: dict[str, np.ndarray] = {}
    tied: dict[str, np.ndarray] = {}
    tied_after: dict[str, np.ndarray] = {}
    n_noisy = sum(1 for e in epsilons if e > 0)
    bar = Progress(K * (1 + n_noisy * J), desc=desc, unit="replay") if progress else None
    try:
        for k, rec in enumerate(recs):
            s, truth = rec.switch_tick, rec.truth()
            clean = _replay(predictor, cfg, rec, rec.path, lambdas)
            for name, p in clean.items():
                c = correct(p, truth)
                robust.setdefault(name, np.zeros((E, J, K)))
                adapt.setdefault(name, np.zeros(K))[k] = c[s:].sum()
                tied.setdefault(name, np.zeros(K))[k] = ties(p[:s]).sum()
                tied_after.setdefault(name, np.zeros(K))[k] = ties(p[s:]).sum()
                for e_i, e in enumerate(epsilons):
                    if e == 0:
                        robust[name][e_i, :, k] = c[:s].sum()
            if bar:
                bar.update()
            for j in range(J):
                # ticks 0..s-1 are scored; x_s is only the successor of tick s - 1 (noisy too)
                u = noise_unit(rec, noise_seed, j)[: s + 1]
                for e_i, e in enumerate(epsilons):
                    if e == 0:
                        continue
                    noisy = rec.path[: s + 1] + e * u
                    for name, p in _replay(predictor, cfg, rec, noisy, lambdas, n=s).items():
                        robust[name][e_i, j, k] = correct(p, truth[:s]).sum()
                    if bar:
                        bar.update()
    finally:
        if bar:
            bar.close()
    return Counts(
        robust=robust,
        robust_ticks=np.array([r.switch_tick for r in recs], dtype=np.float64),
        adapt=adapt,
        adapt_ticks=np.array([len(r.path) - r.switch_tick for r in recs], dtype=np.float64),
        robust_ties=tied,
        adapt_ties=tied_after,
    )


def summarise(c: Counts, name: str, epsilons) -> dict[str, Any]:
    """Accuracy per eps (mean, sd over noise draws, sd over trajectories, 95% CI) and
    adaptability of estimator ``name``."""
    rob = []
    for e_i, e in enumerate(epsilons):
        h = c.robust[name][e_i]  # (J, K)
        pooled = h.sum(axis=1) / c.robust_ticks.sum()
        per_traj = h.mean(axis=0) / c.robust_ticks
        rob.append(
            {
                "epsilon_m": e,
                "mean": float(pooled.mean()),
                "sd_noise": sample_sd(pooled),
                "sd_traj": sample_sd(per_traj),
                "ci95_traj": bootstrap_ratio_ci(h.mean(axis=0), c.robust_ticks),
            }
        )
    a = c.adapt[name]
    per_traj = a / c.adapt_ticks
    ada = {
        "mean": float(a.sum() / c.adapt_ticks.sum()),
        "sd_traj": sample_sd(per_traj),
        "ci95_traj": bootstrap_ratio_ci(a, c.adapt_ticks),
    }
    return {
        "label": LABELS.get(name.split("@")[0], name),
        "robustness": rob,
        "adaptability": ada,
        "tie_share_before_switch_eps0": float(c.robust_ties[name].sum() / c.robust_ticks.sum()),
        "tie_share_after_switch": float(c.adapt_ties[name].sum() / c.adapt_ticks.sum()),
    }


def tuning_score(c: Counts, name: str, epsilons) -> float:
    """Selection criterion of the forgetting factor: robustness (mean over eps) and
    adaptability weighted equally, ``(mean_eps Acc(eps) + Ada) / 2``."""
    rob = [
        c.robust[name][e_i].sum(axis=1).mean() / c.robust_ticks.sum()
        for e_i in range(len(epsilons))
    ]
    return float((np.mean(rob) + c.adapt[name].sum() / c.adapt_ticks.sum()) / 2)


def _diff(c: Counts, a: str, b: str, e_i: int | None, seed: int = 0) -> dict[str, Any]:
    """Pooled accuracy of ``a`` minus ``b`` (paired over trajectories) with a 95% bootstrap CI;
    ``e_i`` None: adaptability."""
    if e_i is None:
        ha, hb, ticks = c.adapt[a], c.adapt[b], c.adapt_ticks
    else:
        ha, hb, ticks = c.robust[a][e_i].mean(0), c.robust[b][e_i].mean(0), c.robust_ticks
    d = ha - hb
    return {"diff": float(d.sum() / ticks.sum()), "ci95": bootstrap_ratio_ci(d, ticks, seed=seed)}


def compare(c: Counts, epsilons, rt: str, maxents=MAXENT_INPUTS[DEFAULT_MAXENT_INPUT]) -> dict:
    """``rt`` against the better of the MaxEnt variants ``maxents`` at each eps and in
    adaptability (the better one chosen per eps)."""
    rows = []
    for e_i, e in enumerate(epsilons):
        best = max(maxents, key=lambda m: c.robust[m][e_i].sum() / c.robust_ticks.sum())
        rows.append({"epsilon_m": e, "vs": best, **_diff(c, rt, best, e_i)})
    best = max(maxents, key=lambda m: c.adapt[m].sum())
    return {
        "against": list(maxents),
        "robustness": rows,
        "adaptability": {"vs": best, **_diff(c, rt, best, None)},
        "met": all(r["diff"] >= 0 for r in rows),
    }


def claims(
    c: Counts,
    epsilons,
    rt: str = "rt",
    judged=MAXENT_INPUTS[DEFAULT_MAXENT_INPUT],
    maxents=ALL_MAXENT,
) -> list[dict[str, Any]]:
    """The paper's qualitative claims against ours, for each MaxEnt variant in ``maxents``.

    Ours is "RT > MaxEnt" (or the reverse) when the paired 95% bootstrap interval of RT minus
    MaxEnt lies above (below) zero at every eps of the claim, else "no clear difference".
    ``agrees`` is the verdict against the ``judged`` variants: the paper's claim holds against
    each of them."""
    out = []
    for cl in PAPER_CLAIMS:
        eis = [
            i for i, e in enumerate(epsilons) if any(math.isclose(e, x) for x in cl["epsilons_m"])
        ]
        if cl["zone"] == "robustness" and not eis:
            continue
        row = {"zone": cl["zone"], "epsilons_m": [epsilons[i] for i in eis], "paper": cl["paper"]}
        for m in maxents:
            ds = [_diff(c, rt, m, i) for i in eis] if eis else [_diff(c, rt, m, None)]
            if all(d["ci95"][0] > 0 for d in ds):
                ours = "RT > MaxEnt"
            elif all(d["ci95"][1] < 0 for d in ds):
                ours = "MaxEnt > RT"
            else:
                ours = "no clear difference"
            row[f"ours_vs_{m}"] = ours
            row[f"rt_minus_{m}"] = [round(d["diff"], 4) for d in ds]
            row[f"rt_minus_{m}_ci95"] = [[round(v, 4) for v in d["ci95"]] for d in ds]
            row[f"agrees_vs_{m}"] = ours == cl["paper"]
        row["judged_against"] = list(judged)
        row["agrees"] = all(row[f"agrees_vs_{m}"] for m in judged)
        out.append(row)
    return out
