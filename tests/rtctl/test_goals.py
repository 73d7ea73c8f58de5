"""Table-plane goal inference: analytic slice vs Monte Carlo, normalisation, aiming, no-crossing."""

import numpy as np
import pytest

from rtctl.goals import GoalConfig, _slice, infer_goals

CUBES = np.array(
    [[0.603, 0.037, 0.03], [0.587, -0.128, 0.03], [0.45, 0.15, 0.03], [0.5, -0.3, 0.03]]
)


def random_cov(rng, scale):
    A = rng.normal(size=(3, 3)) * scale
    return A @ A.T + np.eye(3) * scale**2 * 0.1


def line(start, end, T=12):
    """Means (T, 3) from just after ``start`` to ``end``, with covariances growing along it."""
    s = np.linspace(0, 1, T + 1)[1:, None]
    return np.asarray(start) + s * (np.asarray(end) - np.asarray(start))


@pytest.mark.slow
def test_analytic_slice_matches_monte_carlo_conditioning():
    rng = np.random.default_rng(0)
    h = 0.12
    for _ in range(5):
        mu = np.array([rng.uniform(0.4, 0.7), rng.uniform(-0.2, 0.2), h + rng.normal(0, 0.01)])
        cov = random_cov(rng, 0.03)
        m, C = _slice(mu[None], cov[None], h)
        x = rng.multivariate_normal(mu, cov, size=2_000_000)
        keep = x[np.abs(x[:, 2] - h) < 0.001][:, :2]
        assert len(keep) > 5000
        se = np.sqrt(np.diag(C[0]) / len(keep))
        assert np.all(np.abs(keep.mean(0) - m[0]) < 5 * se + 2e-4)
        assert np.allclose(np.cov(keep.T), C[0], rtol=0.05, atol=2e-6)


@pytest.mark.slow
def test_footprint_mass_matches_monte_carlo():
    rng = np.random.default_rng(1)
    h = 0.12
    cfg = GoalConfig(plane_height=h)
    for _ in range(4):
        target = CUBES[rng.integers(4)] + [rng.normal(0, 0.02), rng.normal(0, 0.02), 0]
        means = line((0.3, 0.0, 0.4), (target[0], target[1], h), T=12)[None]
        cov = random_cov(rng, 0.03)
        covs = np.broadcast_to(cov, (1, 12, 3, 3)).copy()
        est = infer_goals((0.3, 0.0, 0.4), np.ones(1), means, covs, CUBES, cfg)
        # Monte Carlo: x-y of N(mu, cov) given z = h, counted on each square footprint
        x = rng.multivariate_normal(means[0, -1], cov, size=3_000_000)
        xy = x[np.abs(x[:, 2] - h) < 0.001][:, :2]
        inside = (np.abs(xy[:, None, :] - CUBES[None, :, :2]) <= 0.04).all(-1).mean(0)
        assert np.allclose(est.raw, inside, atol=0.01), (est.raw, inside)


def test_probabilities_sum_to_one_and_the_aimed_cube_wins():
    rng = np.random.default_rng(2)
    cfg = GoalConfig()
    for i, cube in enumerate(CUBES):
        start = (0.35, 0.0, 0.45)
        means = np.stack([line(start, (cube[0], cube[1], 0.08), T=20) for _ in range(3)])
        means += rng.normal(0, 0.003, means.shape)
        covs = np.einsum("t,ij->tij", np.linspace(1e-5, 4e-4, 20), np.eye(3))
        covs = np.broadcast_to(covs, (3, 20, 3, 3))
        est = infer_goals(start, np.array([0.5, 0.3, 0.2]), means, covs, CUBES, cfg)
        assert abs(est.probs.sum() - 1) < 1e-12 and est.best == i
        assert 0 <= est.none <= 1 and abs(est.raw.sum() + est.none - 1) < 1e-9
        assert est.crossed.all() and np.all(est.crossing_time > 0)
        grid = infer_goals(
            start, np.array([0.5, 0.3, 0.2]), means, covs, CUBES, GoalConfig(method="grid")
        )
        assert grid.best == i


