"""Issue 16: every bad input to the ``rtctl`` command line is one line, tried as a new user
would, and refused before any work.

Each test runs the real entry point in-process (``rtctl.cli.main``) on tiny data it makes
itself, and checks the exit status, that stderr is exactly one line naming the file or field,
and that nothing was done or left behind.
"""

from __future__ import annotations

import json
import shlex
import signal
from pathlib import Path

import numpy as np
import pytest

from rtctl import data
from rtctl.cli import main
from rtctl.progress import plural


def _set(n: int, ticks: int = 60, seed: int = 0) -> data.TrajectorySet:
    """``n`` smooth 20 Hz reaches of ``ticks`` ticks (3 s: one 20-frame window at 10 Hz)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, ticks)[:, None]
    s = 3 * s**2 - 2 * s**3
    ee, targets = [], []
    for _ in range(n):
        p0 = rng.uniform([0.3, -0.2, 0.3], [0.6, 0.2, 0.5])
        p1 = rng.uniform([0.3, -0.3, 0.05], [0.7, 0.3, 0.1])
        ee.append(np.hstack([p0 + (p1 - p0) * s, np.tile([0.0, 0.0, 0.0, 1.0], (ticks, 1))]))
        targets.append(p1)
    return data.TrajectorySet(
        ee=np.concatenate(ee).astype(np.float32) if n else np.zeros((0, 7), np.float32),
        offsets=np.arange(n + 1, dtype=np.int64) * ticks,
        target=np.asarray(targets, np.float32).reshape(n, 3),
        frequency_hz=20,
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Tiny inputs: a 30-trajectory, a 1-trajectory and an empty ``.npz``; an empty and a junk
    ``.onnx``; a random RT checkpoint (``rt``) when torch is installed."""
    d = tmp_path_factory.mktemp("inputs")
    out = {"npz": d / "d30.npz", "one": d / "d1.npz", "empty_npz": d / "d0.npz"}
    for key, n in (("npz", 30), ("one", 1), ("empty_npz", 0)):
        data.write_npz(out[key], _set(n))
    out["empty_onnx"] = d / "empty.onnx"
    out["empty_onnx"].write_bytes(b"")
    out["junk_onnx"] = d / "junk.onnx"
    out["junk_onnx"].write_text("this is not a graph\n")
    out["file"] = d / "a-file.txt"
    out["file"].write_text("x\n")
    try:
        import torch

        from export import checkpoint
        from export.model import RobotTrajectron
    except ImportError:
        return out
    torch.manual_seed(0)
    out["rt"] = d / "rt.pt"
    checkpoint.save(out["rt"], RobotTrajectron().eval(), "rt", {"record": {"seed": 0}})
    return out


def _refused(capsys, argv: list[str], *named: str, status: int = 2) -> str:
    """Run ``rtctl argv``; assert ``status`` and one stderr line naming each of ``named``."""
    assert main(argv) == status
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    for name in named:
        assert str(name) in lines[0], lines[0]
    return lines[0]


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _no_work(monkeypatch, target: str) -> None:
    def work(*args, **kwargs):
        raise AssertionError(f"{target} ran although the input was refused")

    monkeypatch.setattr(target, work)


# -- 1. output paths ------------------------------------------------------------------------------
def _bad_outputs(tmp_path: Path, files: dict[str, Path], suffix: str) -> list[tuple[str, str]]:
    """``(path, what the message says)`` for each kind of unusable output path."""
    d = tmp_path / f"a-dir{suffix}"
    d.mkdir()
    return [
        (f"/proc/rtctl-test{suffix}", "takes no new files"),
        (str(files["file"] / f"sub{suffix}"), "is a file, not a directory"),
        (str(d), "is a directory"),
    ]


def test_evaluate_outputs_are_checked_before_any_work(tmp_path, files, capsys, monkeypatch):
    pytest.importorskip("torch")
    _no_work(monkeypatch, "export.evaluate.evaluate")
    for option, suffix in (("--out", ".json"), ("--figure", ".png")):
        for path, says in _bad_outputs(tmp_path, files, suffix):
            before = _tree(tmp_path)
            argv = ["evaluate", str(files["rt"]), "--data", str(files["npz"]), option, path]
            line = _refused(capsys, argv, path, option, says)
            assert line.startswith("rtctl: error: ")
            assert _tree(tmp_path) == before
    rt = ["evaluate", str(files["rt"]), "--data", "x"]
    _refused(capsys, [*rt, "--out", "r.md"], "r.md", ".json")
    _refused(capsys, [*rt, "--figure", "f.txt"], "'.txt'")
    argv = ["evaluate", str(files["junk_onnx"]), "--data", "x", "--figure", str(tmp_path / "f.png")]
    _refused(capsys, argv, "--figure", "ONNX", str(files["junk_onnx"]))


