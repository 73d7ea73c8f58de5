"""The report's reading: a few sentences on what differs from the paper and why, every figure
and verdict in them read from the result."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studies.intent.settings import ALL_MAXENT, ESTIMATORS, READ_NAMES


def _span(v: list[float]) -> str:
    """``"0.65"`` or ``"0.64-0.66"``: the range of accuracies ``v`` at two decimals."""
    lo, hi = f"{min(v):.2f}", f"{max(v):.2f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _verdict(d: dict) -> str:
    """ "ahead" / "behind" / "level with" from a paired difference's 95% interval."""
    return "ahead of" if d["ci95"][0] > 0 else "behind" if d["ci95"][1] < 0 else "level with"


def _mm(eps) -> str:
    return ", ".join(f"{1000 * e:g}" for e in eps) + " mm"


def _claim_sentence(cl: dict) -> str:
    """One claim row: the paper's verdict, ours against the judged variants, held or not."""
    judged = cl["judged_against"]
    where = (
        "after the switch" if cl["zone"] == "adaptability" else f"at eps = {_mm(cl['epsilons_m'])}"
    )
    verdicts = [cl[f"ours_vs_{m}"] for m in judged]
    ours = verdicts[0] if len(set(verdicts)) == 1 else " / ".join(verdicts)
    diffs = "; ".join(", ".join(f"{d:+.2f}" for d in cl[f"rt_minus_{m}"]) for m in judged)
    return (
        f"{where} the paper has {cl['paper']}, we find {ours} (RT − MaxEnt {diffs} for "
        + " / ".join("state-updating" if "frozen" not in m else "as released" for m in judged)
        + f"): {'holds' if cl['agrees'] else 'does not hold'}"
    )


@dataclass(frozen=True)
class _Figures:
    """What the reading's sentences quote, read once from the result.

    Attributes:
        rob, ada: per estimator, Acc per eps and Ada.
        tie, tie_after: per estimator, the share of ties before (eps = 0) and after the switch.
        sd: per estimator, the sd over noise draws at the largest eps.
        e1: the largest eps [mm].
        judged, others: the MaxEnt variants the claims are judged against, and the other pair.
        me, me_ada: the better judged MaxEnt in robustness (mean over eps) and in adaptability.
        st: the recordings' statistics (``recording_stats``).
    """

    rob: dict[str, list[float]]
    ada: dict[str, float]
    tie: dict[str, float]
    tie_after: dict[str, float]
    sd: dict[str, float]
    e1: float
    judged: list[str]
    others: list[str]
    me: str
    me_ada: str
    st: dict[str, float]


def _figures(result: dict) -> _Figures:
    est = result["estimators"]
    rob = {n: [x["mean"] for x in est[n]["robustness"]] for n in ESTIMATORS}
    ada = {n: est[n]["adaptability"]["mean"] for n in ESTIMATORS}
    judged = result["maxent_input"]["estimators"]
    return _Figures(
        rob=rob,
        ada=ada,
        tie={n: est[n]["tie_share_before_switch_eps0"] for n in ESTIMATORS},
        tie_after={n: est[n]["tie_share_after_switch"] for n in ESTIMATORS},
        sd={n: est[n]["robustness"][-1]["sd_noise"] for n in ESTIMATORS},
        e1=1000 * result["epsilons_m"][-1],
        judged=judged,
        others=[m for m in ALL_MAXENT if m not in judged],
        me=max(judged, key=lambda m: np.mean(rob[m])),
        me_ada=max(judged, key=lambda m: ada[m]),
        st=result["recording_stats"],
    )


def reading(result: dict) -> str:
    """A few sentences on what differs from the paper and why, phrased from the measured
    numbers (every figure and every verdict below is read from ``result``)."""
    f = _figures(result)
    if result["maxent_input"]["judged_against"] == "positions":
        s = _noise_positions(f)
    else:
        s = [_noise_buttons(f)]
    s += _claims(f, result)
    s.append(_fusion(f, result))
    return " ".join(s)


