"""The goal-belief replay study (studies.belief): the replay equals the controller's beliefs,
the scoring rules, and ``--quick`` end to end."""

import json

import numpy as np
import pytest

from rtctl import ControllerConfig
from rtctl.belief import RTBelief
from rtctl.belief_filter import BeliefFilterConfig, FilterBelief
from rtctl.config import PAPER_CUBES
from studies.belief.calibrate import batch, filter_probs
from studies.belief.evidence import drive, evidence
from studies.belief.metrics import tick_table
from studies.belief.recording import Trial
from studies.belief.study import fused


def scripted_trial(goal=1, ticks=50, switch=None):
    """A kinematic six-button reach (the buttons' direction at 0.1 m/s for 0.1 s a tick)."""
    cubes = np.array(PAPER_CUBES)
    x = np.array([0.3069, 0.0, 0.4853])
    path, inputs = [], []
    for t in range(ticks):
        g = cubes[switch if switch is not None and t >= ticks // 2 else goal]
        d = g + np.array([0, 0, 0.05]) - x
        b = np.where(np.abs(d) > 0.02, np.sign(d), 0).astype(float)
        if t < 3:
            b[:] = 0  # reaction time
        path.append(x.copy())
        inputs.append(b)
        n = np.linalg.norm(b)
        x = x + (0.01 * b / n if n else 0)
    return Trial(
        "paper", "six_button", 0, 0, 0, cubes, goal, switch,
        None if switch is None else ticks // 2, np.array(path), np.array(inputs), False, True,
    )  # fmt: skip


@pytest.fixture(scope="module")
def replay(rt_onnx):
    from rtctl import Predictor

    cfg = ControllerConfig(model=str(rt_onnx), goals=PAPER_CUBES)
    trial = scripted_trial(switch=3)
    return cfg, Predictor(str(rt_onnx)), trial, evidence(trial, Predictor(str(rt_onnx)), cfg)


def test_the_batched_filter_equals_the_filter_belief_driven_as_the_controller_drives_it(replay):
    cfg, predictor, trial, ev = replay
    fc = BeliefFilterConfig(alpha=0.4, beta=1.5, beta_xy=0.7, hazard=0.02, outlier=0.03, repeat=0.5)
    f = FilterBelief(fc, trial.cubes, RTBelief(predictor, trial.cubes, cfg))
    want = drive(f, trial, cfg)
    p = {k: getattr(fc, k) for k in ("alpha", "beta", "beta_xy", "hazard", "outlier", "repeat")}
    got = filter_probs(batch([ev, ev]), p, "grid")
    assert ev.effect.sum() >= 10 and ev.held.any()
    assert np.allclose(got[0], want, rtol=0, atol=1e-12)
    assert np.array_equal(got[0], got[1])


def test_the_replayed_fusion_equals_the_controllers_goal_fusion(replay):
    from dataclasses import replace

    cfg, predictor, trial, ev = replay
    rt = RTBelief(predictor, trial.cubes, replace(cfg, goal_fusion=0.7))
    want = drive(rt, trial, cfg)
    got = fused(ev, 0.7)
    ok = ev.effect.cumsum() > 0  # before the first map the controller holds 0.01/G
    assert np.allclose(got[ok], want[ok], atol=1e-12)


def test_scoring_rules():
    p = np.array([[0.25, 0.25, 0.25, 0.25], [0.6, 0.2, 0.1, 0.1], [0.1, 0.7, 0.1, 0.1]] * 2)
    truth = np.array([1, 1, 1, 1, 1, 1])
    tab = tick_table(p, truth)
    assert tab["early"].tolist() == [True, True, True, False, False, False]  # t < 0.4 T
    assert tab["correct"].tolist() == [False, False, True] * 2  # a tie is wrong
    assert tab["confident_wrong"].tolist() == [False, True, False] * 2
    assert tab["part"].tolist() == [0, 0, 1, 2, 3, 4]
    assert np.allclose(tab["log"], np.log(p[:, 1]))


@pytest.mark.slow  # records and replays the quick study's trials, ~25 s
def test_quick_study_runs_and_writes_its_files(tmp_path):
    from studies.belief.cli import main

    out = tmp_path / "out"
    assert (
        main(["--quick", "--out", str(out), "--cache", str(tmp_path / "c"), "--no-progress"]) == 0
    )
    r = json.loads((out / "study_belief.json").read_text())
    assert (out / "study_belief.md").is_file() and (out / "study_belief_reliability.png").is_file()
    assert r["quick"] and r["recordings"]["evaluation"]["measured"] >= 1
    for m in ("rt", "rt_fusion", "maxent", "filter", "filter_motion"):
        s = r["overall"][m]
        assert 0 <= s["confidently_wrong_early"] <= 1 and len(s["log_score_parts"]) == 5
    assert set(r["targets"]) == {
        "confidently_wrong_early", "accuracy_early_over_maxent", "log_score_over_maxent_per_fifth"
    }  # fmt: skip
    seeds = r["recordings"]
    ev = {s for j in seeds["evaluation"]["jobs"] for s in j["seeds"]}
    assert not ev & {s for j in seeds["tuning"]["jobs"] for s in j["seeds"]}
