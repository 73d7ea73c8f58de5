"""The shared-autonomy benchmark: scenes (and what a scene file may not say), the captured
share and tests on hand-made runs, the resumable job loop, and one small end-to-end run."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hil.world import scenes
from rtctl.errors import ConfigError
from rtctl.obstacles import check_boxes
from studies.shared_autonomy import bench, bench_analysis, bench_report, cli


def test_the_built_in_scenes_are_what_their_names_say():
    b = scenes.builtin()
    assert set(b) == {
        "paper", "wide", "cluttered", "same_line", "random", "obstacles", "obstacles_drawn"
    }  # fmt: skip
    assert [n for n, s in b.items() if s.obstacles] == ["obstacles"]  # drawn: per operator
    assert [n for n, s in b.items() if s.has_obstacles] == ["obstacles", "obstacles_drawn"]
    clut = np.array(b["cluttered"].cubes)
    assert 6 <= len(clut) <= 8
    d = np.linalg.norm(clut[:, None, :2] - clut[None, :, :2], axis=-1)
    close = {tuple(sorted(p)) for p in zip(*np.nonzero((d < 0.10) & (d > 0)), strict=True)}
    assert len(close) >= 2
    # same_line: two pairs, each on one ray from the home grasp point
    sl = np.array(b["same_line"].cubes)[:, :2] - np.array(scenes.HOME_XY)
    for a, c in ((0, 1), (2, 3)):
        cross = sl[a, 0] * sl[c, 1] - sl[a, 1] * sl[c, 0]
        assert abs(cross) < 1e-3 and sl[a] @ sl[c] > 0
    # random: a different valid table per operator seed, the same for every method of it
    r0, r1 = b["random"].cubes_for(0), b["random"].cubes_for(1)
    assert r0 == b["random"].cubes_for(0) and r0 != r1
    for t in (r0, r1):
        assert scenes.check_scene("random", t) == t


def _write(tmp_path, doc) -> str:
    p = tmp_path / "scenes.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(p)


@pytest.mark.parametrize(
    "doc, expected",
    [
        ({"scenes": [{"name": "far", "cubes": [[0.5, 0, 0.03], [0.95, 0, 0.03]]}]},
         "scene 'far' cube 1 (0.95, 0.0, 0.03): outside the workspace"),
        ({"scenes": [{"name": "fly", "cubes": [[0.5, 0, 0.03], [0.4, 0.2, 0.2]]}]},
         "scene 'fly' cube 1 (0.4, 0.2, 0.2): not on the table"),
        ({"scenes": [{"name": "pile", "cubes": [[0.5, 0, 0.03], [0.53, 0.02, 0.03]]}]},
         "scene 'pile' cube 1 (0.53, 0.02, 0.03): overlaps cube 0"),
        ({"scenes": [{"name": "one", "cubes": [[0.5, 0, 0.03]]}]},
         "scene 'one': 1 cubes; expected 2"),
        ({"scenes": [{"name": "xy", "cubes": [[0.5, 0], [0.4, 0.2, 0.03]]}]},
         "scene 'xy' cube 0: [0.5, 0]; expected [x, y, z]"),
        ({"scenes": [{"cubes": [[0.5, 0, 0.03], [0.4, 0.2, 0.03]]}]},
         "scenes[0] needs a non-empty"),
        ({"tables": []}, 'expected {"scenes"'),
        ("{not json", "not a readable JSON scene file"),
    ],
)  # fmt: skip
def test_a_bad_scene_file_is_one_line_naming_the_scene_the_cube_and_the_problem(
    tmp_path, doc, expected
):
    path = _write(tmp_path, doc)
    with pytest.raises(ConfigError) as e:
        scenes.load_scenes(path)
    msg = str(e.value)
    assert expected in msg and msg.startswith(path) and "\n" not in msg


def test_the_command_refuses_a_bad_scene_file_with_one_line(tmp_path, capsys):
    path = _write(tmp_path, {"scenes": [{"name": "far", "cubes": [[0.5, 0, 0.03], [2, 0, 0.03]]}]})
    assert cli.main(["--scenes", path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "scene 'far' cube 1" in err and "outside the workspace" in err
    assert not (tmp_path / "o").exists()


#: A cube inside the workspace box (x <= 0.85, |y| <= 0.5) but 0.97 m from the base.
BEYOND_REACH = [0.84, 0.485, 0.03]


def test_a_cube_beyond_the_arms_reach_is_one_line_naming_file_scene_cube_and_limit(tmp_path):
    doc = {"scenes": [{"name": "ok", "cubes": [[0.5, 0, 0.03], [0.4, 0.2, 0.03]]}]}
    doc["scenes"].append({"name": "far", "cubes": [[0.5, 0, 0.03], BEYOND_REACH]})
    path = _write(tmp_path, doc)
    with pytest.raises(ConfigError) as e:
        scenes.load_scenes(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: scenes[1]: scene 'far' cube 1 (0.84, 0.485, 0.03): ") and (
        "0.970 m from the base; expected at most 0.855 m (the arm's reach" in msg
    ), msg
    assert "\n" not in msg


def test_the_command_refuses_a_scene_beyond_reach_before_any_run(tmp_path, capsys):
    path = _write(tmp_path, {"scenes": [{"name": "far", "cubes": [[0.5, 0, 0.03], BEYOND_REACH]}]})
    assert cli.main(["--scenes", path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "scene 'far' cube 1" in err and "the arm's reach" in err
    assert not (tmp_path / "o").exists()


def test_every_built_in_and_drawn_table_is_within_reach():
    tables = [(s.cubes, s.obstacles) for s in scenes.builtin().values() if not s.drawn]
    tables += [(scenes.random_cubes(seed), ()) for seed in range(50)]
    for family in scenes.FAMILIES:
        rng = np.random.default_rng([3, len(family)])
        for _ in range(50):
            cubes, boxes = scenes.family_scene(family, rng)
            assert bool(boxes) == (family in scenes.OBSTACLE_FAMILIES)
            for b in boxes:  # the hand clears every board where it goes down to a cube
                gap = np.abs(cubes[:, :2] - b.centre[:2]) - b.half[:2]
                assert np.all(np.any(gap >= scenes.GRASP_CLEARANCE_XY, axis=1))
            tables.append((cubes.tolist(), boxes))
    tables += [scenes.drawn_scene("obstacles", seed) for seed in range(50)]
    for t, boxes in tables:
        # raises beyond reach, or against a box (checked, as every consumer checks them)
        scenes.check_scene("t", t, check_boxes(boxes, "box"))
    t = [t for t, _ in tables]
    far = max(math.hypot(x, y) for c in t for x, y, _ in c)
    assert 0.75 < far <= scenes.REACH_M  # the wide family reaches out to 0.81 m


def test_unknown_styles_methods_and_empty_cells_are_refused():
    with pytest.raises(ConfigError, match="--methods"):
        bench.parse_list("rt,psychic", bench.METHODS, "--methods")
    with pytest.raises(ConfigError, match="selects none"):
        bench.select_cells(list(scenes.builtin().values()), ("six_button",), "kitchen/*")
    cells = bench.select_cells(list(scenes.builtin().values()), ("six_button", "noisy"), "*/noisy")
    assert cells == [f"{s}/noisy" for s in scenes.builtin()]


def test_every_method_is_a_valid_run_config_and_rt_filter_is_the_calibrated_belief():
    from hil.run.config import RunConfig
    from rtctl.config import ControllerConfig

    for m in bench.METHODS:
        cfg = RunConfig(**bench.method_run_kwargs(m, "rt-traj100k"))
        assert bench.LAW[m] == ("teleop" if m == "teleop" else cfg.mode)
    kw = bench.method_run_kwargs("rt-filter", "m.onnx")
    goals = ((0.5, 0.1, 0.03), (0.5, -0.1, 0.03))  # mode maxent: mode rt would load the model
    ctl = ControllerConfig(mode="maxent", goals=goals, **kw["controller"])
    assert ctl.belief == "filter" and ctl.assist.w_g_rule == "confidence"
    assert "rt-filter" in bench.ON_REQUEST and "rt-filter" not in bench.DEFAULT_METHODS


def _run(times, ok=None, path=None):
    ok = ok or [True] * len(times)
    trials = [{"time_s": t, "success": s, "inputs": 10 * t} for t, s in zip(times, ok, strict=True)]
    good = [t for t, s in zip(times, ok, strict=True) if s] or [math.nan]
    return {
        "trials": trials,
        "means": {
            "time_s": float(np.mean(good)),
            "inputs": 10 * float(np.mean(good)),
            "path_m": path if path is not None else float(np.mean(good)) / 3,
            "time_penalised_s": float(
                np.mean([t if s else 40 for t, s in zip(times, ok, strict=True)])
            ),
        },
    }  # fmt: skip


def test_the_captured_share_is_zero_at_teleop_one_at_the_oracle_and_reads_the_laws_own_oracle():
    runs = {
        "teleop": [_run([8, 8]), _run([10, 10])],
        "maxent": [_run([7, 7]), _run([9, 9])],
        "maxent-oracle": [_run([6, 6]), _run([8, 8])],
        "rt": [_run([5, 5]), _run([8, 8])],
        "rt-oracle": [_run([4, 4]), _run([6, 6])],
        "rt-uniform": [_run([6, 6]), _run([8, 8], ok=[True, False])],
    }
    rows = bench_analysis.cell_table(runs)
    assert rows["teleop"]["captured_time"] == 0.0
    assert rows["maxent-oracle"]["captured_time"] == pytest.approx(1.0)
    assert rows["maxent"]["captured_time"] == pytest.approx(0.5)  # (9 - 8) / (9 - 7)
    assert rows["rt"]["captured_time"] == pytest.approx((9 - 6.5) / (9 - 5))  # rt's oracle
    assert rows["rt-uniform"]["success"] == 0.75 and rows["rt-uniform"]["n_trials"] == 4
    assert rows["rt"]["p_vs_maxent"] == pytest.approx(0.5)  # 2 operators, both faster
    gap = bench_analysis.belief_gap(rows)
    assert gap["rt"]["time_s"] == pytest.approx(7 - 5) and "maxent" not in gap
    cells = {"a/x": rows, "b/x": bench_analysis.cell_table({k: v[:1] for k, v in runs.items()})}
    overall = bench_analysis.overall_table(
        cells, {"a/x": runs, "b/x": {k: v[:1] for k, v in runs.items()}}
    )
    assert overall["teleop"]["time_s"] == pytest.approx((9 + 8) / 2)  # cells weighted equally
    assert overall["rt"]["time_vs_maxent"]["n_units"] == 3


def test_the_job_loop_resumes_from_its_cache_without_rerunning(tmp_path):
    calls = []

    def fake(job):
        calls.append(job["seed"])
        return {"job": job, "trials": [], "means": {}}

    jobs = [{"cell": "a/x", "seed": s, "method": "teleop"} for s in range(3)]
    first = bench.run_cached(jobs[:2], 1, tmp_path, "sha", fn=fake)
    again = bench.run_cached(jobs, 1, tmp_path, "sha", fn=fake)
    assert calls == [0, 1, 2] and again[:2] == first
    bench.run_cached(jobs, 1, tmp_path, "another-model", fn=fake)
    assert calls == [0, 1, 2, 0, 1, 2]  # a different model is a different job


@pytest.mark.slow  # a dozen lockstep runs, ~12 s
def test_a_small_benchmark_on_a_scene_file_writes_the_tables_the_json_and_the_heat_map(tmp_path):
    path = _write(
        tmp_path, {"scenes": [{"name": "pair", "cubes": [[0.45, 0.2, 0.03], [0.45, -0.2, 0.03]]}]}
    )
    out = tmp_path / "out"
    methods = "teleop,maxent,maxent-uniform,maxent-oracle"
    argv = ["--scenes", path, "--styles", "six_button", "--operators", "1", "--rounds", "1",
            "--methods", methods, "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    res = json.loads((out / "study_shared_autonomy_benchmark.json").read_text())
    assert list(res["cells"]) == ["pair/six_button"]
    rows = res["cells"]["pair/six_button"]
    for m in ("teleop", "maxent", "maxent-uniform", "maxent-oracle"):
        assert {"success", "time_s", "inputs", "path_m", "captured_time", "captured_path",
                "n_trials"} <= set(rows[m]) and rows[m]["n_trials"] == 2  # fmt: skip
        assert set(res["overall"][m]) >= {"success", "captured_time", "n_trials"}
    assert rows["teleop"]["captured_time"] == 0.0
    if rows["maxent-oracle"]["captured_time"] is not None:
        assert rows["maxent-oracle"]["captured_time"] == pytest.approx(1.0)
    md = (out / "study_shared_autonomy_benchmark.md").read_text()
    assert "## Where beliefs matter" in md and "### pair/six_button" in md
    png = (out / "study_shared_autonomy_benchmark.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert res["provenance"]["command"].startswith("rtctl study shared-autonomy --scenes")
    again = tmp_path / "again"
    assert cli.main(["--reanalyse", str(out / "study_shared_autonomy_benchmark.json"),
                     "--out", str(again)]) == 0  # fmt: skip
    res2 = json.loads((again / "study_shared_autonomy_benchmark.json").read_text())
    assert res2["cells"] == res["cells"] and res2["provenance"] == res["provenance"]


def slow_job(job):
    """A run that takes a while (top level: the spawn pool imports it); a 30 s one first leaves
    a file named by its seed in the directory $RTCTL_TEST_STARTED, where that is set."""
    import os
    import time

    if job["seed"] >= 2 and os.environ.get("RTCTL_TEST_STARTED"):
        (Path(os.environ["RTCTL_TEST_STARTED"]) / str(job["seed"])).touch()
    time.sleep(0.4 if job["seed"] < 2 else 30)
    return {"job": job, "trials": [], "means": {}}


def test_sigterm_stops_the_workers_and_keeps_the_finished_runs(tmp_path, tmp_path_factory):
    import os
    import signal
    import subprocess
    import sys
    import time

    started = tmp_path_factory.mktemp("started")  # the 30 s jobs the workers have begun
    code = (
        "from pathlib import Path; from studies.shared_autonomy import bench; "
        "from tests.studies.test_shared_autonomy_bench import slow_job; "
        "jobs = [{'cell': 'a/x', 'seed': s, 'method': 'teleop'} for s in range(6)]; "
        f"bench.run_cached(jobs, 2, Path({str(tmp_path)!r}), 'sha', fn=slow_job)"
    )
    env = {**os.environ, "RTCTL_TEST_STARTED": str(started)}
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True, env=env)
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("*.json"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    while len(list(started.iterdir())) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)  # until both workers are inside their 30 s jobs
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0
    assert len(list(tmp_path.glob("*.json"))) == 2  # the two finished runs, no torn file
    left = "?"
    for _ in range(50):  # the pool's workers (spawn_main) are gone within a few seconds
        ps = subprocess.run(["pgrep", "-g", str(proc.pid), "-f", "spawn_main"],
                            capture_output=True, text=True)  # fmt: skip
        left = ps.stdout.strip()
        if not left:
            break
        time.sleep(0.1)
    assert left == "", f"workers still running: {left}"


def test_merge_adds_another_results_runs_and_refuses_other_settings_or_repeated_jobs():
    from studies.shared_autonomy.bench_cli import merge_runs

    def result(methods, cells=("paper/six_button",), seeds=(0,)):
        runs = [
            {"job": {"cell": c, "seed": s, "method": m}}
            for c in cells
            for s in seeds
            for m in methods
        ]
        settings = {"cells": list(cells), "seeds": list(seeds), "scenes": {}, "rounds": 1}
        return {"settings": settings | {"methods": list(methods)}, "runs": runs}

    base = result(["teleop", "rt"])
    merge_runs(base, result(["rt-filter"]) | {"provenance": {"command": "c"}}, "f.json")
    assert base["settings"]["methods"] == ["teleop", "rt", "rt-filter"]  # METHODS order
    assert len(base["runs"]) == 3 and base["provenance"]["merged"] == [
        {"file": "f.json", "command": "c"}
    ]
    with pytest.raises(ConfigError, match="settings.seeds differ"):
        merge_runs(base, result(["maxent"], seeds=(1,)), "g.json")
    with pytest.raises(ConfigError, match="1 jobs ran in both"):
        merge_runs(base, result(["rt"]), "h.json")
    # only some methods of a run made with another model: its model-free runs join
    other = result(["teleop", "maxent", "rt"])
    merge_runs(base, other, "i.json", methods=("maxent",))
    assert base["settings"]["methods"] == ["teleop", "maxent", "rt", "rt-filter"]
    assert len(base["runs"]) == 4 and base["provenance"]["merged"][-1]["methods"] == ["maxent"]
    with pytest.raises(ConfigError, match="has no runs of rt-oracle"):
        merge_runs(base, other, "i.json", methods=("rt-oracle",))


def test_the_model_contribution_is_rt_minus_each_no_model_bound_per_cell_and_overall():
    runs = {
        "teleop": [_run([8, 8]), _run([10, 10])],
        "rt": [_run([5, 5]), _run([7, 7])],
        "rt-cv": [_run([6, 6]), _run([7, 8])],
        "rt-nomodel": [_run([6, 7]), _run([9, 9], ok=[True, False])],
    }
    rows = bench_analysis.cell_table(runs)
    mc = rows["rt"]["model_contribution"]
    assert set(mc) == {"rt-cv", "rt-nomodel"} and "model_contribution" not in rows["rt-cv"]
    t = mc["rt-cv"]["time_s"]
    assert t["diff"] == pytest.approx(6.0 - 6.75) and t["ci95"][0] < t["diff"] < t["ci95"][1]
    assert mc["rt-cv"]["success"]["diff"] == 0.0
    assert mc["rt-nomodel"]["success"]["diff"] == pytest.approx(1.0 - 0.75)
    cells = {"a/x": rows, "b/x": bench_analysis.cell_table({k: v[:1] for k, v in runs.items()})}
    overall = bench_analysis.overall_table(
        cells, {"a/x": runs, "b/x": {k: v[:1] for k, v in runs.items()}}
    )
    o = overall["rt"]["model_contribution"]["rt-cv"]
    # units: (a, op0) 5 - 6, (a, op1) 7 - 7.5, (b, op0) 5 - 6: the mean of the differences
    assert o["time_s"]["diff"] == pytest.approx((-1 - 0.5 - 1) / 3) and o["time_s"]["n_units"] == 3
    assert o["time_s"]["p"] == pytest.approx(0.25)  # 3 units, all faster: 2 / 2^3
    assert o["success"]["diff"] == 0.0
    from studies.shared_autonomy import bench_report

    table = bench_report.contribution_table({"overall": overall, "cells": cells})
    assert table[0].startswith("| cell | rt − |") and len(table) == 2 + 3 * 2
    assert any(line.startswith("| overall | rt-cv | -0.83") for line in table)


def test_the_ceiling_is_the_oracle_minus_the_no_model_bound_and_the_oracle_over_physics():
    runs = {
        "teleop": [_run([8, 8]), _run([10, 10])],
        "rt": [_run([5, 5]), _run([7, 7])],
        "rt-oracle": [_run([4, 4]), _run([6, 6])],
        "rt-cv": [_run([6, 6]), _run([7, 8])],
        "rt-oracle-cv": [_run([4, 5]), _run([6, 6])],
    }
    rows = bench_analysis.cell_table(runs)
    ce = rows["rt-oracle"]["ceiling"]
    assert set(ce) == {"rt-cv", "rt-oracle-cv"} and "ceiling" not in rows["rt"]  # those run
    assert ce["rt-cv"]["time_s"]["diff"] == pytest.approx(5.0 - 6.75)
    assert ce["rt-oracle-cv"]["time_s"]["diff"] == pytest.approx(5.0 - 5.25)
    overall = bench_analysis.overall_table({"a/x": rows}, {"a/x": runs})
    o = overall["rt-oracle"]["ceiling"]
    # units: op0 4 - 6, op1 6 - 7.5
    assert o["rt-cv"]["time_s"]["diff"] == pytest.approx((-2 - 1.5) / 2)
    assert o["rt-oracle-cv"]["time_s"]["n_units"] == 2
    from studies.shared_autonomy import bench_report

    table = bench_report.contribution_table(
        {"overall": overall, "cells": {"a/x": rows}}, "rt-oracle", "ceiling"
    )
    assert table[0].startswith("| cell | rt-oracle − |") and len(table) == 2 + 2 * 2
    # without the oracle, or without either bound under it: no ceiling
    with_nomodel = bench_analysis.cell_table(runs | {"rt-nomodel": runs["rt-cv"]})
    assert set(with_nomodel["rt-oracle"]["ceiling"]) == {"rt-cv", "rt-nomodel", "rt-oracle-cv"}
    for drop in (("rt-oracle",), ("rt-cv", "rt-oracle-cv")):
        part = {k: v for k, v in runs.items() if k not in drop}
        assert all("ceiling" not in r for r in bench_analysis.cell_table(part).values())


def test_the_oracle_over_physics_is_the_oracle_wrapping_a_constant_velocity_path():
    from hil.run import bounds
    from hil.run.config import RunConfig

    kw = bench.method_run_kwargs("rt-oracle-cv", "rt-operators")
    assert kw["mode"] == "rt" and kw["belief"] == "oracle-cv" and bench.LAW["rt-oracle-cv"] == "rt"
    assert "rt-oracle-cv" in bench.ON_REQUEST and "rt-oracle-cv" not in bench.DEFAULT_METHODS
    with pytest.raises(ConfigError, match="no-model bound"):
        RunConfig(mode="maxent", model=None, belief="oracle-cv")

    class Rig:
        operator = None  # before the first trial: the oracle knows no goal yet

    cfg = RunConfig(**kw, cubes=((0.5, 0.1, 0.02), (0.5, -0.1, 0.02)))
    b = bounds.bound_belief(cfg, Rig())
    assert isinstance(b, bounds.OracleBelief)
    assert isinstance(b.inner, bounds.ConstantVelocityPath)
    b.reset(np.array([0.3, 0.0, 0.4]), np.array(cfg.cubes))
    np.testing.assert_allclose(b.probs, [0.5, 0.5])  # no goal known: uniform


def test_the_no_model_bounds_are_rt_runs_and_rt_nomodel_loads_no_model(monkeypatch):
    from hil.run import bounds
    from hil.run.bounds import ConstantVelocityPath
    from hil.run.config import RunConfig

    for m, belief in (("rt-cv", "cv"), ("rt-nomodel", "nomodel")):
        kw = bench.method_run_kwargs(m, "rt-operators")
        assert kw["mode"] == "rt" and kw["belief"] == belief and bench.LAW[m] == "rt"
        assert m in bench.DEFAULT_METHODS
    with pytest.raises(ConfigError, match="no-model bound"):
        RunConfig(mode="maxent", model=None, belief="cv")

    def no_model(*a, **k):
        raise AssertionError("rt-nomodel loaded a model")

    monkeypatch.setattr("rtctl.predictor.Predictor", no_model)
    cfg = RunConfig(**bench.method_run_kwargs("rt-nomodel", "rt-operators"))
    b = bounds.bound_belief(cfg, rig=None)
    assert isinstance(b, ConstantVelocityPath) and b.inner.inner is None  # the motion filter


def test_tuning_runs_take_the_tuning_operators_and_reported_runs_never_do():
    from studies.shared_autonomy import bench_cli

    parser = cli.build_parser()
    args = parser.parse_args(["--benchmark", "--tuning", "--operators", "3", "--methods", "teleop"])
    assert bench_cli.resolve(args)["seeds"] == [2000, 2001, 2002]
    args = parser.parse_args(["--benchmark", "--seed", "2000", "--methods", "teleop"])
    with pytest.raises(ConfigError, match="tuning seeds"):
        bench_cli.resolve(args)
    args = parser.parse_args(["--benchmark", "--tuning", "--seed", "999", "--operators", "2"])
    with pytest.raises(ConfigError, match="pass 2999"):
        bench_cli.resolve(args)


def test_collisions_are_counted_per_cell_and_overall_only_where_a_table_has_obstacles():
    def hit(run, collided):
        for t, c in zip(run["trials"], collided, strict=True):
            t["collision"] = c
        run["means"]["collisions"] = float(np.mean(collided))
        return run

    board = {
        "teleop": [hit(_run([8, 8]), [False, False]), hit(_run([9, 9]), [False, True])],
        "rt": [hit(_run([6, 6]), [True, True]), hit(_run([7, 7]), [False, False])],
    }
    open_table = {"teleop": [_run([8, 8]), _run([9, 9])], "rt": [_run([6, 6]), _run([7, 7])]}
    rows = bench_analysis.cell_table(board)
    assert rows["teleop"]["collisions"] == 0.25 and rows["rt"]["collisions"] == 0.5
    plain = bench_analysis.cell_table(open_table)
    assert "collisions" not in plain["teleop"]  # an open table's rows are as before
    overall = bench_analysis.overall_table(
        {"board/x": rows, "open/x": plain}, {"board/x": board, "open/x": open_table}
    )
    assert overall["rt"]["collisions"] == 0.5 and overall["rt"]["n_obstacle_cells"] == 1
    md = "\n".join(bench_report.method_table(rows))
    assert "| collisions |" in md and "| 50 % |" in md
    assert "collisions" not in "\n".join(bench_report.method_table(plain))


def test_a_run_on_a_table_with_obstacles_books_each_trials_collision():
    from studies.shared_autonomy.run import summarise_run

    def trial(collided):
        t = {"round": 0, "goal": 0, "grasped": 0, "success": True, "time_s": 5.0, "inputs": 9,
             "path_m": 0.5, "straight_m": 0.4, "buttons": [[1, 0, 0]]}  # fmt: skip
        if collided is not None:
            t["contacts"] = {"collision": collided}
        return t

    s = summarise_run({"trials": [trial(True), trial(False)]}, 1)
    assert [t["collision"] for t in s["trials"]] == [True, False]
    assert s["means"]["collisions"] == 0.5
    plain = summarise_run({"trials": [trial(None)]}, 1)
    assert "collision" not in plain["trials"][0] and "collisions" not in plain["means"]


def test_the_default_benchmark_runs_the_open_tables_and_the_obstacle_table_when_named():
    from studies.shared_autonomy import bench_cli

    default = bench_cli.resolve(cli.build_parser().parse_args(["--benchmark"]))
    assert len(default["cells"]) == 25 and not any(
        c.startswith("obstacles/") for c in default["cells"]
    )
    named = bench_cli.resolve(cli.build_parser().parse_args(["--cells", "obstacles/*"]))
    assert named["cells"] == [f"obstacles/{s}" for s in bench.DEFAULT_STYLES]
    assert not any(c.startswith("obstacles_drawn/") for c in default["cells"])
    drawn = bench_cli.resolve(cli.build_parser().parse_args(["--cells", "obstacles_drawn/*"]))
    assert drawn["cells"] == [f"obstacles_drawn/{s}" for s in bench.DEFAULT_STYLES]


def test_a_drawn_obstacle_table_gives_each_operator_its_own_board_and_every_method_the_same():
    scene = scenes.builtin()["obstacles_drawn"]
    assert scene.drawn and scene.has_obstacles and not scene.cubes and not scene.obstacles
    jobs = bench.make_jobs(
        ["obstacles_drawn/six_button"], {"obstacles_drawn": scene}, [0, 1], ("teleop", "rt"), 1, "m"
    )
    by_seed = {}
    for j in jobs:
        by_seed.setdefault(j["seed"], []).append((j["cubes"], j["obstacles"]))
    for seed, tables in by_seed.items():
        assert tables[0] == tables[1]  # paired: every method of an operator sees one table
        cubes, boxes = scenes.drawn_scene("obstacles", seed)
        assert tables[0] == ([list(c) for c in cubes], [b.to_json() for b in boxes])
    assert by_seed[0] != by_seed[1]
