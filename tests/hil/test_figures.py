"""The HIL round figure (hil.run.figures) marks what went wrong and says what it plots: built from
small synthetic traces and trial records (an ok, an e-stopped, a faulted and a failed trial)
and read back through matplotlib's objects, no simulator."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from hil.bus import protocol as P  # noqa: E402
from hil.nodes.trial import Trial  # noqa: E402
from hil.run import figures as F  # noqa: E402

RATE = 50.0
N = 250  # cycles per trial: 5 s
CUBES = np.array([[0.6, 0.05, 0.03], [0.6, -0.12, 0.03], [0.42, 0.05, 0.03], [0.42, -0.12, 0.03]])


def _trace(goal: int, probs_scale: float = 0.29, **series) -> dict:
    s = np.linspace(0, 1, N)[:, None]
    start = np.array([0.3, 0.0, 0.4])
    x = start + s * (CUBES[goal] + [0, 0, 0.06] - start)
    probs = np.zeros((N, len(CUBES)))
    probs[:25] = 0.01 / len(CUBES)  # RTBelief's initial belief
    probs[25:, goal] = probs_scale * np.linspace(0.3, 1, N - 25)
    probs[25:, (goal + 1) % 4] = 0.05
    w = np.zeros((N, 4))
    w[10:] = [0.4, 0.3, 0.7, 0.6]
    return {"goal": goal, "x": x, "probs": probs, "weights": w, **series}


def _trial(i: int, goal: int, *, success=True, grasped=None, errors=0, end="ENABLED") -> Trial:
    return Trial(
        round=0, goal=goal, grasped=goal if success else grasped, success=success, time_s=4.5,
        inputs=40, path_m=0.5, straight_m=0.48, steps=N, robot_mode_end=end, robot_errors=errors,
    )  # fmt: skip


def _round():
    mode_e = np.full(N, P.ENABLED)
    mode_e[100:150] = P.ESTOPPED  # 2.0 .. 3.0 s
    mode_f = np.full(N, P.ENABLED)
    mode_f[200:] = P.REFLEX  # 4.0 s on
    status_f = np.zeros(N, dtype=int)
    status_f[60:70] = 2  # rtctl.Status.FAULT, 1.2 .. 1.4 s
    traces = [
        _trace(2),
        _trace(0, robot_mode=mode_e),
        _trace(1, robot_mode=mode_f, status=status_f),
        _trace(3),
    ]
    trials = [
        _trial(0, 2),
        _trial(1, 0, success=False, errors=P.ERR_ESTOP, end="ESTOP"),
        _trial(2, 1, errors=P.ERR_VELOCITY_DISCONTINUITY, end="REFLEX"),
        _trial(3, 3, success=False, grasped=0),
    ]
    return traces, trials


@pytest.fixture(scope="module")
def fig():
    traces, trials = _round()
    f = F.draw_round(traces, CUBES, RATE, "rt", trials=trials, faults="estop=2s")
    yield f
    plt.close(f)


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]


def _legend_titles(fig) -> list[str]:
    return [a.get_legend().get_title().get_text() for a in fig.axes if a.get_legend()]


def _grid(fig):
    """The 3 x n data axes (rows: path, weights, belief), without the legend column."""
    axes = [a for a in fig.axes if a.axison]
    n = len(axes) // 3
    return [axes[r * n : (r + 1) * n] for r in range(3)]


def test_protocol_constants_are_restated_faithfully():
    assert F.MODE_NAMES == P.MODE_NAMES
    assert (F.ENABLED, F.ESTOPPED, F.ERR_ESTOP) == (P.ENABLED, P.ESTOPPED, P.ERR_ESTOP)
    assert F.ROBOT_FAULT_MODES == (P.COMM_FAULT, P.FAULT, P.REFLEX)
    for bit, name in P.REFLEX_NAMES.items():
        assert F.ERROR_NAMES[bit] in name
    from rtctl.controller import Status

    assert F.CTL_FAULT == Status.FAULT


def test_titles_name_failures_and_estops(fig):
    path = _grid(fig)[0]
    titles = [a.get_title() for a in path]
    assert titles[0].endswith("ok")
    assert "FAILED: no grasp" in titles[1] and "robot errors: e-stop" in titles[1]
    assert "ended ESTOP" in titles[1]
    assert "velocity_discontinuity" in titles[2] and "ended REFLEX" in titles[2]
    assert "FAILED: grasped cube 0" in titles[3]
    sup = fig._suptitle.get_text()
    assert "2 of 4 trials succeeded" in sup
    assert "failed: trial 2, 4" in sup and "e-stopped: trial 2" in sup
    assert "faults estop=2s" in sup


def test_failed_trials_are_drawn_distinctly(fig):
    path = _grid(fig)[0]
    for j, failed in enumerate((False, True, False, True)):
        a = path[j]
        trail = [ln for ln in a.get_lines() if len(ln.get_xdata()) == N]
        assert len(trail) == 1
        style = (trail[0].get_color(), trail[0].get_linestyle())
        assert style == (("r", "--") if failed else ("k", "-"))
        assert (a.title.get_color() == "red") == failed
        edge = matplotlib.colors.to_rgba(a.spines["left"].get_edgecolor())
        assert (edge == matplotlib.colors.to_rgba("red")) == failed
    texts = _legend_texts(fig)
    assert "failed trial: path, end" in texts and "end: target grasped" in texts


def _spans(a, colour):
    rgb = matplotlib.colors.to_rgb(colour)
    return sorted(
        (round(p.get_x(), 6), round(p.get_x() + p.get_width(), 6))
        for p in a.patches
        if isinstance(p, Rectangle) and matplotlib.colors.to_rgb(p.get_facecolor()) == rgb
    )


def test_estop_and_fault_spans_are_shaded_with_legend_entries(fig):
    _, weights, belief = _grid(fig)
    for row in (weights, belief):
        assert _spans(row[1], "red") == [(2.0, 3.0)]  # the e-stop
        assert _spans(row[2], "darkorange") == [(4.0, 5.0)]  # the reflex, to the trial's end
        assert _spans(row[2], "magenta") == [(1.2, 1.4)]  # the controller's FAULT
        assert _spans(row[0], "red") == [] and _spans(row[3], "red") == []
    texts = _legend_texts(fig)
    for label in ("e-stop (robot mode ESTOP)", "robot fault (COMM_FAULT / FAULT / REFLEX)"):
        assert label in texts
    assert "controller FAULT (bad input, decelerating)" in texts
    assert {"e-stop onset", "robot fault onset", "controller FAULT onset"} <= set(texts)


def test_weights_are_explained(fig):
    texts = _legend_texts(fig)
    joined = "\n".join(texts)
    assert "w_g: goal-attraction weight" in joined
    assert "w_g′ = √(w_g·a_g)" in joined
    assert "w_tr: trajectory-following weight" in joined
    assert "w_tr′ = √(w_tr·a_tr)" in joined
    assert any(t.startswith("v = v_max·unit((1−w_g′)") for t in texts)
    assert _grid(fig)[1][0].get_ylabel() == "blend weight"


def test_unnormalised_scores_say_so(fig):
    belief = _grid(fig)[2]
    assert "unnormalised" in belief[0].get_ylabel() and "grid map" in belief[0].get_ylabel()
    assert any("unnormalised" in t for t in _legend_titles(fig))
    assert "sum over cubes" in _legend_texts(fig)
    assert belief[0].get_xlabel() == "t since trial start [s]"


def test_normalised_belief_says_so_and_draws_no_sum():
    traces, _ = _round()
    for tr in traces:  # a MaxEnt-like belief: sums to 1 once it starts (0.01 / G before)
        p = tr["probs"]
        p[25:] = p[25:] / p[25:].sum(1, keepdims=True)
    f = F.draw_round(traces, CUBES, RATE, "maxent")
    try:
        belief = _grid(f)[2]
        assert "normalised, sum 1" in belief[0].get_ylabel()
        assert "unnormalised" not in belief[0].get_ylabel()
        assert "sum over cubes" not in _legend_texts(f)
        assert any("normalised (sum 1)" in t for t in _legend_titles(f))
    finally:
        plt.close(f)


def test_belief_kind():
    assert F.belief_kind(np.zeros((5, 4))) == "none"
    assert F.belief_kind(np.full((5, 4), 0.25)) == "normalised"
    assert F.belief_kind(np.full((5, 4), 0.0025)) == "normalised"  # the initial 0.01 / G only
    assert F.belief_kind(np.full((5, 4), 0.07)) == "unnormalised"


def test_without_records_nothing_is_claimed():
    """Today's call (traces only, no modes): no outcome, no failure marks, no spans."""
    traces = [_trace(g) for g in range(4)]
    f = F.draw_round(traces, CUBES, RATE, "rt")
    try:
        texts = _legend_texts(f)
        assert not any("failed" in t or "e-stop" in t or "fault" in t.lower() for t in texts)
        assert "succeeded" not in f._suptitle.get_text()
        assert [a.get_title() for a in _grid(f)[0]] == [
            f"trial {j + 1}: cube {j}" for j in range(4)
        ]
    finally:
        plt.close(f)


def test_round_figure_writes_a_png(tmp_path):
    traces, trials = _round()
    before = plt.get_fignums()
    out = F.round_figure(traces, CUBES, RATE, "rt", tmp_path / "r.png", trials=trials)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plt.get_fignums() == before  # its figure closed


def test_report_lines_say_what_straight_is():
    from hil.run.report import STRAIGHT_NOTE, RunReport

    t = _trial(0, 2)
    r = RunReport(
        mode="rt", model=None, seed=0, rate_hz=250.0, interface="virtual", channel="c",
        trials=[t], summary={"time_s_mean": None}, robot={"accepted": 1, "rejected": 0},
        driver={}, driver_log_steps=0, cycles=0, faults=None, logged_frames=None, frames={},
        realtime=None, step_latency_us={"p50": None},
    )  # fmt: skip
    lines = r.lines()
    assert [ln.strip() for ln in lines[1:3]] == list(STRAIGHT_NOTE)
    assert "0.095 m above the target cube's centre" in lines[1]
    assert "7 cm" in lines[2] and "shorter" in lines[2]
    assert lines[3].endswith("(straight line 0.480 m)")
