"""Table-plane goal inference: which object is the hand going to? (specs/rt-model.md §5)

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


def _slice(
    mu: np.ndarray, cov: np.ndarray, h: float, reg: float = 1e-10
) -> tuple[np.ndarray, np.ndarray]:
    """x-y conditional ``N(m (S, 2), C (S, 2, 2))`` of ``N(mu (S, 3), cov (S, 3, 3))`` at z=h,
    with ``reg`` added to the diagonal of ``C``."""
    szz = np.maximum(cov[:, 2, 2], 1e-12)
    sxz = cov[:, :2, 2]
    m = mu[:, :2] + sxz * ((h - mu[:, 2]) / szz)[:, None]
    C = cov[:, :2, :2] - sxz[:, :, None] * sxz[:, None, :] / szz[:, None, None]
    return m, (C + reg * np.eye(2) if reg else C)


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
        return (yield from _grid(g, w, crossed, mu, cov, m, C, t, cfg, rows))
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


# -- the grid map ------------------------------------------------------------------------------
_GRID = 0.01
_NX = 100
_POOL = 13
_COARSE = 0.08  # the authors' coarse lattice step and the scoring window half-width [m]
#: the authors' units: metres x 15 (their grid, goals and Gaussians are all in these)
AUTHORS_SCALE = 15.0


def _pool_edges(n: int, out: int) -> list[tuple[int, int]]:
    """Bins of ``adaptive_avg_pool`` from ``n`` to ``out`` cells."""
    return [(i * n // out, -(-(i + 1) * n // out)) for i in range(out)]


@functools.lru_cache(maxsize=2)
def _grid_axes(lattice: str = "centred") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fine-grid ``xs``, ``ys (100,)`` in the lattice's units (metres for ``"centred"``: the
    cell centres; metres x 15 for ``"authors"``: the corners ``arange(0, 1, 0.01)``,
    ``arange(-0.5, 0.5, 0.01)``) and the ``(13, 100)`` averaging matrix of adaptive average
    pooling (built once per lattice; read-only)."""
    A = np.zeros((_POOL, _NX))
    for i, (a, b) in enumerate(_pool_edges(_NX, _POOL)):
        A[i, a:b] = 1.0 / (b - a)
    xs: np.ndarray
    ys: np.ndarray
    if lattice == "authors":
        xs = np.arange(0.0, 1.0, _GRID) * AUTHORS_SCALE
        ys = np.arange(-0.5, 0.5, _GRID) * AUTHORS_SCALE
        assert xs.size == ys.size == _NX
    else:
        xs = (np.arange(_NX) + 0.5) * _GRID
        ys = -0.5 + (np.arange(_NX) + 0.5) * _GRID
    xs.flags.writeable = ys.flags.writeable = A.flags.writeable = False
    return xs, ys, A


@functools.lru_cache(maxsize=8)
def _idw_weights(
    goals: tuple[tuple[float, ...], ...], plane: float, lattice: str = "centred"
) -> np.ndarray:
    """``(G, 169)`` weights on the flattened pooled map: each object's normalised
    inverse-3-D-distance weights of the coarse points within ±8 cm in x and y (zero elsewhere),
    so the scores are one matrix-vector product (cached: the objects change rarely).

    ``"centred"``: the pooled bins' centroids, metres, ``1 / max(dist, 1e-6)``; ``"authors"``:
    the corner lattice ``arange(0, 1, 0.08) x arange(-0.5, 0.5, 0.08)``, metres x 15,
    ``1 / (dist + 1e-6)``. A 2-D object sits on the plane."""
    if lattice == "authors":
        u = AUTHORS_SCALE
        cx = np.arange(0.0, 1.0, _COARSE) * u
        cy = np.arange(-0.5, 0.5, _COARSE) * u
        assert cx.size == cy.size == _POOL
    else:
        u = 1.0
        xs, ys, A = _grid_axes()
        cx, cy = A @ xs, A @ ys
    W = np.zeros((len(goals), _POOL, _POOL))
    for i, obj in enumerate(goals):
        oz = obj[2] if len(obj) > 2 else plane
        ox, oy = obj[0] * u, obj[1] * u  # x 1.0 is exact: "centred" keeps its floats
        ix = np.flatnonzero(np.abs(cx - ox) <= _COARSE * u)
        iy = np.flatnonzero(np.abs(cy - oy) <= _COARSE * u)
        if ix.size == 0 or iy.size == 0:
            continue
        CX, CY = np.meshgrid(cx[ix], cy[iy], indexing="ij")
        dist = np.sqrt((CX - ox) ** 2 + (CY - oy) ** 2 + (plane * u - oz * u) ** 2)
        inv = 1.0 / (dist + 1e-6) if lattice == "authors" else 1.0 / np.maximum(dist, 1e-6)
        W[i][np.ix_(ix, iy)] = inv / inv.sum()
    out = W.reshape(len(goals), -1)
    out.flags.writeable = False
    return out