def test_crossing_is_interpolated_between_the_bracketing_steps():
    means = np.array([[[0.5, 0.0, 0.2], [0.5, 0.1, 0.1], [0.5, 0.2, 0.0]]])
    covs = np.broadcast_to(np.eye(3) * 1e-4, (1, 3, 3, 3))
    est = infer_goals(
        (0.5, -0.1, 0.3), np.ones(1), means, covs, CUBES, GoalConfig(plane_height=0.12)
    )
    # z goes 0.2 -> 0.1 between steps 1 and 2: crossing at 80 % of the way, y = 0.08
    assert np.allclose(est.crossing_mean[0], (0.5, 0.08))
    assert np.isclose(est.crossing_time[0], 0.18)


def test_short_decodes_extrapolate_and_rising_modes_never_cross():
    cfg = GoalConfig(plane_height=0.12, max_extrapolation_s=1.0)
    covs = np.broadcast_to(np.eye(3) * 1e-4, (2, 3, 3, 3))
    down = [[0.5, 0.0, 0.30], [0.5, 0.0, 0.28], [0.5, 0.0, 0.26]]  # 0.02 m/step: 7 more steps
    up = [[0.5, 0.0, 0.30], [0.5, 0.0, 0.31], [0.5, 0.0, 0.32]]
    est = infer_goals(
        (0.5, 0.0, 0.32), np.array([0.5, 0.5]), np.array([down, up]), covs, CUBES, cfg
    )
    assert est.crossed.tolist() == [True, False]
    assert np.isclose(est.crossing_time[0], 1.0)
    assert np.isnan(est.crossing_time[1])
    too_far = GoalConfig(plane_height=0.12, max_extrapolation_s=0.5)
    est = infer_goals((0.5, 0.0, 0.32), np.ones(1), np.array([down]), covs[:1], CUBES, too_far)
    assert not est.crossed.any() and est.fallback and est.none == 1.0
    assert abs(est.probs.sum() - 1) < 1e-12 and np.isfinite(est.probs).all()


def test_bad_goals_and_config():
    from rtctl.errors import ConfigError, PredictorInputError

    means = np.zeros((1, 2, 3))
    covs = np.broadcast_to(np.eye(3), (1, 2, 3, 3))
    with pytest.raises(PredictorInputError, match="goals"):
        infer_goals(np.zeros(3), np.ones(1), means, covs, np.zeros((0, 3)))
    with pytest.raises(ConfigError, match="method"):
        GoalConfig(method="magic")


def test_goals_on_a_real_prediction(rt_onnx):
    from rtctl.goals import goals_from_prediction
    from rtctl.predictor import Predictor

    p = Predictor(rt_onnx)
    out = p.predict(line((0.3, 0.0, 0.5), (0.6, 0.04, 0.2), T=10))
    est = goals_from_prediction(out, CUBES)
    assert est.probs.shape == (4,) and abs(est.probs.sum() - 1) < 1e-9
    assert est.crossed.shape == (p.K,)


def test_fuse_step_accumulates_forgets_and_survives_a_veto():
    from rtctl.goals import fuse_step

    b = np.zeros(3)
    for _ in range(5):  # steady evidence for goal 0 sharpens the belief
        b, p = fuse_step(b, np.array([0.6, 0.3, 0.1]), 0.7)
    assert p.argmax() == 0 and p[0] > 0.6 and abs(p.sum() - 1) < 1e-12
    b2, p2 = fuse_step(b, np.array([0.0, 1.0, 0.0]), 0.7)  # one confident contrary map
    assert p2[0] > 1e-3  # the outlier mass keeps goal 0 alive
    for _ in range(10):  # a lasting change of intent wins (forgetting)
        b2, p2 = fuse_step(b2, np.array([0.0, 1.0, 0.0]), 0.7)
    assert p2.argmax() == 1
    _, flat = fuse_step(b, np.zeros(3), 0.7)  # no information: the argmax is kept
    assert flat.argmax() == 0
    _, once = fuse_step(np.zeros(3), np.array([2.0, 1.0, 1.0]), 0.0)  # lam 0: this map only
    np.testing.assert_allclose(once, (np.array([0.5, 0.25, 0.25]) + 0.01) / 1.03)


