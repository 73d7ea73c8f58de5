"""A model of K latent classes grows into one of more (``--init`` with a larger ``rt.K``): the
grown model's most-likely prediction is the original's until training moves it, the new classes
are copies that training can tell apart, and shrinking is refused."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from export import checkpoint  # noqa: E402
from export.losses import LossConfig  # noqa: E402
from export.model import RobotTrajectron, RTConfig  # noqa: E402
from export.train import TrainConfig, train  # noqa: E402
from export.windows import chunk_windows  # noqa: E402
from rtctl import data  # noqa: E402
from rtctl.errors import ConfigError  # noqa: E402
from tests.export.opdata_sets import axis_moves, operator_trials, with_cubes  # noqa: E402

BASE = dict(absolute_position=True, user_input=True, goal_input=True)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A K = 1 model trained one epoch on axis moves (its weights away from the init)."""
    d = tmp_path_factory.mktemp("grow")
    ts = with_cubes(axis_moves(operator_trials()), [[0.1, 0.05, 0.0]])
    data.write_npz(d / "ops.npz", ts)
    cfg = TrainConfig(epochs=1, batch_size=16, threads=1, rt=RTConfig(K=1, **BASE))
    train(d / "ops.npz", d / "k1", cfg, progress=False)
    return d, ts


def _history(ts) -> torch.Tensor:
    return torch.from_numpy(chunk_windows(ts).history.astype(np.float32))


@pytest.mark.parametrize("k", [2, 3])
def test_a_grown_latent_predicts_what_the_original_did(trained, k):
    d, ts = trained
    a, _ = checkpoint.load(d / "k1" / "model.pt")
    cfg = RTConfig(K=k, **BASE)
    init = checkpoint.read_init(d / "k1" / "model.pt", "rt", cfg.to_dict())
    assert init["widened"] == [f"rt.K: 1 -> {k}, each new class a copy of class 0"]
    b = RobotTrajectron(cfg)
    checkpoint.load_grown(b, init["state_dict"])
    b.eval()
    h = _history(ts)
    ml_a, ml_b = a.predict(h)["pos"], b.predict(h)["pos"]
    assert torch.equal(ml_a, ml_b)  # the prior's logits are copies: the argmax stays class 0
    modes = b.predict(h, mode="modes")
    np.testing.assert_allclose(modes["prob"].numpy(), 1.0 / k, atol=1e-6)
    # the copies differ, a little: training can tell them apart
    gap = (modes["pos"][:, 1:] - modes["pos"][:, :1]).abs().max().item()
    assert 0 < gap < 1e-3
    # the same weights again: the jitter is seeded
    again = checkpoint.read_init(d / "k1" / "model.pt", "rt", cfg.to_dict())["state_dict"]
    for name in checkpoint.LATENT_COLUMNS:
        assert torch.equal(again[name], init["state_dict"][name])


def _mode_gap(path, history: torch.Tensor) -> float:
    """The largest distance [m] between the two classes' mean paths."""
    b, _ = checkpoint.load(path)
    return b.predict(history, mode="modes")["pos"].diff(dim=1).abs().max().item()


def test_training_a_grown_latent_separates_its_classes(trained, tmp_path):
    """The copies start a jitter apart; training (a free-bits KL, so the latent may carry the
    future) pulls them apart, where a run that learns nothing (lr 0) leaves them as grown."""
    d, ts = trained
    h = _history(ts)
    gaps = {}
    for lr in (0.0, 3e-3):
        cfg = TrainConfig(
            epochs=6,
            batch_size=16,
            threads=1,
            lr=lr,
            lr_min=min(lr, 1e-5),
            rt=RTConfig(K=2, **BASE),
            loss=LossConfig(beta_max=1.0),
        )
        out = tmp_path / f"lr{lr}"
        rec = train(d / "ops.npz", out, cfg, progress=False, init=d / "k1" / "model.pt")
        assert rec["init"]["widened"] == ["rt.K: 1 -> 2, each new class a copy of class 0"]
        gaps[lr] = _mode_gap(out / "model.pt", h)
    assert 0 < gaps[0.0] < 1e-4
    assert gaps[3e-3] > 5 * gaps[0.0]


def test_a_latent_does_not_shrink(trained):
    d, _ = trained
    d2 = d / "k2src"
    cfg = TrainConfig(epochs=1, batch_size=16, threads=1, rt=RTConfig(K=2, **BASE))
    train(d / "ops.npz", d2, cfg, progress=False)
    with pytest.raises(ConfigError, match=r"rt\.K=2 \(this run: 1\)"):
        checkpoint.read_init(d2 / "model.pt", "rt", RTConfig(K=1, **BASE).to_dict())
