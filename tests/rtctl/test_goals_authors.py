"""The grid goal map against a plain re-derivation of the authors' arithmetic (issue 14, defect 5).

The reference below is written from the formulas of RT_ws ``trajectron_node.py`` (the 1 cm
corner grid, the 8 cm corner lattice, the per-object score) and ``gmm3d.py`` (the covariance
rebuilt through ``cov01 / sigma_1*sigma_2`` with ``sigma`` the clamped variance, the
``L`` factor with its clamps, ``log_prob`` with ``- 0.5 * det``), in their units (metres × 15),
one point at a time where it matters: explicit inverse and determinant of the 3 × 3 covariance,
the 10,000 fine points stacked, torch's adaptive-average-pooling bins, the ±0.08 m masks. It
shares no code with ``rtctl.goals``. The crossing Gaussian is ours (the mixture over the decoded
modes, interpolated at the plane); the inputs here put each mode's first decoded step on the
plane, so the crossing Gaussian is that step's.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from rtctl.errors import ConfigError
from rtctl.goals import AUTHORS_GRID, GoalConfig, infer_goals

SCALE = 15.0  # the authors' units: metres x 15
H = 0.12  # our plane (theirs is 0.04 m; the plane height stays ours)


def torch_adaptive_bins(n: int, out: int) -> list[tuple[int, int]]:
    """torch's adaptive_avg_pool bin ``i``: [floor(i n / out), ceil((i + 1) n / out))."""
    return [(math.floor(i * n / out), math.ceil((i + 1) * n / out)) for i in range(out)]


def rebuilt_cov(cov: np.ndarray) -> np.ndarray:
    """gmm3d's from_log_pis_mus_cov_mats + the L of GMM3D.__init__ + L L^T, written out."""
    var = [max(cov[i, i], 1e-8) for i in range(3)]  # their "sigma_i" is the variance
    sd = [math.sqrt(v) for v in var]
    c01 = cov[0, 1] / var[0] * var[1]  # (cov01 / var0) * var1: the precedence bug
    c02 = cov[0, 2] / var[0] * var[2]
    c12 = cov[1, 2] / var[1] * var[2]
    omr2 = min(max(1 - c01**2, 1e-5), 1.0)
    omrs = min(max(1 - (c01**2 + c02**2 + c12**2) + 2 * c01 * c02 * c12, 1e-5), 1.0)
    L = np.array(
        [
            [sd[0], 0.0, 0.0],
            [sd[1] * c01, sd[1] * math.sqrt(omr2), 0.0],
            [
                sd[2] * c02,
                -sd[2] * (c01 * c02 - c12) / math.sqrt(omr2),
                sd[2] * math.sqrt(omrs) / math.sqrt(omr2),
            ],
        ]
    )
    return L @ L.T


def density3(points: np.ndarray, mu: np.ndarray, cov: np.ndarray, det_bug: bool) -> np.ndarray:
    """exp(log_prob) of one 3-D Gaussian at ``points (N, 3)``, by explicit inverse and det."""
    inv = np.linalg.inv(cov)
    det = np.linalg.det(cov)
    d = points - mu
    quad = np.einsum("ni,ij,nj->n", d, inv, d)
    norm = det if det_bug else math.log(det)  # the det bug: -det/2 in place of -log det/2
    return np.exp(-1.5 * math.log(2 * math.pi) - 0.5 * norm - 0.5 * quad)


def authors_scores(alphas, mus, covs, goals, det_bug: bool, corr_bug: bool) -> np.ndarray:
    """The authors' per-object scores for the mixture ``sum_c alpha_c N(mu_c, cov_c)`` [m]."""
    xs = np.arange(0, 1, 0.01)
    ys = np.arange(-0.5, 0.5, 0.01)
    assert xs.size == ys.size == 100
    fine = np.array([(x, y, H) for x in xs for y in ys]) * SCALE  # x-major, like meshgrid 'ij'
    dens = np.zeros(len(fine))
    for a, mu, cov in zip(alphas, mus, covs, strict=True):
        mu_u, cov_u = np.asarray(mu) * SCALE, np.asarray(cov) * SCALE**2
        if corr_bug:
            cov_u = rebuilt_cov(cov_u)
        dens += a * density3(fine, mu_u, cov_u, det_bug)
    grid = (dens + 1e-6).reshape(100, 100)
    bins = torch_adaptive_bins(100, 13)
    pooled = np.array([[grid[a:b, c:d].mean() for c, d in bins] for a, b in bins])
    prob = (pooled / pooled.sum()).reshape(-1)
    cxs = np.arange(0, 1, 0.08)
    cys = np.arange(-0.5, 0.5, 0.08)
    assert cxs.size == cys.size == 13
    lattice = np.array([(x, y, H) for x in cxs for y in cys]) * SCALE
    out = []
    for g in np.asarray(goals) * SCALE:
        score = 0.0
        near = []
        for k, p in enumerate(lattice):
            if abs(p[0] - g[0]) <= SCALE * 0.08 and abs(p[1] - g[1]) <= SCALE * 0.08:
                near.append((k, 1.0 / (math.dist(p, g) + 1e-6)))
        total = sum(w for _, w in near)
        for k, w in near:
            score += prob[k] * w / total
        out.append(score)
    return np.array(out)


