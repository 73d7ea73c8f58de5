"""Table-plane goal inference: which object is the hand going to? (docs/sources.md#goals)

Each decoded latent mode ``c`` (weight ``alpha_c`` = p(z=c|x), renormalised over the decoded
modes) is a sequence of 3-D position Gaussians ``N(mu_t, Sigma_t)``. :func:`infer_goals`

1. finds where the mode's mean first goes below the plane ``z = plane_height`` (the present
   position counts as step 0), interpolating mean and covariance linearly between the two
   bracketing steps; when the decoded steps never get there, it extends the last step's mean
   velocity linearly, up to ``max_extrapolation_s``, if the mode is descending; otherwise the mode
   "does not cross" and its weight goes to ``none``;
2. slices the Gaussian at the plane analytically: the x-y conditional given ``z = h``,
   ``mu_xy + S_xz S_zz^-1 (h - mu_z)``, ``S_xy - S_xz S_zz^-1 S_zx`` (at an interpolated crossing
   ``mu_z = h``, so the mean is the x-y mean, and the covariance shrinks by what z explains);
3. integrates that 2-D Gaussian over each object's square footprint (half-size
   ``footprint_half``) by 4 × 4 Gauss-Legendre quadrature, exact to ~1e-4 for Gaussians no
   narrower than a quarter of the footprint.

``raw[i] = sum_c alpha_c * mass_ci`` is the probability under the mixture that the hand crosses
the plane on object ``i``; ``none = 1 - sum_i raw[i]`` (no crossing, or off every object);
``probs = raw / sum(raw)``. When the mixture puts (numerically) no mass on any object,
``probs`` falls back to the normalised crossing densities at the object centres, so the ranking
still points at the nearest object (``fallback`` is then True).

Choice of plane: the generator's reaches stop 5 cm behind the cube centre along the approach, so
trajectories end 8–13 cm above the table (median 0.109 m) and never reach it. A plane at the
table would make every mode extrapolate; the default 0.12 m sits just above the median end
height, where most reaches still cross with real decoder output. The spec's weight
``alpha_c N(h; mu_z, S_zz)`` is not used: at an interpolated crossing it only rescales each mode
by ``1/sqrt(S_zz)``, which says nothing about where the hand crosses.

``method="grid"`` builds the authors' kind of map from the same crossing Gaussians: the 3-D
mixture density ``sum_c alpha_c N3(x, y, h)`` on a 100 × 100 grid at the plane over
x in [0, 1), y in [-0.5, 0.5), + 1e-6, adaptive-average-pooled to 13 × 13 cells, normalised to
sum 1; each object scores the inverse-3-D-distance-weighted sum of the pooled cells at the
coarse points within ±8 cm of it in x and y; no normalisation over objects (``probs`` are the
raw scores, ``raw`` the same, ``none`` NaN). Two lattices (``GoalConfig.lattice``):

- ``"centred"`` (default; ours): the fine grid on the 1 cm cells' centres, the coarse points at
  the pooled bins' centroids, everything in metres (the floor 1e-6 is per m^3, the weights
  ``1 / max(dist, 1e-6)``). It is not the authors' arithmetic: their fine grid is 5 mm off
  (corners) and their coarse points up to 4 cm off, which changes the most likely of 4 random
  objects in 2 % (Gaussian aimed near an object) to 17 % (anywhere) of one-Gaussian maps.
- ``"authors"``: their arithmetic (RT_ws ``trajectron_node.py``): the fine grid on the corners
  ``arange(0, 1, 0.01) × arange(-0.5, 0.5, 0.01)``, the coarse points on the corner lattice
  ``arange(0, 1, 0.08) × arange(-0.5, 0.5, 0.08)`` (13 × 13; the corner of each 8 cm step, not
  the pooled bins' centroids; the same pooling bins), all in their units, metres × 15: the
  Gaussians are scaled, the 1e-6 floor is added to densities per unit^3, the window is
  ±15 × 0.08, the weights are ``1 / (dist + 1e-6)`` in units.

The authors' two Gaussian bugs are switches, off by default (spec §7.1, §7.2), applied in the
lattice's units: ``compat_det_bug`` uses ``-det(S)/2`` in place of ``-log det(S)/2`` in the
log-density; ``compat_corr_bug`` first rebuilds each covariance as their
``GMM3D.from_log_pis_mus_cov_mats`` does (``rho_ij = S_ij / v_i * v_j`` on the variances
``v``, the clamps of ``1 - rho^2`` terms to [1e-5, 1], ``L L^T``). :data:`AUTHORS_GRID` (the
paper's configuration) turns on both with ``lattice="authors"``. What stays ours in every grid
variant: the crossing (above: the mixture over the decoded modes, interpolated at the plane;
the authors decode only the most likely mode until its mean falls below the plane and blend
its last two steps with softmax weights, then evaluate that one final Gaussian) and the plane
height (``plane_height``, theirs 0.04 m). The switches are rejected with ``method="analytic"``.
"""

