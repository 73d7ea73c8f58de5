"""The shared-autonomy study (Table II): statistics on hand-made data, the --quick run's files."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from rtctl.models import shipped_path
from studies import stats
from studies.jobs import run_jobs
from studies.shared_autonomy import analysis, cli, run, settings

ROOT = Path(__file__).resolve().parents[2]
MODEL = shipped_path("rt-traj100k")
TEX = ROOT.parent / "shared" / "paper" / "robot-trajectron.tex"


@pytest.mark.parametrize(
    ("d", "p"),
    [
        # only the two all-same sign patterns reach |sum| = 15: 2 / 2^5
        ([1, 2, 3, 4, 5], 2 / 32),
        # |8 - 2 S| >= 8 for the negated subsets with S in {0, -1, 8, 9}: 4 / 2^4
        ([2, 3, -1, 4], 4 / 16),
        # the observed sum is 0, every pattern reaches it
        ([1, -1], 1.0),
        ([0.5] * 10, 2 / 1024),
    ],
)
def test_sign_flip_test_gives_the_exact_p_value(d, p):
    assert stats.sign_flip_test(np.array(d, float)) == pytest.approx(p, abs=1e-12)
    assert stats.sign_flip_test(-np.array(d, float)) == pytest.approx(p, abs=1e-12)


def test_sign_flip_test_above_the_exact_size_is_a_seeded_monte_carlo():
    d = np.arange(1.0, 19.0)  # n = 18: exact p = 2 / 2^18, the Monte Carlo sees ~0 or 1 hits
    p = stats.sign_flip_test(d)
    assert p == stats.sign_flip_test(d) and 0 < p < 1e-3


def test_paired_t_by_hand():
    r = stats.paired_t(np.array([1.0, 2.0, 3.0]))  # mean 2, sd 1, t = 2 sqrt(3)
    assert r["t"] == pytest.approx(2 * math.sqrt(3)) and r["df"] == 2
    if r["p"] is not None:  # scipy present: 2 * (1 - T_2(3.4641)) = 0.07418
        assert r["p"] == pytest.approx(0.07418, abs=1e-4)
    assert stats.paired_t(np.array([1.0, 1.0]))["t"] is None  # sd 0: no statistic


def test_press_events_count_rising_edges_of_each_button():
    b = [[0, 0, 0], [1, 0, -1], [1, 0, -1], [1, 1, -1], [-1, 0, 0], [0, 0, 0], [0, 0, -1]]
    # +x at 1, -z at 1, +y at 3, -x at 4, -z again at 6
    assert run.press_events(b) == 5
    assert run.press_events([]) == 0


def _summary(values):
    return {
        m: {k: {"mean": v[i], "sd": 0.0} for i, k in enumerate(settings.METRICS)}
        for m, v in values.items()
    }


def test_goal_is_met_per_metric():
    s = _summary(
        {
            "teleop": (10.0, 40.0, 2.5),
            "maxent-frozen": (8.0, 31.0, 2.1),
            "maxent": (7.5, 29.0, 1.9),
            "rt": (7.0, 30.0, 1.8),  # -30 %, -25 % but above maxent, -28 %
        }
    )
    g = analysis.evaluate_goal(s, "rt")
    assert g["time_s"]["met"] and g["path_m"]["met"]
    assert not g["inputs"]["met"] and not g["inputs"]["below_maxent"]
    assert g["inputs"]["below_maxent-frozen"] and not g["all_met"]
    assert g["time_s"]["reduction_pct"] == pytest.approx(30.0)
    s["rt"]["path_m"]["mean"] = 2.1  # -16 %: below both MaxEnt? no, and not 20 % either
    assert not analysis.evaluate_goal(s, "rt")["path_m"]["met"]


def test_paper_numbers_are_table_ii_of_the_tex():
    if not TEX.is_file():
        pytest.skip("the paper's source is not beside the checkout")
    tex = TEX.read_text()
    table = tex[: tex.index(r"\label{tab:real}")].rsplit(r"\begin{tabular}", 1)[1]
    rows = {"Teleop": "teleop", "MaxEnt": "maxent", "Robot Trajectron": "rt"}
    seen = set()
    for line in table.splitlines():
        for name, key in rows.items():
            if line.strip().startswith(name):
                pairs = re.findall(r"(\d+\.\d+)\$\\pm\$(\d+\.\d+)", line)
                nums = [float(v) for pair in pairs for v in pair]
                assert nums == [v for k in settings.METRICS for v in settings.PAPER[key][k]], name
                seen.add(key)
    assert seen == set(settings.PAPER)


def test_seeds_overlapping_the_calibration_operators_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="overlap"):
        cli.main(["--seed", "995", "--out", str(tmp_path)])


def _quick_study(out: Path) -> None:
    assert cli.main(["--quick", "--out", str(out), "--model", str(MODEL)]) == 0


@pytest.fixture(scope="module")
def quick(made_once):
    """The --quick study's files, made once a run (the serial test below shares them)."""
    if not MODEL.is_file():
        pytest.skip("needs the shipped model")
    pytest.importorskip("pybullet")
    out = made_once("study-shared-autonomy-quick", _quick_study)
    return out, json.loads((out / "study_shared_autonomy.json").read_text())


def _finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