def _corr_bug_cov(cov: np.ndarray) -> np.ndarray:
    """``(S, 3, 3)`` covariances as the authors' position-GMM rebuild returns them (spec §7.2):
    variances clamped at 1e-8, "correlations" ``rho_ij = (S_ij / v_i) * v_j`` (the precedence
    bug: it should be ``S_ij / (sd_i sd_j)``), then the Cholesky-style factor built from the
    standard deviations and those rhos with ``1 - rho_01^2`` and
    ``1 - rho_01^2 - rho_02^2 - rho_12^2 + 2 rho_01 rho_02 rho_12`` clamped to [1e-5, 1], and
    ``L L^T``. With the fix (true correlations) this would give back ``cov``."""
    v = np.maximum(np.diagonal(cov, axis1=1, axis2=2), 1e-8)  # (S, 3)
    sd = np.sqrt(v)
    r01 = cov[:, 0, 1] / v[:, 0] * v[:, 1]
    r02 = cov[:, 0, 2] / v[:, 0] * v[:, 2]
    r12 = cov[:, 1, 2] / v[:, 1] * v[:, 2]
    a = np.sqrt(np.clip(1.0 - r01**2, 1e-5, 1.0))
    b = np.sqrt(np.clip(1.0 - (r01**2 + r02**2 + r12**2) + 2.0 * r01 * r02 * r12, 1e-5, 1.0))
    L = np.zeros_like(cov)
    L[:, 0, 0] = sd[:, 0]
    L[:, 1, 0] = sd[:, 1] * r01
    L[:, 1, 1] = sd[:, 1] * a
    L[:, 2, 0] = sd[:, 2] * r02
    L[:, 2, 1] = -sd[:, 2] * (r01 * r02 - r12) / a
    L[:, 2, 2] = sd[:, 2] * b / a
    return L @ np.swapaxes(L, 1, 2)


def _plane_density(
    xs: np.ndarray, ys: np.ndarray, wc: np.ndarray, m: np.ndarray, C: np.ndarray
) -> np.ndarray:
    """``1e-6 + sum_s wc_s N2(m_s, C_s)`` on the ``(100, 100)`` grid ``xs x ys``.

    The quadratic form is built from the 100 x and 100 y offsets (outer products), not from
    10,000 stacked points."""
    dens = np.full((xs.size, ys.size), 1e-6)
    _density_rows(dens, xs, ys, wc, m, C, 0, xs.size)
    return dens


def _density_rows(dens, xs, ys, wc, m, C, r0: int, r1: int) -> None:
    """Add the modes' densities to rows ``r0:r1`` of ``dens`` (every element is computed by
    itself, so any split into row blocks gives the same bytes as one call)."""
    for s in np.flatnonzero(wc > 0):
        a, b, d = C[s, 0, 0], C[s, 0, 1], C[s, 1, 1]
        det = max(a * d - b * b, 1e-30)
        dx = xs[r0:r1] - m[s, 0]
        dy = ys - m[s, 1]
        # -q/2 = -(d dx^2 - 2 b dx dy + a dy^2) / (2 det), as (100, 100) sums of outer terms
        e = np.multiply.outer(dx * (b / det), dy)
        e += (dx * dx * (-0.5 * d / det))[:, None]
        e += dy * dy * (-0.5 * a / det)
        np.exp(e, out=e)
        e *= wc[s] / (2 * np.pi * np.sqrt(det))
        dens[r0:r1] += e


def _grid(
    g, w, crossed, mu, cov, m, C, t, cfg: GoalConfig, rows: int = _NX
) -> Generator[None, None, GoalEstimate]:
    # the 3-D density on the plane, alpha * N3(x, y, h), is computed as
    # alpha * N(h; mu_z, S_zz) * N2(xy | z = h), summed over the crossing modes
    authors = cfg.lattice == "authors"
    u = AUTHORS_SCALE if authors else 1.0
    h = cfg.plane_height * u
    mu_u, cov_u, m_u, C_u = mu, cov, m, C  # in the lattice's units
    if authors:
        mu_u, cov_u = mu * u, cov * (u * u)
    if cfg.compat_corr_bug:
        cov_u = _corr_bug_cov(cov_u)
    if authors or cfg.compat_corr_bug:
        m_u, C_u = _slice(mu_u, cov_u, h, reg=0.0 if authors else 1e-10)
    szz = np.maximum(cov_u[:, 2, 2], 1e-12)
    pz = np.exp(-0.5 * (h - mu_u[:, 2]) ** 2 / szz) / np.sqrt(2 * np.pi * szz)
    wc = np.where(crossed, w * pz, 0.0)
    if cfg.compat_det_bug:  # exp(-det/2) in place of det^(-1/2) in the normaliser
        det = np.maximum(np.linalg.det(cov_u), 0.0)
        wc = wc * (np.sqrt(det) * np.exp(-0.5 * det))
    xs, ys, A = _grid_axes(cfg.lattice)
    dens = np.full((xs.size, ys.size), 1e-6)
    for r0 in range(0, xs.size, rows):
        yield
        _density_rows(dens, xs, ys, wc, m_u, C_u, r0, min(r0 + rows, xs.size))
    yield
    pooled = A @ dens @ A.T  # adaptive average pooling 100 -> 13 per axis
    key = tuple(tuple(float(v) for v in row) for row in g)
    W = _idw_weights(key, cfg.plane_height, cfg.lattice)
    scores = W @ pooled.ravel() / pooled.sum()
    return _estimate(scores, scores, float("nan"), False, crossed, m, C, t, w, cfg)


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
