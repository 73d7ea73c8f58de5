"""The generator: faithful episodes, determinism, resume, interruption."""

import json

import numpy as np
import pytest

pytest.importorskip("pybullet")

from datagen import reaching as datagen  # noqa: E402
from datagen.reaching import GeneratorConfig, generate, generate_shard  # noqa: E402
from hil.world.panda import PandaWorld  # noqa: E402
from rtctl import data  # noqa: E402
from rtctl.errors import ConfigError, DataError  # noqa: E402
from rtctl.limits import PANDA  # noqa: E402


@pytest.fixture(scope="module")
def shard():
    return generate_shard(GeneratorConfig(n=12, shard_size=12, seed=5), 0)


@pytest.mark.slow  # ~8 s: generates a shard
def test_episodes_follow_the_spec(shard, kin):
    ts, report = shard
    cfg = GeneratorConfig(n=12)
    assert len(ts) == 12 and ts.frequency_hz == 20
    assert report.attempts == 12 + report.discarded
    assert ts.lengths.max() <= cfg.max_ticks
    reach = ts.extras["reach_point"]
    for i in range(len(ts)):
        p = ts.positions(i)
        # stops at the first tick within 5 cm (L1) of the reaching point, keeping that row
        l1 = np.abs(p - reach[i]).sum(axis=1)
        assert l1[-1] < 0.05 and np.all(l1[:-1] >= 0.05)
        # the reaching point is 5 cm before the cube centre; cubes rest on the table
        assert np.linalg.norm(ts.target[i] - reach[i]) == pytest.approx(0.05, abs=1e-6)
        assert 0.1 - 0.03 < ts.target[i, 0] < 0.9 + 0.03 and abs(ts.target[i, 1]) < 0.43
    assert np.all(np.abs(ts.target[:, 2] - 0.035) < 0.07)
    q = ts.extras["joint_pos"]
    assert np.all(q >= PANDA.joint.q_min - 1e-3) and np.all(q <= PANDA.joint.q_max + 1e-3)
    assert np.all(np.abs(ts.extras["joint_vel"]) <= PANDA.joint.dq_max + 1e-2)
    # the recorded pose is the grasp point of the recorded joints
    for row in range(0, ts.ee.shape[0], 97):
        np.testing.assert_allclose(kin.ee_pose(q[row]).position, ts.ee[row, :3], atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(ts.ee[:, 3:], axis=1), 1.0, atol=1e-5)


@pytest.mark.slow  # ~8 s
def test_shard_is_deterministic(shard):
    again, _ = generate_shard(GeneratorConfig(n=12, shard_size=12, seed=5), 0)
    for k, v in shard[0].arrays().items():
        np.testing.assert_array_equal(v, again.arrays()[k])
    other, _ = generate_shard(GeneratorConfig(n=12, shard_size=12, seed=6), 0)
    assert not np.array_equal(other.ee[:10], shard[0].ee[:10])


def test_paper_noise_mode_runs():
    ts, _ = generate_shard(GeneratorConfig(n=2, shard_size=2, noise="paper"), 0)
    assert len(ts) == 2


def test_resting_cubes_are_frozen_after_settling():
    with PandaWorld() as world:
        world.spawn_objects(np.random.default_rng(0))
        before = [world.object_position(b) for b in world.objects]
        for _ in range(300):
            world.p.stepSimulation()
        after = [world.object_position(b) for b in world.objects]
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def _hashes(out):
    return {s["file"]: s["sha256"] for s in data.read_manifest(out)["shards"]}


@pytest.mark.slow  # ~10 s
def test_same_files_for_any_worker_count_and_resume(tmp_path):
    cfg = GeneratorConfig(n=6, shard_size=2, seed=1)
    a = generate(cfg, tmp_path / "a", workers=1, progress=False)
    b = generate(cfg, tmp_path / "b", workers=2, progress=False)
    assert a["complete"] and b["complete"] and a["count"] == 6
    assert _hashes(tmp_path / "a") == _hashes(tmp_path / "b")
    assert a["statistics"] == b["statistics"]
    # damage one shard, delete another: a rerun remakes exactly those
    (tmp_path / "a" / "shard-00001.npz").write_bytes(b"garbage")
    (tmp_path / "a" / "shard-00002.npz").unlink()
    c = generate(cfg, tmp_path / "a", workers=1, progress=False)
    assert _hashes(tmp_path / "a") == _hashes(tmp_path / "b")
    assert c["count"] == 6
    assert len(data.load(tmp_path / "a")) == 6


def test_interrupt_leaves_only_whole_shards(tmp_path, monkeypatch):
    cfg = GeneratorConfig(n=4, shard_size=2, seed=2)
    real = datagen.generate_shard

    def dies_on_second(config, index, on_trajectory=None):
        if index == 1:
            (tmp_path / "shard-00001.npz.tmp").write_bytes(b"half")  # as if killed mid-write
            raise KeyboardInterrupt
        return real(config, index, on_trajectory)

    monkeypatch.setattr(datagen, "generate_shard", dies_on_second)
    with pytest.raises(KeyboardInterrupt):
        generate(cfg, tmp_path, workers=1, progress=False)
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert not m["complete"] and [s["file"] for s in m["shards"]] == ["shard-00000.npz"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json", "shard-00000.npz"]
    with pytest.raises(DataError, match="incomplete"):
        data.load(tmp_path)
    monkeypatch.setattr(datagen, "generate_shard", real)
    m = generate(cfg, tmp_path, workers=1, progress=False)
    assert m["complete"] and m["count"] == 4


def test_resume_refuses_other_settings(tmp_path):
    generate(GeneratorConfig(n=1, shard_size=1, seed=0), tmp_path, progress=False)
    with pytest.raises(DataError, match="different settings"):
        generate(GeneratorConfig(n=1, shard_size=1, seed=9), tmp_path, progress=False)


def test_config_validation():
    with pytest.raises(ConfigError):
        GeneratorConfig(n=0)
    with pytest.raises(ConfigError):
        GeneratorConfig(n=3, noise="gaussian")


@pytest.mark.slow  # ~35 s
def test_sigterm_stops_a_cli_run_cleanly_and_it_resumes(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "d"
    cmd = [sys.executable, "-m", "rtctl.cli", "generate", "--n", "40", "--shard-size", "2"]
    cmd += ["--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if (out / "manifest.json").is_file() and data.read_manifest(out)["shards"]:
            break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "rerun the same command to resume" in err
    m = data.read_manifest(out)
    assert not m["complete"] and 1 <= len(m["shards"]) < 20
    names = {p.name for p in out.iterdir()}
    assert not any(n.endswith(".tmp") for n in names)
    assert names == {"manifest.json"} | {s["file"] for s in m["shards"]}
    subprocess.run(cmd, check=True, capture_output=True)
    assert len(data.load(out)) == 40
