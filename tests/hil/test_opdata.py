"""Operator-driven training data (datagen.operators): determinism, resume, fields, the split, the
CLI."""

import json
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("can")

from datagen import operators as opdata  # noqa: E402
from datagen.operators import OperatorDataConfig, generate, make_shard  # noqa: E402
from hil.bus.protocol import quantize_twist  # noqa: E402
from hil.person.styles import STYLES  # noqa: E402
from hil.world import scenes  # noqa: E402
from hil.world.scenes import FAMILIES, family_scene  # noqa: E402
from rtctl import data, datastats, splits, vocab  # noqa: E402
from rtctl.cli import main  # noqa: E402
from rtctl.errors import ConfigError, DataError  # noqa: E402

#: Short trials keep the file fast: a time-out at 4 s is still a valid trajectory end.
FAST = dict(rate_hz=40.0, max_trial_s=4.0)


def _hashes(out):
    return {s["file"]: s["sha256"] for s in data.read_manifest(out)["shards"]}


@pytest.fixture(scope="module")
def shard():
    """Every style, mode and family at once (held-out share 0.5 so they all come up)."""
    cfg = OperatorDataConfig(n=24, shard_size=24, seed=4, heldout_share=0.5, rate_hz=40.0)
    return make_shard(cfg, 0)


def test_fields_are_there_and_consistent(shard, kin):
    ts, report = shard
    data.validate(ts)
    e = ts.extras
    n = len(ts)
    assert n == 24 and report.attempts == 24 and ts.frequency_hz == 20
    assert e["user"].shape == (ts.ee.shape[0], 3) and e["cubes"].shape == (n, 8, 3)
    styles = [vocab.OPERATOR_STYLES[c] for c in e["style"]]
    for i in range(n):
        rows = slice(ts.offsets[i], ts.offsets[i + 1])
        u = e["user"][rows].astype(float)
        if styles[i] == "continuous":  # twists as the Twist frame carries them
            np.testing.assert_allclose(u, [quantize_twist(v) for v in u], atol=1e-7)
        else:
            assert set(np.unique(u)) <= {-1.0, 0.0, 1.0}
        n_cubes = int(np.sum(~np.isnan(e["cubes"][i, :, 0])))
        assert 0 <= e["goal_index"][i] < n_cubes and e["grasped"][i] < n_cubes
        if e["switch_tick"][i] >= 0:
            assert styles[i] == "switch" and 0 < e["switch_tick"][i] < ts.lengths[i]
            assert 0 <= e["switch_goal"][i] < n_cubes
            assert e["switch_goal"][i] != e["goal_index"][i]
        else:
            assert e["switch_goal"][i] == -1
        aim = e["switch_goal"][i] if e["switch_tick"][i] >= 0 else e["goal_index"][i]
        np.testing.assert_allclose(ts.target[i], e["cubes"][i, aim])
        assert e["success"][i] == (e["grasped"][i] == aim)
        end = ts.positions(i)[-1]
        if e["grasped"][i] >= 0:  # the last 20 Hz row is at most 0.05 s before the trigger
            g = e["cubes"][i, e["grasped"][i]]
            assert np.linalg.norm(end[:2] - g[:2]) < 0.07 + 0.01 and end[2] < 0.1 + 0.01
        else:  # the time limit (40 s)
            assert ts.lengths[i] >= 40 * 20
    assert "switch" in styles and np.any(e["switch_tick"] >= 0)
    assert set(e["assist_mode"]) == {0, 1, 2}
    # the record is the grasp point of the recorded joints; joints move as commanded
    q = e["joint_pos"]
    for row in range(0, len(q), 211):
        np.testing.assert_allclose(kin.ee_pose(q[row]).position, ts.ee[row, :3], atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(ts.ee[:, 3:], axis=1), 1.0, atol=1e-5)


