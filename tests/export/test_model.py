"""RT model pieces: covariance factor, likelihood, masked encoder, metrics, training."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from export import checkpoint  # noqa: E402
from export.losses import LossConfig, rt_loss  # noqa: E402
from export.model import (  # noqa: E402
    RobotTrajectron,
    cholesky_factor,
    gaussian_log_prob,
)
from export.train import TrainConfig, train  # noqa: E402
from export.windows import ade_fde  # noqa: E402
from rtctl import data  # noqa: E402
from rtctl.errors import ConfigError  # noqa: E402


def test_cholesky_factor_reproduces_sigma():
    g = torch.Generator().manual_seed(0)
    for _ in range(50):
        ls = torch.randn(3, generator=g) * 0.5
        # a valid correlation matrix, via a random factor
        A = torch.randn(3, 3, generator=g, dtype=torch.float64)
        C = A @ A.T + 0.1 * torch.eye(3, dtype=torch.float64)
        d = torch.sqrt(torch.diag(C))
        R = C / d[:, None] / d[None]
        corr = torch.stack((R[0, 1], R[0, 2], R[1, 2])).float()
        L = cholesky_factor(ls, corr).double()
        s = torch.exp(ls).double()
        sigma = R * s[:, None] * s[None]
        torch.testing.assert_close(L @ L.T, sigma, atol=1e-5, rtol=1e-4)
        assert torch.all(torch.diagonal(L) > 0)


def test_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(1)
    L = cholesky_factor(torch.randn(5, 3, generator=g), torch.tanh(torch.randn(5, 3, generator=g)))
    mu, y = torch.randn(5, 3, generator=g), torch.randn(5, 3, generator=g)
    ref = torch.distributions.MultivariateNormal(mu, scale_tril=L).log_prob(y)
    torch.testing.assert_close(gaussian_log_prob(y, mu, L), ref, atol=1e-4, rtol=1e-5)
    bug = gaussian_log_prob(y, mu, L, compat_det_bug=True)
    assert not torch.allclose(bug, ref)


def test_mixture_loglik_is_a_direct_sum():
    g = torch.Generator().manual_seed(2)
    K = 4
    L = cholesky_factor(torch.randn(K, 3, generator=g), torch.tanh(torch.randn(K, 3, generator=g)))
    mu, y = torch.randn(K, 3, generator=g), torch.randn(3, generator=g)
    w = torch.softmax(torch.randn(K, generator=g), 0)
    direct = torch.log(
        sum(
            w[k] * torch.distributions.MultivariateNormal(mu[k], scale_tril=L[k]).log_prob(y).exp()
            for k in range(K)
        )
    )
    ours = torch.logsumexp(torch.log(w) + gaussian_log_prob(y[None], mu, L), 0)
    torch.testing.assert_close(ours, direct, atol=1e-5, rtol=1e-5)


def test_ade_fde_hand_example():
    future = np.zeros((1, 12, 3))
    pred = np.zeros((1, 12, 3))
    pred[0, :, 0] = np.arange(1, 13) * 0.01  # error grows 1 cm per step
    ade, fde = ade_fde(pred, future)
    assert ade == pytest.approx(0.065) and fde == pytest.approx(0.12)
    both = np.stack((pred, np.zeros_like(pred)), 1)  # best of 2: the perfect one
    assert ade_fde(both, future) == (0.0, 0.0)


def test_masked_encoder_equals_running_on_valid_frames_only():
    torch.manual_seed(0)
    m = RobotTrajectron().eval()
    x = torch.randn(1, 8, 9)
    mask = torch.tensor([[0, 0, 0, 1, 1, 1, 1, 1]], dtype=torch.float32)
    h_masked = m.encode(x * mask[..., None], mask)
    h = torch.zeros(1, 32)
    c = torch.zeros(1, 32)
    for k in range(3, 8):
        h, c = m.hist_cell(x[:, k], (h, c))
    torch.testing.assert_close(h_masked, h)


def tiny_dataset(tmp_path):
    from datagen.reaching import GeneratorConfig, generate

    generate(
        GeneratorConfig(n=24, shard_size=12, seed=4), tmp_path / "d", workers=1, progress=False
    )
    return tmp_path / "d"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pytest.importorskip("pybullet")
    return tiny_dataset(tmp_path_factory.mktemp("tiny"))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["rt", "lstm", "mlp"])
def test_a_few_iterations_reduce_the_loss(tiny, kind):
    from export.dataset import sample_windows, sequence_bank
    from export.train import _build, batch_loss

    ts = data.load(tiny)
    bank = sequence_bank(ts)
    w = sample_windows(bank, np.random.default_rng(0))
    h, f = (
        torch.from_numpy(w.history.astype(np.float32)),
        torch.from_numpy(w.future.astype(np.float32)),
    )
    torch.manual_seed(0)
    cfg = TrainConfig(model=kind)
    model = _build(cfg)
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    losses = []
    for it in range(1, 41):
        loss, _ = batch_loss(model, kind, h, f, it, cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-5:]) < np.mean(losses[:5])


def test_resume_ends_identical_to_an_uninterrupted_run(tiny, tmp_path):
    cfg = TrainConfig(epochs=2, batch_size=16, threads=1)
    a = train(tiny, tmp_path / "a", cfg, progress=False)
    b = train(tiny, tmp_path / "b", cfg, progress=False, stop_after_iterations=3)
    assert b["status"] == "stopped"
    b = train(tiny, tmp_path / "b", cfg, progress=False, resume=True)

    def results(rec):  # everything but the wall time
        return [{k: v for k, v in e.items() if k != "wall_s"} for e in rec["epochs"]]

    assert b["status"] == "finished" and results(a) == results(b)
    sa = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["model"]
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    with pytest.raises(ConfigError, match="already holds a run"):
        train(tiny, tmp_path / "a", cfg, progress=False)
    model, blob = checkpoint.load(tmp_path / "a" / "model.pt")
    assert blob["features"]["dt_s"] == 0.1 and blob["record"]["data"]["trajectories"] == 24


def test_checkpoint_of_wrong_kind_or_version(tmp_path):
    torch.save({"hello": 1}, tmp_path / "x.pt")
    with pytest.raises(ConfigError, match="not an rtctl predictor checkpoint"):
        checkpoint.load(tmp_path / "x.pt")
    torch.save({"kind": checkpoint.KIND, "version": 99}, tmp_path / "v.pt")
    with pytest.raises(ConfigError, match="version 99"):
        checkpoint.load(tmp_path / "v.pt")
    (tmp_path / "n.pt").write_text("not torch")
    with pytest.raises(ConfigError, match="not a PyTorch checkpoint"):
        checkpoint.load(tmp_path / "n.pt")


def test_loss_switches_change_the_loss():
    torch.manual_seed(0)
    m = RobotTrajectron()
    h = torch.randn(8, 8, 9) * 0.05
    f = h[:, -1:, :3] + torch.cumsum(torch.full((8, 12, 3), 0.01), 1)
    torch.manual_seed(1)
    a, ta = rt_loss(m, h, f, 10, LossConfig())
    torch.manual_seed(1)
    b, tb = rt_loss(m, h, f, 10, LossConfig(use_mi=False, use_wta_mse=False))
    assert "mse" in ta and "mse" not in tb and a.item() != b.item()


def test_exponential_baseline_is_fitted_and_scored_with_a_gaussian(tiny, tmp_path):
    from export.evaluate import evaluate

    rec = train(tiny, tmp_path / "exp", TrainConfig(model="exp"), progress=False)
    k = rec["best"]["k_per_s"]
    assert 0.05 <= k <= 10 and rec["status"] == "finished"
    model, blob = checkpoint.load(tmp_path / "exp" / "model.pt")
    assert float(model.k) == pytest.approx(k, abs=1e-4)  # the record rounds to 4 places
    assert np.asarray(blob["residual_cov"]).shape == (12, 3, 3)
    res = evaluate([tmp_path / "exp" / "model.pt"], tiny)
    m = res["protocols"]["t8"]["models"][str(tmp_path / "exp" / "model.pt")]
    cv = res["protocols"]["t8"]["baselines"]["constant_velocity"]
    assert m["most_likely"]["ade_mm"] < cv["ade_mm"]  # a fitted decay beats constant velocity
    assert np.isfinite(m["nll_nats_per_step"])


@pytest.mark.parametrize("item", ["rt.history=10", "rt.horizon=20", "rt.dt=0.05"])
def test_settings_that_contradict_the_model_facts_are_refused(item):
    """The windows and the runtime use rtctl.features; a config that says otherwise would
    export metadata describing a model it is not."""
    from export.train import apply_overrides

    field = item.split("=")[0].split(".")[1]
    with pytest.raises(ConfigError, match=rf"RTConfig\.{field}=.*model facts"):
        apply_overrides(TrainConfig(), [item])
    assert apply_overrides(TrainConfig(), ["rt.K=10"]).rt.K == 10


def test_the_ade_term_is_the_most_likely_paths_own_ade_in_model_units():
    torch.manual_seed(0)
    m = RobotTrajectron().eval()  # no dropout: the term's decode is the prediction's
    h = torch.randn(8, 8, 9) * 0.05
    f = h[:, -1:, :3] + torch.cumsum(torch.full((8, 12, 3), 0.01), 1)
    _, terms = rt_loss(m, h, f, 10, LossConfig(ml_ade=2.0))
    pos = m.predict(h, mode="ml")["pos"][:, 0]
    want = torch.linalg.norm(pos - f, dim=-1).mean().item() * m.cfg.scale
    assert terms["ml_ade"] == pytest.approx(want, rel=1e-4)
    # the term is weighted into the loss
    torch.manual_seed(1)
    a, _ = rt_loss(m, h, f, 10, LossConfig(ml_ade=2.0))
    torch.manual_seed(1)
    b, _ = rt_loss(m, h, f, 10, LossConfig())
    assert a.item() - b.item() == pytest.approx(2.0 * want, rel=1e-3)


def test_the_ade_term_pulls_a_split_future_to_its_likelier_branch():
    """Two futures from one history, 3 : 1: the squared error is least at their mean, the ADE
    at the likelier one (the geometric median of two points), which is what the ADE is judged on."""
    from export.losses import future_velocity_units

    h = torch.zeros(4, 8, 9)
    ahead = torch.cumsum(torch.full((12, 3), 0.0), 0)
    ahead[:, 0] = torch.arange(1, 13) * 0.01
    turn = ahead.clone()
    turn[:, 1] = torch.arange(1, 13) * 0.01
    f = torch.stack((ahead, ahead, ahead, turn))
    y = future_velocity_units(f, h, 15.0, 0.1)

    def fit(loss: str) -> torch.Tensor:
        a = torch.zeros(12, 3, requires_grad=True)
        opt = torch.optim.Adam([a], lr=0.05)
        for _ in range(800):
            err = torch.cumsum(a[None] - y, 1) * 0.1
            if loss == "ade":
                v = torch.sqrt((err**2).sum(-1) + 1e-12).mean()
            else:
                v = (err**2).sum(-1).mean()
            opt.zero_grad()
            v.backward()
            opt.step()
        return (torch.cumsum(a, 0) * 0.1 / 15.0).detach()

    np.testing.assert_allclose(fit("ade")[:, 1], 0.0, atol=2e-3)  # keeps going
    np.testing.assert_allclose(fit("mse")[:, 1], turn[:, 1] / 4, atol=2e-3)  # hedges
