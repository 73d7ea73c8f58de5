"""The goal map's grid (``GoalConfig(method="grid")``, :mod:`rtctl.goals` describes it): the
table-plane density on a 100 x 100 grid, pooled to 13 x 13, scored per object by
inverse-distance weights; and the x-y slice of a crossing Gaussian it shares with the analytic
method."""

from __future__ import annotations

import functools
from collections.abc import Generator
from typing import Any

import numpy as np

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
    g, w, crossed, mu, cov, m, C, cfg: Any, rows: int = _NX
) -> Generator[None, None, np.ndarray]:
    """The grid scores ``(G,)`` of objects ``g`` (a generator: it pauses before every block of
    ``rows`` fine-grid rows and before the pooling, so a control loop can spread it)."""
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
    return W @ pooled.ravel() / pooled.sum()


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