def test_the_obstacle_family_carries_its_boxes_and_the_gripper_stays_out_of_them(kin):
    from rtctl.obstacles import distances

    cfg = OperatorDataConfig(n=8, shard_size=8, seed=5, families=("obstacles",), **FAST)
    ts, _ = make_shard(cfg, 0)
    data.validate(ts)
    e = ts.extras
    assert e["obstacles"].shape == (8, 4, 6) and set(e["scene_family"]) == {5}
    for i in range(len(ts)):
        cubes, boxes = scenes.family_scene(
            "obstacles", np.random.default_rng([e["operator_seed"][i], 11])
        )
        rows = e["obstacles"][i]
        np.testing.assert_allclose(rows[0], [*boxes[0].centre, *boxes[0].half], atol=1e-6)
        assert np.isnan(rows[1:]).all()
        present = e["cubes"][i][~np.isnan(e["cubes"][i, :, 0])]
        assert all(np.abs(cubes - c).sum(1).min() < 1e-6 for c in present)
        for q in e["joint_pos"][ts.offsets[i] : ts.offsets[i + 1] : 5]:
            pose = kin.ee_pose(q.astype(float))
            d, _ = distances(pose.position, pose.rotation, boxes)
            assert d.min() > -1e-3  # the hand and fingers never inside the board
    ob = datastats.operator_statistics(ts)["obstacles"]
    assert ob["trajectories"] == 8 and ob["max_boxes"] == 1
    assert 0.08 - 1e-6 <= ob["top_m"][0] <= ob["top_m"][1] <= 0.18 + 1e-6
    # the open tables' data carries no such field: what the open families make is unchanged
    plain, _ = make_shard(replace(cfg, families=("paper",), n=1, shard_size=1), 0)
    assert "obstacles" not in plain.extras


def test_shards_identical_for_1_and_2_workers_and_resume(tmp_path, monkeypatch):
    cfg = OperatorDataConfig(n=6, shard_size=2, seed=1, modes=("teleop",), **FAST)
    a = generate(cfg, tmp_path / "a", workers=1, progress=False)
    b = generate(cfg, tmp_path / "b", workers=2, progress=False)
    assert a["complete"] and b["complete"] and a["count"] == 6
    assert _hashes(tmp_path / "a") == _hashes(tmp_path / "b")
    assert a["generator"] == "hil.opdata" and a["codes"]["style"] == list(STYLES)
    # an interrupted run keeps its whole shards; the rerun makes only the missing one
    (tmp_path / "a" / "shard-00002.npz").unlink()
    made = []
    real = opdata.make_shard

    def counting(config, index, on_trajectory=None):
        made.append(index)
        return real(config, index, on_trajectory)

    monkeypatch.setattr(opdata, "make_shard", counting)
    c = generate(cfg, tmp_path / "a", workers=1, progress=False)
    assert made == [2] and c["count"] == 6
    assert _hashes(tmp_path / "a") == _hashes(tmp_path / "b")
    with pytest.raises(DataError, match="different settings: seed=1, this run asks seed=2"):
        generate(replace(cfg, seed=2), tmp_path / "a")


def test_interrupt_leaves_only_whole_shards(tmp_path, monkeypatch):
    cfg = OperatorDataConfig(n=4, shard_size=2, seed=2, modes=("teleop",), **FAST)
    real = opdata.make_shard

    def dies_on_second(config, index, on_trajectory=None):
        if index == 1:
            raise KeyboardInterrupt
        return real(config, index, on_trajectory)

    monkeypatch.setattr(opdata, "make_shard", dies_on_second)
    with pytest.raises(KeyboardInterrupt):
        generate(cfg, tmp_path, progress=False)
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert not m["complete"] and [s["file"] for s in m["shards"]] == ["shard-00000.npz"]
    monkeypatch.setattr(opdata, "make_shard", real)
    assert generate(cfg, tmp_path, progress=False)["count"] == 4


def _fake(style, family, seed):
    """A set with one 2-tick trajectory per (style, family, operator seed) code triple."""
    n = len(style)
    ee = np.zeros((2 * n, 7), np.float32)
    ee[:, 6] = 1
    extras = {
        "style": np.asarray(style, np.int64),
        "scene_family": np.asarray(family, np.int64),
        "operator_seed": np.asarray(seed, np.int64),
    }
    off = np.arange(0, 2 * n + 1, 2, dtype=np.int64)
    return data.TrajectorySet(ee, off, np.zeros((n, 3), np.float32), 20, extras)