@pytest.mark.parametrize("method", ["grid", "analytic"])
def test_a_hand_already_below_the_plane_scores_the_object_under_it(method):
    """Issue 14, defect 2: with the grasp point at or below the plane the crossing was the
    present position with zero covariance, so the grid map tied every object."""
    goals = np.array(
        [[0.60, 0.04, 0.03], [0.59, -0.13, 0.03], [0.41, -0.13, 0.03], [0.41, 0.04, 0.03]]
    )
    origin = np.array([0.415, -0.125, 0.10])  # above cube 2, under the 0.12 m plane
    T = 12
    steps = np.arange(1, T + 1)[:, None] * np.array([0.0, 0.0, -0.004])
    means = (origin + steps)[None]
    covs = (np.eye(3) * (0.01**2) * np.arange(1, T + 1)[:, None, None])[None]
    est = infer_goals(origin, np.ones(1), means, covs, goals, GoalConfig(method=method))
    assert est.best == 2
    assert est.probs[2] > 2 * np.delete(est.probs, 2).max()
    assert est.crossing_time[0] == 0.0


class _FakePrediction:
    """The fields goals_from_prediction reads, from random descending modes."""

    def __init__(self, rng, S):
        self.mode_probs = rng.dirichlet(np.ones(25))
        self.mode_index = rng.choice(25, S, replace=False)
        self.origin = np.array([0.3 + 0.3 * rng.random(), 0.4 * rng.random() - 0.2, 0.35])
        v = rng.normal([0.01, 0.0, -0.02], [0.01, 0.01, 0.015], (S, 1, 3))
        self.extended_means = self.origin + np.cumsum(np.repeat(v, 30, 1), 1)
        L = rng.normal(0.0, 0.01, (S, 30, 3, 3))
        self.extended_covs = np.cumsum(L @ np.swapaxes(L, -1, -2) + 1e-6 * np.eye(3), 1)


@pytest.mark.parametrize(
    "cfg",
    [
        GoalConfig(method="grid"),
        GoalConfig(method="grid", lattice="authors", compat_det_bug=True, compat_corr_bug=True),
        GoalConfig(method="analytic"),
    ],
    ids=["grid", "authors", "analytic"],
)
def test_goal_job_in_parts_is_the_one_call_inference_bit_for_bit(cfg):
    from rtctl.goals import GoalJob, goal_parts, goals_from_prediction

    rng = np.random.default_rng(3)
    goals = np.array([(0.6, 0.04, 0.03), (0.59, -0.13, 0.03), (0.41, -0.13, 0.03)])
    for trial in range(12):
        pred = _FakePrediction(rng, S=1 + trial % 3)
        want = goals_from_prediction(pred, goals, cfg)
        for rows in (1, 7, 10, 100):
            job = GoalJob(pred, goals, cfg, rows)
            assert job.parts == goal_parts(cfg.method, rows)
            got, calls = None, 0
            while got is None:
                got = job.advance()
                calls += 1
            assert calls == job.parts
            for f in ("probs", "raw", "crossing_cov", "crossing_mean", "crossing_time", "weights"):
                assert (
                    np.asarray(getattr(got, f)).tobytes() == np.asarray(getattr(want, f)).tobytes()
                ), (trial, rows, f)
            with pytest.raises(Exception, match="already finished"):
                job.advance()
