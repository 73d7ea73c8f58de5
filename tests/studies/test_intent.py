"""`rtctl study intent`: the scoring rule, the remedy, the replay and a --quick run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rtctl.config import PAPER_CUBES
from studies.intent import cli, estimators, evaluation, recording, settings


# -- scoring -----------------------------------------------------------------------------------
def test_correct_counts_only_a_strict_argmax_on_the_intended_goal():
    probs = np.array(
        [
            [0.25, 0.25, 0.25, 0.25],  # uniform prior: tie -> wrong
            [0.1, 0.6, 0.2, 0.1],  # right
            [0.5, 0.5, 0.0, 0.0],  # tie on the intended goal -> wrong
            [0.4, 0.3, 0.2, 0.1],  # another goal wins -> wrong
            [0.0, 0.0, 0.0, 0.0],  # no mass anywhere (RT's grid map, nothing crosses) -> wrong
            [np.nan, 0.1, 0.1, 0.1],  # not finite -> wrong
            [0.3, 0.3 * (1 - 1e-12), 0.1, 0.1],  # equal within the tolerance -> wrong
            [0.3, 0.29, 0.1, 0.1],  # right
            [0.01 / 3, 0.01 / 3, 0.01 / 3, 0.0],  # RT's initial 0.01/G (G = 3 here) -> wrong
        ]
    )
    truth = np.array([0, 1, 0, 1, 0, 1, 0, 0, 2])
    got = estimators.correct(probs, truth)
    assert got.tolist() == [False, True, False, False, False, False, False, True, False]
    tied = [True, False, True, False, True, False, True, False, True]
    assert estimators.ties(probs).tolist() == tied


def test_fuse_holds_through_ties_and_adapts_to_a_change():
    G = 3
    a = np.array([0.6, 0.1, 0.1])
    b = np.array([0.1, 0.1, 0.6])
    none = np.zeros(G)  # a tie: no information
    s = np.vstack([none, a, a, a, none, none, a, b, b, b, b, b, b, b, b])
    f = estimators.fuse(s, 0.8)
    assert np.allclose(f.sum(1), 1.0)
    assert estimators.ties(f[:1]).all()  # uniform before any information
    assert (f[1:6].argmax(1) == 0).all()  # the ties at 4, 5 keep goal 0
    assert f[7].argmax() == 0  # one tick of b does not flip a belief built over 4 ticks
    assert (f[-4:].argmax(1) == 2).all()  # but forgetting lets the new goal win
    # lam = 0 is the per-tick estimate (argmax-wise), lam close to 1 adapts later
    assert (
        estimators.fuse(s, 0.0)[1:].argmax(1) == np.where(s[1:].sum(1) > 0, s[1:].argmax(1), 0)
    ).all()
    first = lambda p: int(np.flatnonzero(p.argmax(1) == 2)[0])  # noqa: E731
    assert first(estimators.fuse(s, 0.95)) > first(f)


# -- recordings --------------------------------------------------------------------------------
def _trial(goal, switch_goal, grasped, switch_tick, n):
    path = [[0.3 + 0.01 * k, 0.0, 0.48 - 0.003 * k] for k in range(n)]
    return {
        "round": 0,
        "goal": goal,
        "switch_goal": switch_goal,
        "grasped": grasped,
        "switch_tick": switch_tick,
        "path": path,
        "buttons": [[1, 0, -1]] * n,
    }


def test_recordings_rebuild_the_cubes_on_the_table_and_drop_unusable_trials():
    res = {
        "seed": 7,
        "trials": [
            _trial(2, 0, 0, 6, 20),  # kept: cubes 0-3, A = cube 2, B = cube 0
            _trial(1, 3, 1, 8, 20),  # dropped: grasped 1, not B; cube 1 leaves the table
            _trial(3, 2, 2, 2, 20),  # dropped: 2 ticks before the switch
            _trial(3, None, 3, None, 20),  # dropped: no switch
        ],
    }
    recs, dropped = recording.recordings_from_run(res, min_ticks=5)
    assert dropped == {"no_switch": 1, "missed_goal_b": 1, "short_zone": 1}
    assert len(recs) == 1
    r = recs[0]
    assert (r.seed, r.trial, r.cubes, r.goal_a, r.goal_b) == (7, 0, (0, 1, 2, 3), 2, 0)
    assert r.truth()[:6].tolist() == [2] * 6 and r.truth()[6:].tolist() == [0] * 14
    res["trials"][1] = _trial(1, 3, 3, 8, 20)  # now grasps B = cube 3: kept, cubes 1-3
    res["trials"][2] = _trial(1, 2, 2, 9, 20)  # cubes 1, 2 are left after 0 and 3 went
    res["trials"][3] = _trial(1, None, 1, None, 20)  # the last cube: no alternative
    recs, _ = recording.recordings_from_run(res, min_ticks=5)
    assert [(x.cubes, x.goal_a, x.goal_b) for x in recs] == [
        ((0, 1, 2, 3), 2, 0),
        ((1, 2, 3), 0, 2),
        ((1, 2), 0, 1),
    ]
    back = recording.Recording.from_json(json.loads(json.dumps(recs[1].to_json())))
    assert back.cubes == recs[1].cubes and np.array_equal(back.path, recs[1].path)


# -- estimators --------------------------------------------------------------------------------
@pytest.mark.slow  # ~5-10 s: a batch of RT predictions
def test_rt_scores_are_the_controllers_calls_per_tick(rt_onnx):
    from rtctl import ControllerConfig, Predictor
    from rtctl.config import PAPER_CUBES
    from rtctl.goals import goals_from_prediction

    cfg = ControllerConfig(mode="rt", model=rt_onnx, goals=PAPER_CUBES)
    p = Predictor(rt_onnx)
    goals = np.array(PAPER_CUBES)
    t = np.arange(14)[:, None] * 0.1
    path = np.array([0.307, 0.0, 0.485]) + t * np.array([0.06, 0.02, -0.08])
    got = estimators.rt_scores(p, path, goals, cfg)
    assert np.allclose(got[:2], 0.01 / 4)  # fewer than 3 positions: the initial belief
    for k in range(2, len(path)):
        hist = path[max(0, k - 9) : k + 1]
        want = goals_from_prediction(p.decode(p.encode(hist), cfg.goal_modes)[0], goals, cfg.goal)
        assert np.allclose(got[k], want.probs, rtol=1e-4, atol=1e-9)
    # a jump clears the history: the belief is held until 3 positions are back
    jumped = path.copy()
    jumped[8:] += [0.0, 0.3, 0.0]
    hist = estimators.histories(jumped, cfg.history_reset_jump)
    assert np.array_equal(hist[7], jumped[:8]) and np.array_equal(hist[8], jumped[8:9])
    assert np.array_equal(hist[13], jumped[8:14])
    held = estimators.rt_scores(p, jumped, goals, cfg)
    assert np.array_equal(held[8], held[7]) and np.array_equal(held[9], held[7])


def test_maxent_updates_only_while_a_button_is_held():
    from rtctl.config import PAPER_CUBES
    from rtctl.intent import MaxEntConfig

    goals = np.array(PAPER_CUBES)
    path = np.array([0.307, 0.0, 0.485]) + np.arange(6)[:, None] * np.array([0.01, 0.0, 0.0])
    buttons = np.array([[1, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0]])
    p = estimators.maxent_probs(path, buttons, goals, MaxEntConfig(), 0.1)
    assert np.array_equal(p[2], p[1]) and np.array_equal(p[3], p[1])
    assert not np.array_equal(p[4], p[3])
    assert p[-1].argmax() in (0, 1)  # +x points at the far cubes
    frozen = estimators.maxent_probs(
        path + 0.0, buttons, goals, MaxEntConfig(frozen_state=True), 0.1
    )
    assert not np.allclose(frozen[-1], p[-1])


def test_position_fed_maxent_input_is_a_tenth_of_the_unit_displacement():
    from rtctl.config import PAPER_CUBES
    from rtctl.intent import MaxEntConfig, MaxEntPredictor

    goals = np.array(PAPER_CUBES)
    path = np.array(
        [
            [0.30, 0.00, 0.48],  # tick 0: x_1 - x_0 = +x, 10 mm
            [0.31, 0.00, 0.48],  # tick 1: standing, no displacement: no update
            [0.31, 0.00, 0.48],  # tick 2: -y -2z
            [0.31, -0.01, 0.46],  # tick 3: +3x -4z, |x_4 - x_3| = 50 mm
            [0.34, -0.01, 0.42],  # tick 4: +x
            [0.35, -0.01, 0.42],  # tick 5, the last: no successor, no update
        ]
    )
    v, active = estimators.position_velocities(path, 0.1)
    want = np.array(
        [
            [0.1, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, -0.1, -0.2] / np.sqrt(5),
            [0.06, 0.0, -0.08],
            [0.1, 0.0, 0.0],
            [0.0, 0.0, 0.0],
        ]
    )
    assert np.allclose(v, want, rtol=0, atol=1e-12)
    assert active.tolist() == [True, False, True, True, True, False]
    for frozen in (False, True):
        mcfg = MaxEntConfig(frozen_state=frozen)
        got = estimators.maxent_probs(path, None, goals, mcfg, 0.1, source="positions")
        assert np.array_equal(got[1], got[0]) and np.array_equal(got[5], got[4])
        # by hand: the predictor applies the x1.3 command gain once, u = 1.3 * 0.1 unit(dx)
        m = MaxEntPredictor(goals, mcfg)
        log_p = np.full(len(goals), -np.log(len(goals)))
        for t in (0, 2, 3, 4):
            x = path[0] if frozen else path[t]
            d = np.linalg.norm(goals - x, axis=1)
            d1 = np.linalg.norm(goals - (x + 0.1 * 1.3 * want[t]), axis=1)
            log_p = log_p + m.value(d) - m.cost(d) - m.value(d1)
            log_p -= np.logaddexp.reduce(log_p)
            assert np.allclose(got[t], np.exp(log_p), rtol=1e-12)
    # the button-fed variant ignores the positions' displacements
    buttons = np.array([[0, 0, 0], [1, 0, 0]] * 3)
    b = estimators.maxent_probs(path, buttons, goals, MaxEntConfig(), 0.1, source="buttons")
    assert estimators.ties(b[:1]).all() and not np.allclose(b[1], b[0])
    with pytest.raises(ValueError):
        estimators.maxent_probs(path, None, goals, MaxEntConfig(), 0.1, source="buttons")


def _synthetic_recording() -> recording.Recording:
    """Heads from above the table for cube 0 (A) for 20 ticks, then for cube 1 (B)."""
    from rtctl.config import PAPER_CUBES

    goals = np.array(PAPER_CUBES)
    x, path = np.array([0.31, 0.0, 0.48]), []
    for t in range(32):
        path.append(x.copy())
        g = goals[0] if t < 20 else goals[1]
        x = x + 0.0095 * (g + [0, 0, 0.07] - x) / np.linalg.norm(g + [0, 0, 0.07] - x)
    path = np.round(np.array(path), 6)
    buttons = np.sign(np.round(np.diff(path, axis=0, append=path[-1:]) * 1e3)).astype(np.int64)
    return recording.Recording(7, 0, 0, (0, 1, 2, 3), 0, 1, 20, path, buttons)


def test_noise_now_reaches_the_position_fed_maxent(rt_onnx):
    from rtctl import ControllerConfig, Predictor

    rec = _synthetic_recording()
    cfg = ControllerConfig(mode="rt", model=rt_onnx, goals=PAPER_CUBES)
    pred = Predictor(rt_onnx)
    eps = (0.0, 1e-9, 0.03)
    c = evaluation.evaluate([rec], pred, cfg, eps, 4, 3, [0.6], "", False)
    for name in ("maxent", "maxent_frozen"):
        r = c.robust[name][:, :, 0]  # (E, J)
        # a vanishing eps replays the noise-free numbers: the noisy replay's last scored tick
        # gets its successor x_s (noisy too), as the noise-free replay of the whole path does
        assert np.array_equal(r[1], r[0])
        assert r[2].mean() < r[0].mean()  # the noise reaches it through u_t
    # the frozen button-fed variant sees the noise only through its start position
    assert np.ptp(c.robust["maxent_frozen_buttons"][:, :, 0]) <= 1
    again = evaluation.evaluate([rec], pred, cfg, eps, 4, 3, [0.6], "", False)
    for name in settings.ESTIMATORS[2:]:
        assert np.array_equal(again.robust[name], c.robust[name])
        assert np.array_equal(again.adapt[name], c.adapt[name])


def test_parser_help_names_the_command_and_the_options():
    text = cli.build_parser().format_help()
    assert text.startswith("usage: rtctl study intent")
    for opt in ("--trajectories", "--noise-seeds", "--seed", "--model", "--out", "--quick"):
        assert opt in text
    assert "--maxent-input" in text
    args = cli.build_parser().parse_args([])
    assert args.maxent_input == settings.DEFAULT_MAXENT_INPUT == "positions"
    assert settings.MAXENT_INPUTS["positions"] == ("maxent", "maxent_frozen")


# -- the --quick run ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick(tmp_path_factory, rt_onnx):
    pytest.importorskip("pybullet")
    pytest.importorskip("can")
    pytest.importorskip("matplotlib")
    out = tmp_path_factory.mktemp("intent")
    argv = ["--quick", "--out", str(out), "--model", str(rt_onnx), "--no-progress"]
    assert cli.main(argv) == 0
    return out, json.loads((out / "study_intent.json").read_text()), rt_onnx


@pytest.mark.slow  # the --quick study: ~1.5-2 min of HIL recording
def test_quick_run_writes_every_estimator_and_eps(quick):
    out, res, _ = quick
    assert (out / "study_intent.md").read_text().startswith("# Change-of-intent study")
    assert (out / "study_intent.png").stat().st_size > 10_000
    assert res["epsilons_m"] == list(settings.QUICK_EPSILONS)
    assert res["n_trajectories"] == 3 and res["n_noise_seeds"] == 2
    assert set(res["estimators"]) == set(settings.ESTIMATORS)
    for r in res["estimators"].values():
        assert [x["epsilon_m"] for x in r["robustness"]] == list(settings.QUICK_EPSILONS)
        for x in [*r["robustness"], r["adaptability"]]:
            assert 0.0 <= x["ci95_traj"][0] <= x["mean"] <= x["ci95_traj"][1] <= 1.0
        assert r["robustness"][0]["sd_noise"] == 0.0  # eps = 0: no noise to vary
    assert not set(res["seeds"]["recording"]) & set(res["seeds"]["tuning_recording"])
    assert str(res["remedy"]["lambda"]) in {f"{x:g}" for x in settings.LAMBDAS} | {
        str(x) for x in settings.LAMBDAS
    }
    assert len(res["model"]["sha256"]) == 64
    assert res["provenance"]["command"].startswith("rtctl study intent --quick")
    assert "tie" in res["protocol"]["tie_rule"] and res["ticks"]["robustness"] > 0
    assert {c["zone"] for c in res["claims"]} == {"robustness", "adaptability"}
    assert res["maxent_input"]["judged_against"] == "positions"
    for cl in res["claims"]:
        assert cl["judged_against"] == ["maxent", "maxent_frozen"]
        assert cl["agrees"] == (cl["agrees_vs_maxent"] and cl["agrees_vs_maxent_frozen"])
        assert {f"ours_vs_{m}" for m in settings.ALL_MAXENT} <= set(cl)
    assert res["beyond_paper_goal"]["rt"]["against"] == ["maxent", "maxent_frozen"]
    assert res["beyond_paper_goal"]["vs_buttons_fed"]["rt"]["against"] == [
        "maxent_buttons",
        "maxent_frozen_buttons",
    ]


@pytest.mark.slow
def test_quick_run_replays_to_the_same_numbers(quick):
    from rtctl import ControllerConfig, Predictor

    out, res, model = quick
    recs = recording.load_recordings(out / "study_intent_trajectories.json")
    assert [r.seed for r in recs][:1] == res["seeds"]["recording"][:1] and len(recs) == 3
    lam = res["remedy"]["lambda"]
    cfg = ControllerConfig(mode="rt", model=model, goals=PAPER_CUBES)
    eps = res["epsilons_m"]
    c = evaluation.evaluate(
        recs, Predictor(model), cfg, eps, 2, res["seeds"]["noise"], [lam], "", False
    )
    c.alias("rt_fused", f"rt_fused@{lam:g}")
    for name in settings.ESTIMATORS:
        assert evaluation.summarise(c, name, eps) == res["estimators"][name]


def test_rt_scores_equal_the_controllers_belief_where_it_predicts(rt_onnx):
    """The study replays the controller's own belief (rtctl.belief.RTBelief on the shared
    HistoryBuffer), not a copy: on the ticks where the controller starts a prediction, the
    belief it ends with equals the study's score of that tick."""
    from rtctl import ControllerConfig, Predictor
    from rtctl.belief import RTBelief
    from rtctl.history import HistoryBuffer

    cfg = ControllerConfig(mode="rt", model=rt_onnx, goals=PAPER_CUBES)
    p = Predictor(rt_onnx)
    goals = np.array(PAPER_CUBES)
    t = np.arange(16)[:, None] * 0.1
    path = np.array([0.307, 0.0, 0.485]) + t * np.array([0.05, -0.03, -0.07])
    path[9:] += [0.0, 0.25, 0.0]  # a jump: the history starts over
    scores = estimators.rt_scores(p, path, goals, cfg)
    belief, hist = RTBelief(p, goals, cfg), HistoryBuffer(cfg.history_reset_jump)
    belief.reset(path[0], goals)
    checked = 0
    v = np.array([0.1, 0.0, 0.0])
    for k, x in enumerate(path):
        hist.push(x)
        before = belief.probs.copy()
        belief.step(x, v, True, True, True, hist)
        for _ in range(cfg.decode_parts + 1):  # the rest of the pipeline, before the next tick
            belief.step(x, v, True, False, False, hist)
        if hist.ready and (hist.samples - 1) % cfg.predict_every == 0:
            np.testing.assert_allclose(belief.probs, scores[k], rtol=1e-4, atol=1e-9)
            checked += 1
        else:
            assert np.array_equal(belief.probs, before)
    assert checked >= 5