def test_split_is_disjoint_by_style_scene_and_round():
    rng = np.random.default_rng(0)
    n = 5000
    seeds = rng.integers(0, 800, n)  # several trajectories per round
    ts = _fake(rng.integers(0, 7, n), rng.integers(0, 5, n), seeds)
    sp = splits.split(ts)
    assert sp.keys() == {"train", "val", "test", "test_heldout", "test_seen"}
    parts = [set(sp[k]) for k in ("train", "val", "test")]
    assert sum(map(len, parts)) == n and set.union(*parts) == set(range(n))
    assert set(sp["test"]) == set(sp["test_heldout"]) | set(sp["test_seen"])
    style = np.array(vocab.OPERATOR_STYLES)[ts.extras["style"]]
    family = np.array(vocab.SCENE_FAMILIES)[ts.extras["scene_family"]]
    held = np.isin(style, splits.HELDOUT_STYLES) | np.isin(family, splits.HELDOUT_FAMILIES)
    assert set(np.flatnonzero(held)) == set(sp["test_heldout"])
    for k in ("train", "val"):
        assert not held[sp[k]].any()
    # a round (operator seed) is in one split only, and the split of a round never moves
    owner = {}
    for k in ("train", "val", "test_seen"):
        for s in set(seeds[sp[k]]):
            assert owner.setdefault(s, k) == k
    assert 0.05 < len(sp["test_seen"]) / (~held).sum() < 0.15
    sub = splits.split(ts.subset(np.arange(0, n, 2)))
    assert set(seeds[::2][sub["train"]]) <= set(seeds[sp["train"]])
    mmc = data.TrajectorySet(np.zeros((6, 7)), np.array([0, 2, 4, 6]), np.zeros((3, 3)), 20)
    with pytest.raises(DataError, match="not operator data"):
        splits.operator_split(mmc)
    assert splits.split(mmc).keys() == {"train", "val", "test"}  # by count: split_indices


def test_scene_families_keep_the_benchmark_rules():
    scenes = pytest.importorskip("hil.world.scenes")
    assert tuple(FAMILIES) == vocab.SCENE_FAMILIES and set(STYLES) == set(vocab.OPERATOR_STYLES)
    for family in FAMILIES:
        for s in range(200):
            scenes.check_scene(family, family_scene(family, np.random.default_rng(s))[0].tolist())


def test_cli_generates_and_data_info_reads_it(tmp_path, capsys):
    out = tmp_path / "d"
    argv = ["generate", "--source", "operators", "--trials", "3", "--shard-size", "2"]
    argv += ["--styles", "six_button,hesitant", "--modes", "teleop", "--families", "paper"]
    argv += ["--rate", "40", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    assert "3 trials in 2 shards" in capsys.readouterr().out
    assert main(["data", "info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "trajectories      3" in info and "assist modes      teleop 3" in info
    assert "held out (test)" in info and "styles            " in info
    assert main(["data", "info", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["statistics"]["operator"]["assist_mode"] == {"teleop": 3}
    assert d["statistics"]["split"]["test_heldout"] + d["statistics"]["split"]["train"] >= 1


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--source", "operators"], "--source operators needs --trials"),
        (["--source", "operators", "--trials", "2", "--n", "3"], "--n is for --source mmc"),
        (["--trials", "2", "--n", "3"], "--trials is for --source operators"),
        (["--source", "operators", "--trials", "2", "--styles", "calm"], "unknown calm"),
        (["--source", "operators", "--trials", "2", "--rate", "250"], "multiple of 20 Hz"),
    ],
)
def test_cli_refuses_bad_options_in_one_line(argv, says, tmp_path, capsys):
    try:
        code = main(["generate", *argv, "--out", str(tmp_path / "d")])
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1] and not (tmp_path / "d").exists()


def test_config_validation():
    with pytest.raises(ConfigError, match="styles"):
        OperatorDataConfig(n=3, styles=("calm",))
    with pytest.raises(ConfigError, match="rate_hz"):
        OperatorDataConfig(n=3, rate_hz=250.0)
    with pytest.raises(ConfigError, match="n="):
        OperatorDataConfig(n=0)


def test_the_assisted_rt_mode_is_pinned_to_generator_version_1s_controller():
    """The shipped defaults moved on (issue 15: the filter belief, the confidence weight); the
    generator's RT mode keeps RT's own grid map and the max rule, so a command makes the shards
    it made before."""
    ctl = opdata._controller(OperatorDataConfig(n=1), "rt")
    assert ctl.cfg.goal_belief == "own" and ctl.cfg.assist.w_g_rule == "max"
    assert opdata._controller(OperatorDataConfig(n=1), "maxent").cfg.goal_belief == "own"