from __future__ import annotations

import functools
from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from rtctl.errors import ConfigError, PredictorInputError
from rtctl.features import MODEL_DT
from rtctl.goal_grid import _NX, AUTHORS_SCALE, _grid, _idw_weights, _slice

__all__ = [
    "AUTHORS_GRID",
    "AUTHORS_SCALE",
    "GoalConfig",
    "GoalEstimate",
    "GoalJob",
    "fuse_step",
    "goal_parts",
    "goals_from_prediction",
    "infer_goals",
    "prepare",
]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


@dataclass(frozen=True)
class GoalConfig:
    """Goal-inference settings.

    Attributes:
        plane_height: ``h_tab`` [m], base frame.
        footprint_half: half-size [m] of each object's square footprint on the plane.
        max_extrapolation_s: longest linear extension [s] past the last decoded step.
        method: ``"analytic"`` (default) or ``"grid"`` (the authors' kind of map).
        lattice: with ``method="grid"``, ``"centred"`` (ours: cell centres, pooled-bin
            centroids, metres) or ``"authors"`` (their corner grids, metres x 15).
        compat_det_bug: with ``method="grid"``, the authors' density normaliser
            ``-det(S)/2`` in place of ``-log det(S)/2`` (spec §7.1).
        compat_corr_bug: with ``method="grid"``, the covariance rebuilt through the authors'
            precedence bug ``cov01 / v1 * v2`` and its clamps (spec §7.2).
    """

    plane_height: float = 0.12
    footprint_half: float = 0.04
    max_extrapolation_s: float = 3.0
    method: str = "analytic"
    lattice: str = "centred"
    compat_det_bug: bool = False
    compat_corr_bug: bool = False

    def __post_init__(self) -> None:
        if self.method not in ("analytic", "grid"):
            raise ConfigError(f"GoalConfig.method={self.method!r}; expected 'analytic' or 'grid'")
        if not self.footprint_half > 0:
            raise ConfigError(f"GoalConfig.footprint_half={self.footprint_half}; expected > 0")
        if not self.max_extrapolation_s >= 0:
            raise ConfigError(
                f"GoalConfig.max_extrapolation_s={self.max_extrapolation_s}; expected >= 0 [s]"
            )
        if self.lattice not in ("centred", "authors"):
            raise ConfigError(
                f"GoalConfig.lattice={self.lattice!r}; expected 'centred' or 'authors'"
            )
        off = {"lattice": "centred", "compat_det_bug": False, "compat_corr_bug": False}
        for name, default in off.items():
            value = getattr(self, name)
            if name != "lattice" and not isinstance(value, bool):
                raise ConfigError(f"GoalConfig.{name}={value!r}; expected True or False")
            if self.method == "analytic" and value != default:
                raise ConfigError(
                    f"GoalConfig.{name}={value!r} with method='analytic'; expected {default!r} "
                    "(it shapes only the grid map: use method='grid')"
                )


#: The paper's configuration: the authors' arithmetic (their corner lattices in metres x 15,
#: their 1e-6 floor and +1e-6 distance, both of their Gaussian bugs). The crossing step and
#: the plane height stay ours (module docstring).
AUTHORS_GRID = GoalConfig(
    method="grid", lattice="authors", compat_det_bug=True, compat_corr_bug=True
)