def random_spd(rng, lo=0.01, hi=0.08) -> np.ndarray:
    """A covariance [m^2] with standard deviations in [lo, hi] and random correlations."""
    sd = rng.uniform(lo, hi, 3)
    A = rng.normal(size=(3, 3))
    corr = A @ A.T + 0.3 * np.eye(3)
    d = np.sqrt(np.diag(corr))
    return (corr / np.outer(d, d)) * np.outer(sd, sd)


def random_case(rng, S=None):
    """Modes whose first decoded step lies on the plane (so it is the crossing Gaussian)."""
    S = S or int(rng.integers(1, 4))
    alphas = rng.dirichlet(np.ones(S))
    mus = np.column_stack((rng.uniform(0.15, 0.85, S), rng.uniform(-0.35, 0.35, S), np.full(S, H)))
    covs = np.array([random_spd(rng) for _ in range(S)])
    origin = np.array([0.5, 0.0, H + 0.1])
    means = np.stack((mus, mus + [0.0, 0.0, -0.05]), 1)  # (S, 2, 3)
    step_covs = np.stack((covs, covs * 1.5), 1)  # (S, 2, 3, 3)
    goals = np.column_stack(
        (rng.uniform(0.05, 0.95, 4), rng.uniform(-0.45, 0.45, 4), rng.uniform(0.0, 0.08, 4))
    )
    return origin, alphas, means, step_covs, goals, mus, covs


@pytest.mark.parametrize("det_bug,corr_bug", list(itertools.product((False, True), (False, True))))
def test_authors_lattice_matches_a_plain_rederivation(det_bug, corr_bug):
    rng = np.random.default_rng(140 + 2 * det_bug + corr_bug)
    cfg = GoalConfig(
        method="grid", lattice="authors", compat_det_bug=det_bug, compat_corr_bug=corr_bug
    )
    for _ in range(50):
        origin, alphas, means, step_covs, goals, mus, covs = random_case(rng)
        est = infer_goals(origin, alphas, means, step_covs, goals, cfg)
        assert est.crossed.all()
        ref = authors_scores(alphas, mus, covs, goals, det_bug, corr_bug)
        np.testing.assert_allclose(est.probs, ref, rtol=1e-9, atol=1e-15)


def test_the_paper_configuration_is_the_authors_arithmetic():
    assert AUTHORS_GRID == GoalConfig(
        method="grid", lattice="authors", compat_det_bug=True, compat_corr_bug=True
    )
    rng = np.random.default_rng(7)
    for _ in range(5):
        origin, alphas, means, step_covs, goals, mus, covs = random_case(rng, S=1)
        est = infer_goals(origin, alphas, means, step_covs, goals, AUTHORS_GRID)
        ref = authors_scores(alphas, mus, covs, goals, True, True)
        np.testing.assert_allclose(est.probs, ref, rtol=1e-9, atol=1e-15)


def test_each_switch_and_the_lattice_change_the_scores():
    """So the comparison above could fail: every switch moves the scores by far more than its
    tolerance on the same inputs."""
    rng = np.random.default_rng(3)
    base = dict(method="grid", lattice="authors")
    moved = {"det": 0.0, "corr": 0.0, "lattice": 0.0}
    for _ in range(10):
        origin, alphas, means, step_covs, goals, *_ = random_case(rng, S=2)
        # goals near the mass, so no score is the floor alone
        goals[:2, :2] = means[:, 0, :2] + rng.normal(0, 0.03, (2, 2))

        def scores(case=(origin, alphas, means, step_covs, goals), **kw):
            return infer_goals(*case, GoalConfig(**kw)).probs

        plain = scores(**base)
        for name, other in (
            ("det", scores(**base, compat_det_bug=True)),
            ("corr", scores(**base, compat_corr_bug=True)),
            ("lattice", scores(method="grid")),
        ):
            moved[name] = max(moved[name], float(np.max(np.abs(other - plain) / plain)))
    assert all(v > 1e-3 for v in moved.values()), moved


