"""A figure like the paper's Fig. 7 for one HIL round, one column per trial: the grasp-point
path seen from above, the four blend weights and the goal belief over time.

What the figure marks, from what it is given:

* with the trial records (``trials``: :class:`hil.nodes.trial.Trial` or their dicts, one per trace),
  each column's title says how the trial ended (``ok``, or ``FAILED``: no grasp before the time
  limit / the wrong cube) and which robot error flags it raised (``robot_errors``: e-stop,
  watchdog, reflexes, rejected frames) or the robot mode it ended in when not ``ENABLED``; a
  failed trial's path is drawn red and dashed, its axes framed red, its end marked with a red
  cross (a grasp with a green dot), and the figure title counts the failures and e-stops;
* with per-cycle traces of the robot's mode (``trace["robot_mode"]``, :mod:`hil.bus.protocol`
  modes) and the controller's status (``trace["status"]``, :class:`rtctl.Status` values), the
  time panels shade the e-stop (robot mode ``ESTOP``), robot faults (``COMM_FAULT``, ``FAULT``,
  ``REFLEX``) and controller ``FAULT`` spans, and the path marks where each began.

Every mark has a legend entry (to the right of each row). The belief panel says whether it
shows normalised probabilities (sum 1 over the cubes) or, as the RT grid map gives them,
unnormalised scores (then a grey line draws their sum): it plots what the controller's law
used, ``StepOutput.goal_probs`` (``w_g = max(1.3 max_g p_g, 0.1)`` reads the raw values).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rtctl.obstacles import Box

# hil.bus.protocol's modes and RobotStatus error bits, restated so that drawing needs no bus code
# (tests/hil/test_figures.py checks them against hil.bus.protocol)
ENABLED, ESTOPPED = 1, 3
MODE_NAMES = ("DISABLED", "ENABLED", "COMM_FAULT", "ESTOP", "FAULT", "REFLEX")
ROBOT_FAULT_MODES = (2, 4, 5)  # COMM_FAULT, FAULT, REFLEX
ERR_ESTOP = 1 << 6
ERROR_NAMES = {
    1 << 0: "limit",
    1 << 1: "checksum",
    1 << 2: "counter",
    1 << 3: "length",
    1 << 4: "unknown_id",
    1 << 5: "watchdog",
    ERR_ESTOP: "e-stop",
    1 << 7: "velocity_discontinuity",
    1 << 8: "acceleration_discontinuity",
    1 << 9: "position_limits",
}
CTL_FAULT = 2  # rtctl.Status.FAULT
INITIAL_SUM = 0.01  # rtctl.belief.RTBelief's belief before its first prediction: 0.01 / G each
_BELIEF_TITLE = {
    "unnormalised": "goal scores: unnormalised (sum ≠ 1)",
    "normalised": "goal belief: normalised (sum 1)",
    "none": "no goal belief",
}

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:cyan", "tab:olive")
#: (label, colour, line style) of the four weights, in AssistWeights' order; the law (defaults,
#: rtctl/assist.py): v = v_max unit((1 - w_g')(v_u + w_tr' v_tr) + w_g' v_g)
WEIGHTS = (
    ("w_g: goal-attraction weight, from γ·max_g p_g", "tab:purple", "-"),
    ("w_g′ = √(w_g·a_g): goal weight applied, a_g = max(cos∠(v_u, v_g), 0)", "tab:purple", "--"),
    ("w_tr: trajectory-following weight, from N_pred/(N_past+N_pred)", "tab:brown", "-"),
    ("w_tr′ = √(w_tr·a_tr): trajectory weight applied, a_tr likewise", "tab:brown", "--"),
)
#: what the law's velocities are, under the weights' legend
LAW = (
    "v = v_max·unit((1−w_g′)(v_u + w_tr′·v_tr) + w_g′·v_g)",
    "v_u: the operator's command; v_g: toward the goals, belief-weighted;",
    "v_tr: toward the predicted trajectory; all 0 while no button is held",
)
SPANS = (  # (key, label, colour)
    ("estop", "e-stop (robot mode ESTOP)", "red"),
    ("robot_fault", "robot fault (COMM_FAULT / FAULT / REFLEX)", "darkorange"),
    ("ctl_fault", "controller FAULT (bad input, decelerating)", "magenta"),
)


def _record(t: Any) -> dict:
    return asdict(t) if is_dataclass(t) else dict(t)


def error_names(flags: int) -> list[str]:
    """The names of the robot error bits set in ``flags`` (a trial's ``robot_errors``)."""
    return [name for bit, name in ERROR_NAMES.items() if flags & bit]


def outcome(trial: dict) -> tuple[bool, str]:
    """``(failed, text)`` of one trial record: ``ok``, or ``FAILED`` and why, plus the robot
    error flags it raised and the mode it ended in when that is not ``ENABLED``."""
    if trial.get("success"):
        text, failed = "ok", False
    elif trial.get("grasped") is None:
        text, failed = "FAILED: no grasp", True
    else:
        text, failed = f"FAILED: grasped cube {trial['grasped']}", True
    errs = error_names(int(trial.get("robot_errors") or 0))
    if errs:
        text += "; robot errors: " + ", ".join(errs)
    end = trial.get("robot_mode_end")
    if end is not None and end != "ENABLED":
        text += f"; ended {end}"
    contacts = trial.get("contacts")
    if contacts and contacts.get("cycles"):
        text += f"; COLLISION at {contacts['first_s']:.2f} s"
    return failed, text


def _spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index runs where ``mask`` is true."""
    m = np.concatenate(([False], np.asarray(mask, bool), [False]))
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[::2].tolist(), d[1::2].tolist(), strict=True))


def trace_spans(trace: dict) -> dict[str, list[tuple[int, int]]]:
    """The e-stop, robot-fault and controller-fault cycle runs of one trace (empty without its
    ``robot_mode`` / ``status`` series)."""
    out: dict[str, list[tuple[int, int]]] = {k: [] for k, _, _ in SPANS}
    mode = trace.get("robot_mode")
    if mode is not None and len(mode):
        mode = np.asarray(mode)
        out["estop"] = _spans(mode == ESTOPPED)
        out["robot_fault"] = _spans(np.isin(mode, ROBOT_FAULT_MODES))
    status = trace.get("status")
    if status is not None and len(status):
        out["ctl_fault"] = _spans(np.asarray(status) == CTL_FAULT)
    return out


def belief_kind(probs: np.ndarray, tol: float = 1e-6) -> str:
    """``"normalised"`` when every step with a belief sums to 1 over the cubes (RT's initial
    ``0.01 / G`` each, before its first prediction, aside), ``"unnormalised"`` when some does
    not (the RT grid map's raw scores), ``"none"`` when there is none (teleop)."""
    p = np.asarray(probs, dtype=float)
    if p.ndim != 2 or p.size == 0:
        return "none"
    s = p.sum(axis=1)
    s = s[np.isfinite(s) & (s > 0)]
    if s.size == 0:
        return "none"
    s = s[np.abs(s - INITIAL_SUM) > tol]
    return "normalised" if np.all(np.abs(s - 1) < tol) else "unnormalised"


def round_figure(
    traces: list[dict],
    cubes: np.ndarray,
    rate_hz: float,
    mode: str,
    out,
    trials: list | None = None,
    faults: str | None = None,
    obstacles: Sequence[Box] = (),
) -> Path:
    """Draw one round (:func:`draw_round`) and save a PNG to ``out``; returns the path."""
    import matplotlib.pyplot as plt

    fig = draw_round(traces, cubes, rate_hz, mode, trials, faults, obstacles)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out


def draw_round(
    traces: list[dict],
    cubes: np.ndarray,
    rate_hz: float,
    mode: str,
    trials: list | None = None,
    faults: str | None = None,
    obstacles: Sequence[Box] = (),
):
    """The round's figure (module docstring), a matplotlib ``Figure`` (Agg), not closed.

    Args:
        traces: per trial, ``goal``, per cycle ``x (n, 3)`` [m], ``weights (n, 4)``, ``probs
            (n, G)``; optionally ``robot_mode (n,)`` and ``status (n,)``.
        cubes: ``(G, 3)`` [m]. rate_hz: the control rate. mode: the controller mode.
        trials: the trial records of the traces, in the same order (optional; extra records
            past the traces are ignored).
        faults: the run's ``--faults`` spec, named in the title (optional).
        obstacles: the scene's boxes, drawn in the top view with their height (optional).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(traces), 1)
    recs: list[dict | None] = [None] * len(traces)
    if trials is not None:
        for j, t in enumerate(list(trials)[: len(traces)]):
            recs[j] = _record(t)
    fig, axes = plt.subplots(
        3,
        n + 1,
        figsize=(3.6 * n + 4.2, 8.8),
        squeeze=False,
        gridspec_kw={"width_ratios": [1.0] * n + [1.15]},
    )
    ax, legend_ax = axes[:, :n], axes[:, n]
    for a in legend_ax:
        a.axis("off")
    cubes = np.asarray(cubes, dtype=float)
    used: set[str] = set()  # the marks drawn, for the legends
    kinds = {belief_kind(tr["probs"]) for tr in traces}
    kind = (
        "unnormalised"
        if "unnormalised" in kinds
        else "normalised"
        if "normalised" in kinds
        else "none"
    )
    failures, estops = [], []
    for j, tr in enumerate(traces):
        x = np.asarray(tr["x"], dtype=float).reshape(-1, 3)
        t = np.arange(len(x)) / rate_hz
        rec = recs[j]
        failed, text = outcome(rec) if rec is not None else (False, "")
        spans = trace_spans(tr)
        e_stopped = bool(spans["estop"]) or (
            rec is not None and bool(int(rec.get("robot_errors") or 0) & ERR_ESTOP)
        )
        if failed:
            failures.append(j + 1)
        if e_stopped:
            estops.append(j + 1)
        _draw_obstacles(ax[0, j], obstacles, used)
        _draw_path(ax[0, j], tr, x, cubes, rec, spans, used, j)
        _draw_weights(ax[1, j], tr, t, mode, j)
        # the goal belief
        p = np.asarray(tr["probs"], dtype=float)
        a = ax[2, j]
        for i in range(p.shape[1] if p.ndim == 2 else 0):
            a.plot(
                t[: len(p)],
                p[:, i],
                color=COLOURS[i % len(COLOURS)],
                lw=2 if i == tr["goal"] else 1,
                label=f"cube {i}",
            )
        if kind == "unnormalised" and p.ndim == 2 and len(p):
            a.plot(t[: len(p)], p.sum(axis=1), ":", color="grey", lw=1, label="sum over cubes")
        a.set_xlabel("t since trial start [s]")
        if j == 0:
            a.set_ylabel(
                {
                    "unnormalised": "goal score, unnormalised\n(RT grid map: sum over cubes ≠ 1)"
                    if mode == "rt"
                    else "goal score, unnormalised\n(sum over cubes ≠ 1)",
                    "normalised": "goal belief p_g\n(normalised, sum 1)",
                    "none": f"goal belief (none in mode {mode})",
                }[kind]
            )
        for a in (ax[1, j], ax[2, j]):
            for key, _, colour in SPANS:
                for k0, k1 in spans[key]:
                    a.axvspan(k0 / rate_hz, k1 / rate_hz, color=colour, alpha=0.25, lw=0)
                    used.add(key)
    for j in range(len(traces), n):  # no trace at all: say so
        for a in ax[:, j]:
            a.text(0.5, 0.5, "no trial recorded", ha="center", va="center", transform=a.transAxes)
    _legends(ax, legend_ax, used, kind, traces)
    title = f"hil.run, mode {mode}: path (top), blend weights, goal belief"
    if faults:
        title += f"; faults {faults}"
    if trials is not None:
        title += f"\n{len(traces) - len(failures)} of {len(traces)} trials succeeded"
        if failures:
            title += "; failed: trial " + ", ".join(map(str, failures))
    if estops:
        title += "; e-stopped: trial " + ", ".join(map(str, estops))
    fig.suptitle(title, color="red" if failures or estops else "black")
    fig.tight_layout()
    return fig


def _legends(ax, legend_ax, used: set[str], kind: str, traces: list[dict]) -> None:
    """The legends right of each row of :func:`draw_round` (``used``: the marks drawn)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    span_handles = [
        Patch(color=colour, alpha=0.25, label=label) for key, label, colour in SPANS if key in used
    ]
    h0 = [
        Line2D([], [], color="k", lw=1.2, label="grasp-point path"),
        Line2D([], [], color="k", marker="^", ls="", label="start"),
        Line2D([], [], color="grey", marker="s", ls="", ms=8, label="target cube (large)"),
        Line2D([], [], color="grey", ls=":", label="7 cm grasp-trigger radius"),
    ]
    if "ok" in used:
        h0.append(Line2D([], [], color="g", marker="o", ls="", label="end: target grasped"))
    if "failed" in used:
        h0.append(Line2D([], [], color="r", ls="--", marker="X", label="failed trial: path, end"))
    if "obstacle" in used:
        h0.append(Patch(color="#8c7355", alpha=0.45, label="obstacle (its height)"))
    h0 += [
        Line2D(
            [], [], color=colour, marker="x", ls="", mew=2, label=f"{label.split(' (')[0]} onset"
        )
        for key, label, colour in SPANS
        if key in used
    ]
    legend_ax[0].legend(handles=h0, fontsize=7, loc="center left", title="path")
    h1, _ = ax[1, 0].get_legend_handles_labels()
    h1 += [Line2D([], [], ls="", label=line) for line in LAW]
    legend_ax[1].legend(
        handles=h1 + span_handles,
        fontsize=7,
        loc="center left",
        title="blend weights (rtctl/assist.py)",
    )
    n_cubes = max(
        (np.shape(tr["probs"])[1] for tr in traces if np.ndim(tr["probs"]) == 2), default=0
    )
    h2 = [
        Line2D([], [], color=COLOURS[i % len(COLOURS)], label=f"cube {i}") for i in range(n_cubes)
    ]
    if kind == "unnormalised":
        h2.append(Line2D([], [], color="grey", ls=":", label="sum over cubes"))
    legend_ax[2].legend(
        handles=h2 + span_handles,
        fontsize=7,
        loc="center left",
        title=_BELIEF_TITLE[kind] + ("\n(bold: the trial's target)" if h2 else ""),
    )


def _draw_obstacles(a, boxes: Sequence[Box], used: set[str]) -> None:
    """The obstacles' footprints in a top view (x up, y to the left), each with its height."""
    import matplotlib.pyplot as plt

    for b in boxes:
        lo, hi = b.lo, b.hi
        a.add_patch(
            plt.Rectangle(
                (lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], color="#8c7355", alpha=0.45, lw=0
            )
        )
        a.text(b.centre[1], b.centre[0], f"{100 * b.top:.0f} cm", ha="center", va="center",
               fontsize=6)  # fmt: skip
        used.add("obstacle")


def _draw_path(a, tr: dict, x: np.ndarray, cubes: np.ndarray, rec, spans, used, j: int) -> None:
    """The top view of trial ``j``'s grasp-point path ``x (n, 3) [m]`` among the cubes."""
    import matplotlib.pyplot as plt

    failed, text = outcome(rec) if rec is not None else (False, "")
    for i, c in enumerate(cubes):
        colour = COLOURS[i % len(COLOURS)]
        a.add_patch(plt.Circle((c[1], c[0]), 0.07, fill=False, ls=":", color=colour))
        a.plot(c[1], c[0], "s", color=colour, ms=8 if i == tr["goal"] else 4)
    if len(x):
        a.plot(x[:, 1], x[:, 0], "r--" if failed else "k-", lw=1.2)
        a.plot(x[0, 1], x[0, 0], "k^", ms=5)
        if rec is not None:
            a.plot(x[-1, 1], x[-1, 0], "rX" if failed else "go", ms=8 if failed else 5)
            used.add("failed" if failed else "ok")
        for key, _, colour in SPANS:
            for k0, _ in spans[key]:
                if k0 < len(x):
                    a.plot(x[k0, 1], x[k0, 0], "x", color=colour, ms=9, mew=2)
                    used.add(key)
    a.set_aspect("equal", adjustable="datalim")
    a.invert_xaxis()
    title = f"trial {j + 1}: cube {tr['goal']}"
    if text:
        title += "\n" + text
    a.set_title(title, fontsize=8, color="red" if failed else "black")
    if failed:
        for s in a.spines.values():
            s.set_edgecolor("red")
            s.set_linewidth(1.5)
    a.set_xlabel("y [m]")
    if j == 0:
        a.set_ylabel("x [m] (top view)")


def _draw_weights(a, tr: dict, t: np.ndarray, mode: str, j: int) -> None:
    """Trial ``j``'s four blend weights against time ``t (n,) [s]``."""
    w = np.asarray(tr["weights"], dtype=float).reshape(-1, 4)
    for k, (label, colour, ls) in enumerate(WEIGHTS):
        a.plot(t[: len(w)], w[:, k], ls, color=colour, label=label)
    a.set_ylim(0, 1.3)
    if mode != "rt":
        a.text(
            0.5,
            0.5,
            f"mode {mode}: no RT blend\n(weights are 0)",
            ha="center",
            va="center",
            transform=a.transAxes,
            fontsize=8,
            color="grey",
        )
    if j == 0:
        a.set_ylabel("blend weight")