@dataclass(frozen=True)
class GoalEstimate:
    """Result of :func:`infer_goals` for ``G`` objects and ``S`` decoded modes.

    Attributes:
        probs: ``(G,)`` normalised over objects (sum 1), or the grid scores.
        raw: ``(G,)`` mixture mass on each footprint.
        none: mass of "no crossing or off every object".
        fallback: True when ``probs`` come from centre densities (no mass on any object).
        crossed: ``(S,)`` whether each mode crosses the plane (decoded or extrapolated).
        crossing_mean: ``(S, 2)`` [m] x-y mean of each mode's crossing (NaN if none).
        crossing_cov: ``(S, 2, 2)`` [m^2] its covariance.
        crossing_time: ``(S,)`` [s] from now to the crossing (NaN if none).
        weights: ``(S,)`` the modes' renormalised weights.
    """

    probs: np.ndarray
    raw: np.ndarray
    none: float
    fallback: bool
    crossed: np.ndarray
    crossing_mean: np.ndarray
    crossing_cov: np.ndarray
    crossing_time: np.ndarray
    weights: np.ndarray

    @property
    def best(self) -> int:
        """Index of the most probable object."""
        return int(np.argmax(self.probs))


def _crossings(
    origin: np.ndarray, means: np.ndarray, covs: np.ndarray, cfg: GoalConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Crossing Gaussians of ``S`` modes: ``means (S, T, 3)``, ``covs (S, T, 3, 3)``.

    Returns ``crossed (S,)``, ``mu (S, 3)``, ``cov (S, 3, 3)``, ``t (S,)`` [steps]."""
    S, T, _ = means.shape
    h = cfg.plane_height
    mu = np.concatenate((np.broadcast_to(origin, (S, 1, 3)), means), 1)  # step 0 = now
    cv = np.concatenate((np.zeros((S, 1, 3, 3)), covs), 1)
    below = mu[:, :, 2] <= h
    any_below = below.any(1)
    k = np.where(any_below, below.argmax(1), T)  # first step at or below the plane
    rows = np.arange(S)
    km = np.maximum(k - 1, 0)
    z0, z1 = mu[rows, km, 2], mu[rows, np.minimum(k, T), 2]
    dz = z0 - z1
    lam = np.where(dz > 0, (z0 - h) / np.where(dz > 0, dz, 1.0), 1.0)
    lam = np.where(k == 0, 1.0, np.minimum(np.maximum(lam, 0.0), 1.0))
    k1 = np.minimum(k, T)
    m = mu[rows, km] + lam[:, None] * (mu[rows, k1] - mu[rows, km])
    c = cv[rows, km] + lam[:, None, None] * (cv[rows, k1] - cv[rows, km])
    t = np.where(k == 0, 0.0, km + lam)
    # the hand is already at or below the plane: it crosses here and now, on the plane, with
    # the uncertainty of the first decoded step (step 0's zero covariance would be a spike that
    # misses every grid cell, so every object scored the same: issue 14, defect 2)
    now = k == 0
    if now.any():
        m = np.where(now[:, None], np.concatenate((m[:, :2], np.full((S, 1), h)), 1), m)
        c = np.where(now[:, None, None], cv[:, 1], c)
    # not crossed within the decode: extend the last mean velocity linearly
    v = mu[:, T] - mu[:, T - 1]
    steps = np.where(v[:, 2] < 0, (mu[:, T, 2] - h) / np.where(v[:, 2] < 0, -v[:, 2], 1.0), np.inf)
    ok_ext = ~any_below & (steps <= cfg.max_extrapolation_s / MODEL_DT)
    m = np.where(ok_ext[:, None], mu[:, T] + np.where(ok_ext, steps, 0.0)[:, None] * v, m)
    c = np.where(ok_ext[:, None, None], cv[:, T], c)
    t = np.where(ok_ext, T + np.where(ok_ext, steps, 0.0), t)
    crossed = any_below | ok_ext
    return crossed, m, c, t


def _gauss2(x: np.ndarray, m: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Densities of ``N(m (S, 2), C (S, 2, 2))`` at points ``x (S, ..., 2)`` -> ``(S, ...)``."""
    a, b, d = C[:, 0, 0], C[:, 0, 1], C[:, 1, 1]
    det = np.maximum(a * d - b * b, 1e-30)
    shape = (slice(None),) + (None,) * (x.ndim - 2)
    dx = x[..., 0] - m[:, 0][shape]
    dy = x[..., 1] - m[:, 1][shape]
    q = (d[shape] * dx * dx - 2 * b[shape] * dx * dy + a[shape] * dy * dy) / det[shape]
    return np.exp(-0.5 * q) / (2 * np.pi * np.sqrt(det[shape]))


def _estimate(probs, raw, none, fallback, crossed, m, C, t, w, cfg: GoalConfig) -> GoalEstimate:
    """A :class:`GoalEstimate`, with the crossing fields NaN for modes that do not cross."""
    return GoalEstimate(
        probs=probs,
        raw=raw,
        none=none,
        fallback=fallback,
        crossed=crossed,
        crossing_mean=np.where(crossed[:, None], m, np.nan),
        crossing_cov=C,
        crossing_time=np.where(crossed, t * MODEL_DT, np.nan),
        weights=w,
    )


@functools.lru_cache(maxsize=4)
def _footprint_nodes(r: float) -> tuple[np.ndarray, np.ndarray]:
    """4x4 Gauss-Legendre offsets ``(16, 2)`` [m] and weights ``(16,)`` [m^2] over a square
    footprint of half-side ``r`` [m] (built once per ``r``; read-only)."""
    qx, qy = np.meshgrid(_GL_X, _GL_X, indexing="ij")
    qw = (np.outer(_GL_W, _GL_W) * r * r).ravel()
    off = r * np.stack((qx.ravel(), qy.ravel()), -1)
    off.flags.writeable = qw.flags.writeable = False
    return off, qw


def _check(goals: np.ndarray) -> np.ndarray:
    g = np.asarray(goals, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] not in (2, 3) or g.shape[0] < 1 or not np.all(np.isfinite(g)):
        raise PredictorInputError(f"goals have shape {g.shape}; expected finite (G, 3) or (G, 2)")
    return g


def infer_goals(
    origin: np.ndarray,
    weights: np.ndarray,
    means: np.ndarray,
    covs: np.ndarray,
    goals: np.ndarray,
    cfg: GoalConfig = GoalConfig(),
) -> GoalEstimate:
    """Goal probabilities from ``S`` decoded modes.

    Args:
        origin: ``(3,)`` [m] present grasp-point position.
        weights: ``(S,)`` mode weights (renormalised here).
        means: ``(S, T, 3)`` [m] position means at ``MODEL_DT`` (0.1 s) spacing, step 1 first.
        covs: ``(S, T, 3, 3)`` [m^2] position covariances.
        goals: ``(G, 3)`` or ``(G, 2)`` [m] object positions (x, y used).
    """
    return _run(_infer_parts(origin, weights, means, covs, goals, cfg, _NX))


def _run(parts: Generator[None, None, GoalEstimate]) -> GoalEstimate:
    """Run every part of a staged inference; its estimate."""
    while True:
        try:
            next(parts)
        except StopIteration as done:
            return done.value


def _infer_parts(
    origin, weights, means, covs, goals, cfg: GoalConfig, rows: int
) -> Generator[None, None, GoalEstimate]:
    """:func:`infer_goals` as a generator that pauses (``yield``) between bounded parts: the
    crossings; the slice (and the grid's per-mode weights); for the grid, the plane density
    ``rows`` fine-grid rows at a time; the scores. Running it to the end is :func:`infer_goals`
    (the same arithmetic in the same order, whatever ``rows``), so a staged and a one-call
    inference are bit-identical."""
    g = _check(goals)
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum() if w.sum() > 0 else np.full(w.shape, 1.0 / w.size)
    crossed, mu, cov, t = _crossings(np.asarray(origin, np.float64), means, covs, cfg)
    yield
    m, C = _slice(mu, cov, cfg.plane_height)
    S, G = len(w), len(g)
    if cfg.method == "grid":
        scores = yield from _grid(g, w, crossed, mu, cov, m, C, cfg, rows)
        return _estimate(scores, scores, float("nan"), False, crossed, m, C, t, w, cfg)
    # 4x4 Gauss-Legendre nodes over each footprint: (G, 16, 2)
    off, qw = _footprint_nodes(cfg.footprint_half)
    pts = g[:, None, :2] + off[None]
    dens = _gauss2(np.broadcast_to(pts, (S, G, 16, 2)), m, C)  # (S, G, 16)
    mass = np.minimum(np.maximum((dens * qw).sum(-1), 0.0), 1.0)  # (S, G)
    wc = np.where(crossed, w, 0.0)
    raw = wc @ mass
    total = raw.sum()
    fallback = not total > 1e-12
    if fallback:
        centre = _gauss2(np.broadcast_to(g[None, :, :2], (S, G, 2)), m, C)  # (S, G)
        score = wc @ centre if wc.sum() > 0 else np.zeros(G)
        if score.sum() > 0:
            probs = score / score.sum()
        else:  # nothing crosses: nearest object to the present position in x-y
            d = np.linalg.norm(g[:, :2] - np.asarray(origin)[:2], axis=1)
            probs = np.exp(-(d - d.min()) / 0.05)
            probs /= probs.sum()
    else:
        probs = raw / total
    return _estimate(probs, raw, float(max(0.0, 1.0 - total)), fallback, crossed, m, C, t, w, cfg)


def fuse_step(
    log_belief: np.ndarray, scores: np.ndarray, lam: float, outlier: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """One step of recursive Bayesian fusion with exponential forgetting of goal scores.

    ``scores (G,)`` (any non-negative scale: grid scores, probabilities) are normalised over the
    goals, ``q`` (uniform when they sum to 0: no information), and mixed with an outlier mass
    per goal so one confident wrong prediction cannot veto a goal: ``L = (q + outlier) /
    (1 + G outlier)``. ``log b' = lam log b + log L``, shifted so its max is 0: a Bayes filter
    whose posterior is flattened by the power ``lam`` each step (exponential forgetting), so
    evidence older than about ``1 / (1 - lam)`` steps fades and a change of intent can win.
    Start from ``log_belief = zeros(G)`` (uniform). Returns ``(log b', b')``, ``b'`` normalised.
    """
    s = np.asarray(scores, dtype=np.float64)
    G = s.shape[0]
    tot = s.sum()
    q = s / tot if np.isfinite(tot) and tot > 0 else np.full(G, 1.0 / G)
    b = lam * np.asarray(log_belief, dtype=np.float64) + np.log((q + outlier) / (1 + G * outlier))
    b = b - b.max()
    p = np.exp(b)
    return b, p / p.sum()


def prepare(goals: np.ndarray, cfg: GoalConfig = GoalConfig()) -> None:
    """Build what inference on ``goals`` will reuse (the grid method's per-object weights), so
    the first inference after the objects change costs no more than the others."""
    if cfg.method == "grid":
        g = _check(goals)
        key = tuple(tuple(float(v) for v in row) for row in g)
        _idw_weights(key, cfg.plane_height, cfg.lattice)


def goals_from_prediction(prediction, goals: np.ndarray, cfg: GoalConfig = GoalConfig()):
    """:func:`infer_goals` on a :class:`rtctl.predictor.Prediction` (every decoded mode, all
    decoded steps, weights p(z|x) of the decoded classes)."""
    w = prediction.mode_probs[prediction.mode_index]
    return infer_goals(
        prediction.origin, w, prediction.extended_means, prediction.extended_covs, goals, cfg
    )


def goal_parts(method: str, rows: int) -> int:
    """How many :meth:`GoalJob.advance` calls a job of ``method`` with ``rows`` grid rows per
    part takes."""
    return 2 if method == "analytic" else 3 + -(-_NX // rows)


class GoalJob:
    """:func:`goals_from_prediction` in bounded parts, for a control loop: call
    :meth:`advance` once per step until it returns the :class:`GoalEstimate` (bit-identical to
    the one-call result); :attr:`parts` calls in all (:func:`goal_parts`).

    The parts: the crossings; the slice (and the grid's per-mode weights); for the grid, the
    table-plane density ``rows`` of its 100 fine-grid rows at a time; the pooled map's scores.
    """

    def __init__(
        self, prediction, goals: np.ndarray, cfg: GoalConfig = GoalConfig(), rows: int = 10
    ) -> None:
        if not 1 <= rows <= _NX:
            raise ConfigError(f"GoalJob: rows={rows}; expected 1..{_NX}")
        w = prediction.mode_probs[prediction.mode_index]
        self.parts = goal_parts(cfg.method, rows)
        self._gen = _infer_parts(
            prediction.origin,
            w,
            prediction.extended_means,
            prediction.extended_covs,
            goals,
            cfg,
            rows,
        )
        self._done = 0

    def advance(self) -> GoalEstimate | None:
        """Run the next part; the estimate when it was the last, else ``None``."""
        if self._done >= self.parts:
            raise PredictorInputError("GoalJob: already finished")
        self._done += 1
        try:
            next(self._gen)
        except StopIteration as done:
            self._done = self.parts
            return done.value
        return None