def test_export_output_is_checked_before_any_work(tmp_path, files, capsys, monkeypatch):
    pytest.importorskip("torch")
    _no_work(monkeypatch, "export.onnx.export")
    for path, says in _bad_outputs(tmp_path, files, ".onnx"):
        before = _tree(tmp_path)
        _refused(capsys, ["export", str(files["rt"]), "-o", path], path, "--output", says)
        assert _tree(tmp_path) == before


@pytest.mark.parametrize("command", ["generate", "train"])
def test_directory_outputs_are_checked_before_any_work(command, tmp_path, files, capsys):
    """--out of generate and train: a regular file, a path under one, and /proc."""
    rest = {"generate": ["--n", "1"], "train": ["--data", str(files["npz"])]}[command]
    cases = [
        (str(files["file"]), "exists and is not a directory"),
        (str(files["file"] / "run"), "is a file, not a directory"),
        ("/proc/rtctl-test-run", "takes no new files"),
    ]
    for path, says in cases:
        before = _tree(tmp_path)
        _refused(capsys, [command, *rest, "--out", path], path, "--out", says)
        assert _tree(tmp_path) == before
    assert files["file"].read_text() == "x\n"


# -- 2. generate into a directory made with other settings ----------------------------------------
def _dataset_dir(path: Path, **settings) -> bytes:
    """A dataset directory's manifest as ``rtctl generate`` would start it (no shards)."""
    datagen = pytest.importorskip("datagen.reaching")
    path.mkdir()
    manifest = {
        "format": data.FORMAT_NAME,
        "format_version": data.FORMAT_VERSION,
        "generator": "hil.datagen",
        "config": datagen.GeneratorConfig(**settings).to_dict(),
        "complete": False,
        "shards": [],
    }
    (path / data.MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return (path / data.MANIFEST).read_bytes()


def test_generate_names_the_settings_that_differ(tmp_path, capsys, monkeypatch):
    _no_work(monkeypatch, "datagen.reaching.generate_shard")
    d = tmp_path / "d"
    manifest = _dataset_dir(d, n=1, seed=1)
    line = _refused(capsys, ["generate", "--n", "1", "--seed", "2", "--out", str(d)], str(d))
    assert "made with different settings: seed=1, this run asks seed=2" in line
    assert "use another --out or the same settings" in line
    assert "config" not in line and "noise_scale" not in line  # no dump of the whole dict
    argv = ["generate", "--n", "1", "--seed", "1", "--steps-per-tick", "6", "--out", str(d)]
    line = _refused(capsys, argv, "world.steps_per_tick=5", "world.steps_per_tick=6")
    assert _tree(tmp_path) == ["d", "d/manifest.json"]
    assert (d / data.MANIFEST).read_bytes() == manifest


def test_generate_refuses_a_directory_of_other_files(tmp_path, files, capsys, monkeypatch):
    pytest.importorskip("datagen.reaching")
    _no_work(monkeypatch, "datagen.reaching.generate_shard")
    (tmp_path / "notes.txt").write_text("mine\n")
    (tmp_path / "old.tmp").write_text("mine too\n")
    _refused(capsys, ["generate", "--n", "1", "--out", str(tmp_path)], str(tmp_path), "manifest")
    assert _tree(tmp_path) == ["notes.txt", "old.tmp"]


# -- 3. train: Ctrl-C, SIGTERM, a broken checkpoint -----------------------------------------------
TRAIN = ["--epochs", "1", "--batch-size", "8", "--threads", "1", "--quiet"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_train_stopped_by_a_signal_says_how_to_resume_and_that_works(
    signum, tmp_path, files, capsys, monkeypatch
):
    """The one line names the checkpoint and a command that continues; that command ends
    where an uninterrupted run ends."""
    torch = pytest.importorskip("torch")
    from export import train as training

    real = training.batch_loss
    calls = []

    def signalled_at_the_third_batch(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            signal.raise_signal(signum)
        return real(*args, **kwargs)

    # the handlers the run found (SIG_IGN for SIGINT where the suite itself runs in the
    # background): each run puts them back as it found them
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    argv = ["train", "--data", str(files["npz"]), "--out", str(tmp_path / "b"), *TRAIN]
    monkeypatch.setattr(training, "batch_loss", signalled_at_the_third_batch)
    line = _refused(capsys, argv, "interrupted", str(tmp_path / "b" / "checkpoint.pt"), status=130)
    assert json.loads((tmp_path / "b" / "record.json").read_text())["status"] == "interrupted"
    again = shlex.split(line.split("continue with: ")[1])
    assert again[0] == "rtctl" and again[1:] == [*argv, "--resume"]
    monkeypatch.setattr(training, "batch_loss", real)
    assert main(again[1:]) == 0
    out = capsys.readouterr().out
    assert "finished after 1 epoch," in out
    assert main(["train", "--data", str(files["npz"]), "--out", str(tmp_path / "a"), *TRAIN]) == 0
    capsys.readouterr()
    sa = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["model"]
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert {s: signal.getsignal(s) for s in before} == before


def test_train_resume_from_a_broken_checkpoint_is_one_line(tmp_path, files, capsys, monkeypatch):
    torch = pytest.importorskip("torch")
    _no_work(monkeypatch, "export.train.sequence_bank")
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"model": torch.zeros(4096)}, run / "checkpoint.pt")
    whole = (run / "checkpoint.pt").read_bytes()
    argv = ["train", "--data", str(files["npz"]), "--out", str(run), "--resume", "--quiet"]
    for broken, says in ((whole[: len(whole) // 2], "truncated or corrupt"), (whole, "lacks")):
        (run / "checkpoint.pt").write_bytes(broken)
        _refused(capsys, argv, str(run / "checkpoint.pt"), says)
        assert _tree(run) == ["checkpoint.pt"]
    argv = ["train", "--data", str(files["npz"]), "--out", str(run), "--quiet"]
    _refused(capsys, argv, str(run), "--resume")


def test_train_refuses_bad_data_without_making_the_run_directory(tmp_path, files, capsys):
    pytest.importorskip("torch")
    argv = ["train", "--data", str(files["empty_npz"]), "--out", str(tmp_path / "r"), "--quiet"]
    _refused(capsys, argv, str(files["empty_npz"]), "0 trajectories", "at least 3 trajectories")
    _refused(capsys, [*argv[:2], str(tmp_path / "none.npz"), *argv[3:]], "none.npz: no such file")
    assert _tree(tmp_path) == []


# -- 4. model and data files that cannot be used --------------------------------------------------
@pytest.mark.parametrize("model", ["empty_onnx", "junk_onnx"])
def test_evaluate_refuses_a_file_that_is_no_onnx_graph(model, files, capsys):
    says = "is empty (0 bytes)" if model == "empty_onnx" else "not an ONNX model"
    pytest.importorskip("torch")
    line = _refused(capsys, ["evaluate", str(files[model]), "--data", str(files["npz"])], says)
    assert str(files[model]) in line and "model_kind" not in line


@pytest.mark.parametrize("command", ["evaluate", "data info"])
def test_an_npz_without_trajectories_is_one_line(command, files, capsys):
    argv = command.split() + [str(files["empty_npz"])]
    if command == "evaluate":
        pytest.importorskip("torch")
        argv = ["evaluate", str(files["rt"]), "--data", str(files["empty_npz"])]
    _refused(capsys, argv, str(files["empty_npz"]), "0 trajectories", "at least 1 trajectory")


# -- 5. progress and wording ----------------------------------------------------------------------
def test_evaluate_shows_progress_and_counts_in_the_singular(files, capsys):
    pytest.importorskip("torch")
    assert main(["evaluate", str(files["rt"]), "--data", str(files["one"])]) == 0
    captured = capsys.readouterr()
    bar = captured.err.strip().splitlines()[-1]
    assert bar.startswith("evaluate [########################] 6/6 100.0%"), captured.err
    assert "window/s" in bar
    assert "(all trajectories, 1 trajectory)" in captured.out
    assert "### protocol t8 (1 window)" in captured.out
    assert main(["evaluate", str(files["rt"]), "--data", str(files["one"]), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_generate_summary_counts_in_the_singular(tmp_path, capsys, monkeypatch):
    pytest.importorskip("datagen.reaching")
    manifest = {"count": 1, "shards": [{}], "discarded": 0, "attempts": 1}
    manifest |= {"discard_rate": 0.0, "wall_s_last_run": 0.5}
    monkeypatch.setattr("datagen.reaching.generate", lambda *a, **k: manifest)
    assert main(["generate", "--n", "1", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "1 trajectory in 1 shard, 0 of 1 attempt discarded" in out


def test_plural():
    assert plural(1, "shard") == "1 shard" and plural(0, "shard") == "0 shards"
    assert plural(2, "trajectory", "trajectories") == "2 trajectories"