def _noise_positions(f: _Figures) -> list[str]:
    """How the noise reaches the position-fed (spec) MaxEnt, against RT."""
    rob, me, sd, e1, st, others = f.rob, f.me, f.sd, f.e1, f.st, f.others
    d_me, d_rt = rob[me][-1] - rob[me][0], rob["rt"][-1] - rob["rt"][0]
    btn = max(others, key=lambda m: np.mean(rob[m]))
    s = [
        f"Fed the spec's input (u_t from the same noisy positions), the better MaxEnt "
        f"({READ_NAMES[me]}) scores {rob[me][0]:.2f} without noise and {rob[me][-1]:.2f} at "
        f"eps = {e1:g} mm ({d_me:+.2f}; sd over the noise draws {sd[me]:.3f}, against "
        f"{max(sd[m] for m in others):.3f} fed the buttons, whose input the noise leaves "
        f"alone: {_span([v for m in others for v in rob[m]])} over all eps), plain RT "
        f"{rob['rt'][0]:.2f} and {rob['rt'][-1]:.2f} ({d_rt:+.2f}). Without noise it "
        f"differs from the button-fed one ({rob[me][0]:.2f} against {rob[btn][0]:.2f}): it "
        "takes the direction the robot moved, not the button pressed, and also updates while "
        f"the robot coasts ({100 * (st['share_moving'] - st['share_button_held']):.0f}% of "
        "the pre-switch ticks)."
    ]
    if d_me > d_rt:
        cost = f"{-d_me:.2f}" if d_me < 0 else "nothing on average"
        s.append(
            f"So the noise reaches MaxEnt now, but costs it {cost} against RT's "
            f"{-d_rt:.2f}, although at {e1:g} mm the noise per axis exceeds the "
            f"operator's median step of {st['step_mm_median']:.1f} mm per tick: MaxEnt sums "
            "evidence over every tick since the start, so per-tick direction errors average "
            "out (and the noise of successive displacements x_(t+1) − x_t partly cancels, "
            "each noisy position entering one with + and the next with −), whereas RT reads "
            "its estimate from the shape of only the last 10 positions."
        )
    else:
        s.append(
            f"MaxEnt loses at least as much as RT: at {e1:g} mm the noise per axis exceeds "
            f"the operator's median step of {st['step_mm_median']:.1f} mm per tick, so "
            "u_t's direction is mostly noise."
        )
    return s


def _noise_buttons(f: _Figures) -> str:
    """The button-fed MaxEnt (judged with ``--maxent-input buttons``) against RT."""
    rob, me = f.rob, f.me
    return (
        f"Judged against the button-fed MaxEnt (not the spec's protocol), the better one "
        f"({READ_NAMES[me]}) scores {_span(rob[me])} over all eps: noise reaches it only "
        "through the positions it scores its commands at; plain RT goes from "
        f"{rob['rt'][0]:.2f} to {rob['rt'][-1]:.2f} at {f.e1:g} mm. The position-fed (spec) "
        f"MaxEnt spans {_span([v for m in f.others for v in rob[m]])}."
    )


def _claims(f: _Figures, result: dict) -> list[str]:
    """The paper's claims, held or not, and why the ones that fail do (RT's ties)."""
    mi = result["maxent_input"]
    tie, tie_after, ada = f.tie, f.tie_after, f.ada
    rows = result["claims"]
    held = sum(cl["agrees"] for cl in rows)
    s = [
        f"Of the paper's {len(rows)} qualitative claims {held} "
        + ("holds" if held == 1 else "hold")
        + f" (judged against both variants fed '{mi['judged_against']}'): "
        + "; ".join(_claim_sentence(cl) for cl in rows)
        + "."
    ]
    low = next(
        (cl for cl in rows if cl["zone"] == "robustness" and cl["paper"] == "RT > MaxEnt"), None
    )
    if low is not None and not low["agrees"]:
        gap = max(abs(d) for m in f.judged for d in low[f"rt_minus_{m}"])
        s.append(
            f"At low noise RT loses {100 * tie['rt']:.0f}% of the noise-free pre-switch ticks "
            "to ties alone (counted wrong: its most-likely trajectory does not cross the table "
            "plane, crosses it far from every cube, or RT has no history yet; the six-button "
            "operator moves along one or two axes at a time), "
            + ("more than" if tie["rt"] > gap else "against")
            + f" its largest gap to MaxEnt there ({gap:.2f}), while MaxEnt ties on "
            f"{100 * tie[f.me]:.0f}% and accumulates evidence from every tick."
        )
    ada_row = next((cl for cl in rows if cl["zone"] == "adaptability"), None)
    if ada_row is not None and not ada_row["agrees"]:
        s.append(
            f"After the switch RT ({ada['rt']:.2f}) is not clearly ahead of MaxEnt "
            f"({ada[f.me_ada]:.2f}): RT ties on {100 * tie_after['rt']:.0f}% of the post-switch "
            f"ticks (MaxEnt {100 * tie_after[f.me_ada]:.0f}%)."
        )
    return s


def _fusion(f: _Figures, result: dict) -> str:
    """What fusing RT's per-tick maps gives, against the beyond-the-paper goal."""
    rob, ada = f.rob, f.ada
    goal = result["beyond_paper_goal"]
    behind = [r["epsilon_m"] for r in goal["rt_fused"]["robustness"] if r["ci95"][1] < 0]
    return (
        f"Fusing RT's per-tick maps over time (λ = {result['remedy']['lambda']:g}; it holds its "
        f"argmax through RT's ties: {100 * f.tie['rt_fused']:.0f}% / "
        f"{100 * f.tie_after['rt_fused']:.0f}% ties before / after the switch) gives "
        f"{rob['rt_fused'][0]:.2f} without noise, {rob['rt_fused'][-1]:.2f} at {f.e1:g} mm and "
        f"{ada['rt_fused']:.2f} after the switch "
        f"({_verdict(goal['rt_fused']['adaptability'])} MaxEnt there), and "
        + (
            "reaches the judged MaxEnt at every eps."
            if goal["rt_fused"]["met"]
            else "still stays below the judged MaxEnt at some eps"
            + (
                f" (95% interval below 0 at {_mm(behind)})."
                if behind
                else " (its 95% interval never below 0)."
            )
        )
    )
