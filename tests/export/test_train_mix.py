"""rtctl train on operator data and on a mix (issue 15, item 2's infrastructure): each set split
by rtctl.splits.split (held-out styles and family never trained or validated on), one --data
exactly as before, --mix weights honoured per batch, --init, --resume refusing another set."""

from __future__ import annotations

import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from export import dataset  # noqa: E402
from export import train as training  # noqa: E402
from export.dataset import Mix, sequence_bank  # noqa: E402
from export.train import TrainConfig, train  # noqa: E402
from rtctl import data, splits, vocab  # noqa: E402
from rtctl.cli import main  # noqa: E402
from rtctl.errors import ConfigError  # noqa: E402
from tests.export.opdata_sets import axis_moves, operator_trials, reaches  # noqa: E402

#: The commit before mixes: its export/train.py is the reference for "one --data as before".
BEFORE = "09ef697"
CFG = TrainConfig(epochs=1, batch_size=16, threads=1)


@pytest.fixture(scope="module")
def sets(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("mix")
    out = {"mmc": d / "mmc.npz", "ops": d / "ops.npz", "mmc2": d / "mmc2.npz"}
    data.write_npz(out["mmc"], reaches(40))
    data.write_npz(out["mmc2"], reaches(30, seed=5))
    data.write_npz(out["ops"], axis_moves(operator_trials()))
    return out


def _weights(run: Path) -> dict:
    return torch.load(run / "checkpoint.pt", weights_only=False)["model"]


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _old_train_module() -> types.ModuleType:
    try:
        src = subprocess.run(
            ["git", "show", f"{BEFORE}:export/train.py"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip(f"commit {BEFORE} is not in this checkout")
    mod = types.ModuleType("old_train")
    mod.__file__ = str(Path(__file__).parents[2] / "export" / "train.py")
    sys.modules["old_train"] = mod
    exec(compile(src, "old_train.py", "exec"), mod.__dict__)
    if "data" in mod.__dict__:  # that revision read the split and the codes from rtctl.data
        import rtctl.data

        public = {
            k: v
            for m in (rtctl.data, splits, vocab)
            for k, v in vars(m).items()
            if not k.startswith("__")
        }
        mod.data = types.SimpleNamespace(**public)
    return mod


def test_one_data_trains_bit_for_bit_as_before(sets, tmp_path):
    old = _old_train_module()
    cfg = TrainConfig(epochs=2, batch_size=16, threads=1)
    a = old.train(
        sets["mmc"],
        tmp_path / "old",
        old.TrainConfig(epochs=2, batch_size=16, threads=1),
        progress=False,
    )
    b = train(sets["mmc"], tmp_path / "new", cfg, progress=False)
    train([sets["mmc"]], tmp_path / "mix1", cfg, progress=False, mix=[3.0])
    assert _same(_weights(tmp_path / "old"), _weights(tmp_path / "new"))
    assert _same(_weights(tmp_path / "new"), _weights(tmp_path / "mix1"))
    for key in ("path", "sha256", "trajectories", "train_sequences", "val_windows"):
        assert b["data"][key] == a["data"][key]
    assert [e["val_t8_ml"] for e in a["epochs"]] == [e["val_t8_ml"] for e in b["epochs"]]
    assert b["data"]["mix"] == "proportional" and b["data"]["datasets"][0]["weight"] == 1.0


def test_heldout_trials_never_reach_training_or_validation(sets, tmp_path, monkeypatch):
    seen: list[data.TrajectorySet] = []
    real_bank, real_chunks = training.sequence_bank, training.chunk_windows
    monkeypatch.setattr(training, "sequence_bank", lambda ts: seen.append(ts) or real_bank(ts))
    monkeypatch.setattr(
        training, "chunk_windows", lambda ts, present: seen.append(ts) or real_chunks(ts, present)
    )
    rec = train([sets["mmc"], sets["ops"]], tmp_path / "r", CFG, progress=False)
    ops = data.load(sets["ops"])
    part = splits.split(ops)
    test_seeds = set(ops.extras["operator_seed"][part["test"]].tolist())
    held_styles = [vocab.OPERATOR_STYLES.index(s) for s in splits.HELDOUT_STYLES]
    held_family = [vocab.SCENE_FAMILIES.index(f) for f in splits.HELDOUT_FAMILIES]
    op_parts = [ts for ts in seen if "style" in ts.extras]
    assert len(op_parts) == 2  # its train bank and its validation windows
    for ts in op_parts:
        assert not np.isin(ts.extras["style"], held_styles).any()
        assert not np.isin(ts.extras["scene_family"], held_family).any()
        assert not test_seeds & set(ts.extras["operator_seed"].tolist())
    assert sum(len(ts) for ts in op_parts) == len(part["train"]) + len(part["val"])
    ds = rec["data"]["datasets"]
    assert [d["kind"] for d in ds] == ["mmc", "operators"]
    assert ds[1]["split"]["test_heldout"] == 8 and ds[0]["split"] == {
        "train": 34,
        "val": 2,
        "test": 4,
    }
    assert set(rec["epochs"][0]["val_by_data"]) == {str(sets["mmc"]), str(sets["ops"])}


def test_mix_weights_are_honoured_per_batch():
    big = sequence_bank(reaches(60))  # 120 sequences
    small = sequence_bank(axis_moves(operator_trials()).subset(np.arange(8)))  # 16
    mix = Mix([big, small], [0.3, 0.7])
    counts = np.zeros(2)
    for epoch in range(3):
        rng = np.random.default_rng(np.random.SeedSequence([0, epoch]))
        w, order, source = mix.epoch(rng)
        assert len(w) == len(mix) == 136 and sorted(order) == list(range(136))
        for b in range(0, 136, 16):
            counts += np.bincount(source[order[b : b + 16]], minlength=2)
        # each window comes from its own bank: the small one's positions are its own
        assert np.isin(w.future[source == 1][:, 0, 0], small.states[:, 0]).all()
    assert counts[1] / counts.sum() == pytest.approx(0.7, abs=0.01)
    again = mix.epoch(np.random.default_rng(np.random.SeedSequence([0, 2])))
    assert np.array_equal(again[0].history, w.history, equal_nan=True)
    assert dataset.allocate(136, np.array([0.3, 0.7])).tolist() == [41, 95]


def test_init_starts_from_the_weights_and_refuses_another_config(sets, tmp_path):
    train(sets["mmc"], tmp_path / "a", CFG, progress=False)
    frozen = TrainConfig(epochs=1, batch_size=16, threads=1, lr=0.0, lr_min=0.0)
    rec = train(
        sets["ops"], tmp_path / "b", frozen, progress=False, init=tmp_path / "a" / "model.pt"
    )
    start = torch.load(tmp_path / "a" / "model.pt", weights_only=False)["state_dict"]
    assert _same(start, _weights(tmp_path / "b"))  # lr 0: the weights stay those it started from
    assert rec["init"]["sha256"] == data.sha256_file(tmp_path / "a" / "model.pt")
    with pytest.raises(ConfigError, match=r"another model config \(rt\.K=25 \(this run: 2\)\)"):
        train(
            sets["ops"],
            tmp_path / "c",
            training.apply_overrides(CFG, ["rt.K=2"]),
            progress=False,
            init=tmp_path / "a" / "model.pt",
        )
    with pytest.raises(ConfigError, match="'rt' model; --init needs a 'lstm' one"):
        train(
            sets["ops"], tmp_path / "c", TrainConfig(model="lstm"), init=tmp_path / "a" / "model.pt"
        )
    assert not (tmp_path / "c").exists()


def test_resume_refuses_another_set_of_datasets(sets, tmp_path):
    run, both = tmp_path / "r", [sets["mmc"], sets["ops"]]
    train(both, run, CFG, progress=False, mix=[1, 1], stop_after_iterations=1)
    for other, mix, says in (
        ([sets["mmc"]], None, "was trained on 2 datasets"),
        ([sets["mmc"], sets["mmc2"]], [1, 1], "cannot resume on 2 datasets"),
        (both, [1, 2], r"mix \[0.5, 0.5\]"),
        (both, None, "mix proportional"),
    ):
        with pytest.raises(ConfigError, match=says):
            train(other, run, CFG, progress=False, mix=mix, resume=True)
    from export import checkpoint
    from export.model import RobotTrajectron

    checkpoint.save(tmp_path / "x.pt", RobotTrajectron(), "rt", {"record": {}})
    with pytest.raises(ConfigError, match="started from random weights"):
        train(both, run, CFG, progress=False, mix=[1, 1], resume=True, init=tmp_path / "x.pt")
    assert train(both, run, CFG, progress=False, mix=[2, 2], resume=True)["status"] == "finished"


def test_cli_mix_and_its_refusals(sets, tmp_path, capsys):
    argv = ["train", "--data", str(sets["mmc"]), "--data", str(sets["ops"]), "--mix", "1,3"]
    rest = ["--epochs", "1", "--batch-size", "16", "--threads", "1", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "r"), *rest]) == 0
    assert "finished after 1 epoch" in capsys.readouterr().out
    for bad, says in (
        (["--mix", "1"], "--mix: 1 weight for 2 datasets"),
        (["--data", str(sets["mmc"])], "the same dataset is given twice"),
    ):
        assert main([*argv[:5], *bad, "--out", str(tmp_path / "s"), *rest]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    with pytest.raises(SystemExit) as refused:  # argparse: usage and one error line
        main([*argv[:5], "--mix", "0,0", "--out", str(tmp_path / "s"), *rest])
    assert refused.value.code == 2 and "weights >= 0, not all 0" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("mix", ["1e308,1e308", "1e308,1e308,1e308", "inf,1", "nan,1", "1,-1"])
def test_cli_refuses_weights_whose_sum_is_not_finite_before_any_work(sets, tmp_path, mix, capsys):
    argv = ["train", "--data", str(sets["mmc"]), "--data", str(sets["ops"]), "--mix", mix]
    with pytest.raises(SystemExit) as refused:  # argparse: usage and one error line
        main([*argv, "--out", str(tmp_path / "s"), "--epochs", "1", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert refused.value.code == 2 and "Traceback" not in "\n".join(err)
    assert "argument --mix: expected comma-separated finite weights >= 0" in err[-1], err
    assert "with a finite sum" in err[-1] and repr(mix) in err[-1]
    assert not (tmp_path / "s").exists()


def test_train_refuses_weights_whose_sum_overflows_and_makes_no_run_directory(sets, tmp_path):
    with pytest.raises(ConfigError, match=r"--mix \[1e\+308, 1e\+308\]: .*a finite sum"):
        train([sets["mmc"], sets["ops"]], tmp_path / "s", CFG, progress=False, mix=[1e308, 1e308])
    assert not (tmp_path / "s").exists()