# -- "centred" (ours) keeps today's numbers -------------------------------------------------
def centred_scores(alphas, mus, covs, goals) -> np.ndarray:
    """Our centred arithmetic, written out: 1 cm cell centres, metres, the pooled bins'
    centroids as the coarse points, ``1 / max(dist, 1e-6)``."""
    xs = (np.arange(100) + 0.5) * 0.01
    ys = -0.5 + (np.arange(100) + 0.5) * 0.01
    fine = np.array([(x, y, H) for x in xs for y in ys])
    dens = np.full(len(fine), 1e-6)
    for a, mu, cov in zip(alphas, mus, covs, strict=True):
        # the slice's x-y covariance carries + 1e-10 m^2 (ours, for a degenerate slice): the
        # same as adding it to the 3-D covariance's x and y variances
        reg = np.asarray(cov) + np.diag([1e-10, 1e-10, 0.0])
        dens += a * density3(fine, np.asarray(mu), reg, det_bug=False)
    grid = dens.reshape(100, 100)
    bins = torch_adaptive_bins(100, 13)
    pooled = np.array([[grid[a:b, c:d].mean() for c, d in bins] for a, b in bins])
    prob = pooled / pooled.sum()
    cx = np.array([xs[a:b].mean() for a, b in bins])
    cy = np.array([ys[a:b].mean() for a, b in bins])
    out = []
    for g in np.asarray(goals):
        ix = [i for i in range(13) if abs(cx[i] - g[0]) <= 0.08]
        iy = [j for j in range(13) if abs(cy[j] - g[1]) <= 0.08]
        w = {(i, j): 1 / max(math.dist((cx[i], cy[j], H), g), 1e-6) for i in ix for j in iy}
        total = sum(w.values())
        out.append(sum(prob[i, j] * v / total for (i, j), v in w.items()))
    return np.array(out)


def test_centred_lattice_is_our_arithmetic():
    rng = np.random.default_rng(11)
    for _ in range(10):
        origin, alphas, means, step_covs, goals, mus, covs = random_case(rng)
        est = infer_goals(origin, alphas, means, step_covs, goals, GoalConfig(method="grid"))
        np.testing.assert_allclose(est.probs, centred_scores(alphas, mus, covs, goals), rtol=1e-9)


def test_centred_lattice_keeps_the_pinned_values():
    """Values taken from the grid map before the lattice and bug switches existed (commit
    966c7f3); the defaults must reproduce them (the HIL lockstep digests pin whole runs)."""
    origin = np.array([0.3, 0.0, 0.4])
    means = np.array([[[0.45, 0.05, 0.2], [0.55, 0.08, 0.1]], [[0.4, -0.1, 0.2], [0.5, -0.2, 0.1]]])
    covs = np.stack(
        [
            np.stack([np.diag([4e-4, 3e-4, 2e-4]), np.diag([9e-4, 6e-4, 4e-4])]),
            np.stack([np.full((3, 3), 1e-4) + np.eye(3) * 2e-4] * 2),
        ]
    )
    goals = np.array([[0.6, 0.037, 0.03], [0.587, -0.128, 0.03], [0.45, 0.15, 0.03]])
    est = infer_goals(origin, np.array([0.7, 0.3]), means, covs, goals, GoalConfig(method="grid"))
    pinned = [0.06598399491264333, 6.096361801771942e-05, 0.05439716075288147]
    np.testing.assert_allclose(est.probs, pinned, rtol=1e-12)


# -- validation ----------------------------------------------------------------------------
def test_bad_lattice_and_switches_are_rejected():
    with pytest.raises(ConfigError, match=r"GoalConfig.lattice='corner'.*'centred' or 'authors'"):
        GoalConfig(method="grid", lattice="corner")
    with pytest.raises(ConfigError, match=r"GoalConfig.compat_det_bug=1; expected True or False"):
        GoalConfig(method="grid", compat_det_bug=1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"GoalConfig.compat_corr_bug='yes'"):
        GoalConfig(method="grid", compat_corr_bug="yes")  # type: ignore[arg-type]
    for kw in ({"lattice": "authors"}, {"compat_det_bug": True}, {"compat_corr_bug": True}):
        name = next(iter(kw))
        with pytest.raises(ConfigError, match=rf"GoalConfig.{name}=.* with method='analytic'"):
            GoalConfig(**kw)  # type: ignore[arg-type]
    assert GoalConfig().lattice == "centred"
    assert not GoalConfig().compat_det_bug and not GoalConfig().compat_corr_bug
