"""rtctl evaluate on operator data: the split chosen (held-out styles and family by default),
the constant-input windows exactly those whose recorded input is constant over the horizon,
per-style metrics and the ratio to constant velocity beside the existing keys."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from export import checkpoint  # noqa: E402
from export.evaluate import PROTOCOLS, evaluate, evaluation_set, protocol_windows  # noqa: E402
from export.model import RobotTrajectron  # noqa: E402
from export.windows import chunk_windows, constant_input  # noqa: E402
from rtctl import data, splits, vocab  # noqa: E402
from rtctl.cli import main  # noqa: E402
from rtctl.errors import DataError  # noqa: E402
from tests.export.opdata_sets import axis_moves, operator_trials, reaches  # noqa: E402


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("opeval")
    out = {"ops": d / "ops.npz", "mmc": d / "mmc.npz", "rt": d / "rt.pt"}
    data.write_npz(out["ops"], axis_moves(operator_trials(), ticks=100))
    data.write_npz(out["mmc"], reaches(12))
    torch.manual_seed(0)
    checkpoint.save(out["rt"], RobotTrajectron().eval(), "rt", {"record": {"seed": 0}})
    return out


def _held(pattern: dict[int, list[tuple[int, int]]], ticks: int = 60) -> data.TrajectorySet:
    """Trajectories whose input is 1 on x except the given ``(first, last)`` tick ranges
    (inclusive), where it is 0."""
    ts = reaches(len(pattern), ticks)
    user = np.zeros((len(ts) * ticks, 3), np.float32)
    user[:, 0] = 1.0
    for i, ranges in pattern.items():
        for a, b in ranges:
            user[i * ticks + a : i * ticks + b + 1, 0] = 0.0
    return data.TrajectorySet(ts.ee, ts.offsets, ts.target, 20, {"user": user})


def test_constant_input_is_the_horizon_ticks_exactly():
    """60 ticks at 20 Hz: one t = 8 window, present frame 7 = tick 14, future frames 8..19 =
    ticks 16..38; its motion is driven by the inputs of ticks 14..37."""
    ts = _held({0: [], 1: [(37, 37)], 2: [(38, 59)], 3: [(0, 13)], 4: [(14, 14)], 5: [(20, 21)]})
    w = chunk_windows(ts, present=8)
    assert w.frame.tolist() == [7] * 6
    assert constant_input(ts, w).tolist() == [True, False, True, True, False, False]
    # t = 3: present frame 2 (tick 4), inputs of ticks 4..27
    ts = _held({0: [(0, 3)], 1: [(4, 4)], 2: [(27, 27)], 3: [(28, 59)]})
    assert constant_input(ts, chunk_windows(ts, present=3)).tolist() == [True, False, False, True]


def test_constant_input_matches_a_brute_force_on_operator_windows(files):
    ts = data.load(files["ops"])
    for proto in PROTOCOLS:
        w = protocol_windows(ts, proto)
        want = []
        for i, f in zip(w.traj, w.frame, strict=True):
            u = ts.extras["user"][ts.offsets[i] : ts.offsets[i + 1]][2 * f : 2 * f + 24]
            want.append(len(np.unique(u, axis=0)) == 1)
        got = constant_input(ts, w)
        assert got.tolist() == want and 0 < got.sum() < len(w)


def test_evaluate_operator_data_reports_constant_input_and_styles(files):
    ts = data.load(files["ops"])
    held = splits.split(ts)["test_heldout"]
    res = evaluate([files["rt"]], files["ops"])
    assert res["subset"].startswith("heldout split") and res["trajectories"] == len(held)
    sub = ts.subset(held)
    for proto, e in res["protocols"].items():
        w = protocol_windows(sub, proto)
        const = constant_input(sub, w)
        assert {"windows", "baselines", "models"} <= e.keys() and e["windows"] == len(w)
        c = e["constant_input"]
        assert c["windows"] == int(const.sum())
        m, cv = c["models"][str(files["rt"])]["most_likely"], c["baselines"]["constant_velocity"]
        assert c["ratio_to_constant_velocity"][str(files["rt"])]["ade"] == round(
            m["ade_mm"] / cv["ade_mm"], 3
        )
        styles = {vocab.OPERATOR_STYLES[s] for s in sub.extras["style"]}
        assert set(e["by_style"]) == styles
        assert sum(s["windows"] for s in e["by_style"].values()) == len(w)
        assert sum(s["constant_input"]["windows"] for s in e["by_style"].values()) == c["windows"]
    assert evaluation_set(files["ops"], "val")[0].extras["style"].tolist() == [1, 0, 1, 0]
    assert len(evaluation_set(files["ops"], "test")[0]) == 12


def test_evaluate_cli_split_and_mmc_unchanged(files, capsys):
    assert (
        main(
            [
                "evaluate",
                str(files["rt"]),
                "--data",
                str(files["ops"]),
                "--split",
                "test_seen",
                "--quiet",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "test_seen split" in out and "constant input" in out
    assert main(["evaluate", str(files["rt"]), "--data", str(files["mmc"]), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "(all trajectories, 12 trajectories)" in out and "constant input" not in out
    res = evaluate([files["rt"]], files["mmc"], split="test")
    assert res["trajectories"] == 1 and "constant_input" not in res["protocols"]["t8"]
    with pytest.raises(DataError, match="has no 'heldout' split"):
        evaluation_set(files["mmc"], "heldout")


@pytest.mark.slow  # ~4 s: an evaluation of three sets
def test_several_data_are_evaluated_together_not_the_last_one_alone(files, tmp_path, capsys):
    """A second --data used to replace the first, silently: now every set is evaluated,
    each split by its own fixed split, joined; sets of other rates are refused."""
    one = evaluate([files["rt"]], files["ops"], split="all")
    two = evaluate([files["rt"]], [files["ops"], files["ops"]], split="all")
    assert two["trajectories"] == 2 * one["trajectories"]
    assert two["protocols"]["t8"]["windows"] == 2 * one["protocols"]["t8"]["windows"]
    argv = ["evaluate", str(files["rt"]), "--data", str(files["ops"]), "--data", str(files["mmc"])]
    assert main([*argv, "--split", "all", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"{files['ops']} + {files['mmc']}" in out
    n_ops, n_mmc = len(data.load(files["ops"])), len(data.load(files["mmc"]))
    assert f"{n_ops + n_mmc} trajectories" in out
    slow = data.load(files["mmc"])
    other = tmp_path / "mmc10.npz"
    data.write_npz(other, data.TrajectorySet(slow.ee, slow.offsets, slow.target, 10, {}))
    with pytest.raises(DataError, match="different rates"):
        evaluate([files["rt"]], [files["mmc"], other], split="all")


def test_the_markdown_says_what_each_protocol_is_and_gives_a_verdict_against_physics(files):
    from export.evaluate_report import markdown

    res = evaluate([files["rt"]], files["ops"], split="all")
    text = markdown(res)
    assert "Windows: every non-overlapping 2 s chunk" in text and "a motion's start" in text
    t8 = res["protocols"]["t8"]
    ratio = (
        t8["models"][str(files["rt"])]["most_likely"]["ade_mm"]
        / (t8["baselines"]["constant_velocity"]["ade_mm"])
    )
    verdict = "better than physics here" if ratio < 1 else "**worse than physics here**"
    assert f"most likely: {ratio:.3g}x constant velocity's ADE, {verdict}" in text
    assert "per style: " in text  # operator data: a verdict per style too


def test_the_anchor_sweeps_hindsight_bounds_lie_below_both_paths(files):
    """``benchmarks.anchor_tradeoff``'s per-window bounds: the better of the two paths is at
    most either of them, and the best gain of the grid (which holds 0 and 1) at most that."""
    from benchmarks.anchor_tradeoff import sweep

    r = sweep("rt-operators", str(files["ops"]), "all")
    model = next(row for row in r["curves"]["all_known"] if row["gain"] == 1.0)
    gate, best = r["hindsight_bounds"]["gate"], r["hindsight_bounds"]["best_gain"]
    for key in ("all", "constant_input"):
        assert best[key] <= gate[key] <= min(1.0, model[key]) + 1e-12
    assert gate["all"] < 1.0  # the model is better than constant velocity on some window


def test_the_switch_probe_fits_and_scores_a_switch_between_the_two_paths(files):
    """``benchmarks.switch_probe``: each fit lowers its loss (the log loss below the constant
    guess's, the blend's ADE below g = 0.5's), the same inputs give the same record, and a hard
    switch (one of the two paths per window) is never better than the hindsight choice."""
    from benchmarks.switch_probe import probe

    r = probe("rt-operators", str(files["ops"]), "all", "all")
    assert probe("rt-operators", str(files["ops"]), "all", "all") == r
    b = r["bounds"]
    assert set(r["switches"]) == {"history", "gate", "goals_and_encoding"}
    for s in r["switches"].values():
        assert s["fit_log_loss"]["end"] < s["fit_log_loss"]["start"] == pytest.approx(np.log(2))
        assert s["fit_ade_m"]["end"] < s["fit_ade_m"]["start"]
        for key in ("all", "constant_input"):
            assert b["hindsight_gate"][key] <= s["ratios_to_cv"]["hard_switch"][key] + 1e-12
            assert b["hindsight_gate"][key] <= min(1.0, b["model"][key]) + 1e-12
            assert np.isfinite(s["ratios_to_cv"]["soft_blend"][key])
            assert np.isfinite(s["ratios_to_cv"]["ade_blend"][key])
        assert 0.0 <= s["accuracy"] <= 1.0