@pytest.mark.slow  # the --quick study: 10 HIL runs, ~4 min
def test_quick_run_writes_json_markdown_and_png_for_every_method(quick):
    out, r = quick
    assert r["methods"] == list(settings.METHODS) and len(r["operators"]) == 2
    for m in settings.METHODS:
        for k in (*settings.METRICS, "success_rate", "path_over_straight", "presses"):
            assert _finite(r["summary"][m][k]["mean"]) and _finite(r["summary"][m][k]["sd"])
        assert r["summary"][m]["time_s"]["mean"] > 1 and r["summary"][m]["inputs"]["mean"] > 10
    for op in r["operators"]:
        assert sorted(op["method_order"]) == sorted(settings.METHODS)
        for m in settings.METHODS:
            run = op["runs"][m]
            assert len(run["trials"]) == 4 and len(run["path_per_round_m"]) == 1
            assert run["path_per_round_m"][0] == pytest.approx(
                sum(t["path_m"] for t in run["trials"])
            )
    for base in ("teleop", "maxent-frozen", "maxent"):
        for k in settings.METRICS:
            assert 0 < r["tests"]["rt"][base][k]["p_sign_flip"] <= 1
    cal = r["calibration"]
    assert _finite(cal["before"]["pooled"]) and _finite(cal["after"]["pooled"])
    assert set(cal["seeds"]).isdisjoint(r["config"]["operator_seeds"])
    assert r["paper"]["rows"]["teleop"]["time_s"] == [9.36, 0.71]
    assert len(r["model"]["sha256"]) == 64 and "--quick" in r["provenance"]["command"]
    md = (out / "study_shared_autonomy.md").read_text()
    for word in (*settings.METHODS, "9.36 ± 0.71", "sign flip", "calibration", "met"):
        assert word in md
    assert (out / "study_shared_autonomy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_worker_count_does_not_change_a_run(quick):
    _, r = quick
    jobs = [
        {
            "seed": op["seed"],
            "method": "teleop",
            "rounds": 1,
            "model": str(MODEL),
            "calibrated": True,
            "rt_gamma": None,
        }
        for op in r["operators"]
    ]
    got = json.loads(json.dumps(run_jobs(run.run_one, jobs, 2, "test", "method")))
    assert got == [op["runs"]["teleop"] for op in r["operators"]]


def test_parser_help_names_the_command_and_the_options():
    text = cli.build_parser().format_help()
    assert text.startswith("usage: rtctl study shared-autonomy")
    for opt in ("--operators", "--rounds", "--seed", "--model", "--out", "--quick", "--workers"):
        assert opt in text


def test_rt_assist_overrides_are_parsed_and_validated():
    import argparse

    assert cli._assist_overrides("gamma=1.6,tff_point=1") == {"gamma": 1.6, "tff_point": 1}
    with pytest.raises(argparse.ArgumentTypeError, match="FIELD=VALUE"):
        cli._assist_overrides("gama=1")
    with pytest.raises(argparse.ArgumentTypeError, match="tff_point"):
        cli._assist_overrides("tff_point=0")


def test_the_frozen_baseline_is_frozen_and_keeps_its_constants():
    """Issue 14, defect 1: ``MaxEntConfig(True)`` set the first field ``L`` to 1, not
    ``frozen_state``: the "maxent-frozen" row ran a state-updating MaxEnt with L = 1."""
    from rtctl.intent import MaxEntConfig

    frozen = run.run_kwargs("maxent-frozen", "unused.onnx")["controller"]["maxent"]
    assert frozen.frozen_state is True and frozen.L == MaxEntConfig().L
    assert run.run_kwargs("maxent", "unused.onnx")["controller"]["maxent"] == MaxEntConfig()
    with pytest.raises(TypeError):
        MaxEntConfig(True)  # type: ignore[misc]  # keyword-only: the trap is closed


def test_failed_trials_do_not_count_in_time_inputs_and_path():
    """Issue 14, defect 4: a wrong grasp is often short, so it flattered strong-pull settings.
    Success comes first; time, inputs and path are over successful trials; the penalised time
    counts a failure as the time-out."""

    def trial(success, time_s, inputs, path_m):
        return {"round": 0, "goal": 0, "grasped": 0 if success else 1, "success": success,
                "time_s": time_s, "inputs": inputs, "path_m": path_m, "straight_m": 0.5,
                "buttons": [[1, 0, 0]]}  # fmt: skip

    res = {
        "trials": [trial(True, 6.0, 60, 0.6), trial(True, 4.0, 40, 0.4), trial(False, 1.0, 5, 0.1)]
    }
    m = run.summarise_run(res, rounds=1, max_trial_s=40.0)["means"]
    assert list(m)[0] == "success_rate" and m["success_rate"] == pytest.approx(2 / 3)
    assert m["time_s"] == 5.0 and m["inputs"] == 50.0
    assert m["path_m"] == pytest.approx(0.5 * 3)  # the mean successful trial x 3 trials a round
    assert m["path_over_straight"] == pytest.approx(1.0)
    assert m["time_penalised_s"] == pytest.approx((6 + 4 + 40) / 3)
    none = run.summarise_run({"trials": [trial(False, 1.0, 5, 0.1)]}, rounds=1)["means"]
    assert math.isnan(none["time_s"]) and none["time_penalised_s"] == 40.0
