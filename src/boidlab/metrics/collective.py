"""Metrics that field studies of real flocks and the classic models report.

- :func:`milling`: the group's angular momentum (Couzin et al. 2002): 1 for a perfect
  mill (every bird circling the centre the same way), near 0 for a parallel group;
- :func:`nearest_neighbour_distances`: each bird's distance to its nearest other
  (the distribution field studies histogram);
- :func:`anisotropy`: Ballerini et al. (2008)'s gamma, the squared cosine between the
  direction of motion and the direction in which a bird's n-th nearest neighbour is
  least likely to be; 1/2 for an isotropic flock in 2D (1/3 in their 3D), towards 1
  when neighbours sit beside a bird rather than ahead or behind;
- :func:`velocity_correlation` and :func:`correlation_length`: Cavagna et al. (2010)'s
  connected correlation of the velocity fluctuations against distance, whose first
  zero is the correlation length; computed over the pairs the cell grid finds within a
  largest distance, so it runs at thousands of birds.

positions (N, 2) world units; headings (N,) degrees (boidlab's convention).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from boidlab.core.cells import _grid
from boidlab.core.geometry import heading_vectors
from boidlab.core.neighbours import nearest_others, pairs_within


def milling(positions: NDArray[np.float64], headings: NDArray[np.float64]) -> float:
    """|mean over birds of (unit vector from the centroid) x (unit heading)|, in [0, 1]."""
    r = positions - positions.mean(axis=0)
    norm = np.linalg.norm(r, axis=1)
    r = r / np.where(norm > 0, norm, 1.0)[:, None]
    u = heading_vectors(headings)
    return float(abs((r[:, 0] * u[:, 1] - r[:, 1] * u[:, 0]).mean()))


def nearest_neighbour_distances(positions: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each bird's distance to its nearest other bird (N,)."""
    n = positions.shape[0]
    d, _ = nearest_others(positions, positions, np.arange(n), k=1)
    return d[:, 0]


def anisotropy(
    positions: NDArray[np.float64], headings: NDArray[np.float64], neighbour: int = 1
) -> float:
    """Ballerini's gamma for the ``neighbour``-th nearest neighbour (1 = the nearest).

    M = mean over birds of w w^T, w the unit vector to that neighbour; W the eigenvector
    of M's smallest eigenvalue (where neighbours are fewest); gamma = (W . V)^2 with V
    the flock's mean direction of motion. Isotropic: 1/2 on average in 2D.
    """
    n = positions.shape[0]
    d, idx = nearest_others(positions, positions, np.arange(n), k=neighbour)
    w = positions[idx[:, neighbour - 1]] - positions
    w = w / np.maximum(d[:, neighbour - 1], 1e-300)[:, None]
    m = w.T @ w / n
    _, vectors = np.linalg.eigh(m)
    v = heading_vectors(headings).mean(axis=0)
    v = v / max(float(np.linalg.norm(v)), 1e-300)
    return float((vectors[:, 0] @ v) ** 2)


def _fluctuations(
    headings: NDArray[np.float64], speeds: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Velocity fluctuations delta v_i = v_i - mean v, scaled to unit mean square."""
    v = speeds[:, None] * heading_vectors(headings)
    dv = v - v.mean(axis=0)
    scale = math.sqrt(float((dv * dv).sum(axis=1).mean()))
    return dv / scale if scale > 0 else dv


@njit(cache=True)
def _correlation_bins(points, dv, r_max, nbins, sums, counts):
    """Sum dv_i . dv_j and count pairs (i < j) closer than r_max by distance bin."""
    order, starts, cells, nx, ny, _, _, _ = _grid(points, r_max)
    width = r_max / nbins
    r2 = r_max * r_max
    for a in range(order.shape[0]):
        p = order[a]
        cy, cx = divmod(cells[a], nx)
        lo = max(cx - 1, 0)
        hi = min(cx + 1, nx - 1)
        for oy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            for b in range(starts[oy * nx + lo], starts[oy * nx + hi + 1]):
                q = order[b]
                if q <= p:
                    continue
                ddx = points[p, 0] - points[q, 0]
                ddy = points[p, 1] - points[q, 1]
                d2 = ddx * ddx + ddy * ddy
                if d2 < r2:
                    k = min(int(math.sqrt(d2) / width), nbins - 1)
                    sums[k] += dv[p, 0] * dv[q, 0] + dv[p, 1] * dv[q, 1]
                    counts[k] += 1


def velocity_correlation(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    r_max: float,
    bins: int = 20,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cavagna's connected correlation C(r) = sum over pairs at distance r of
    delta v_i . delta v_j over their number, delta v scaled to unit mean square; bins of
    width r_max / bins up to ``r_max``. Returns (bin centres, C) with NaN in empty bins.

    The compiled grid on the fast path, a pair list otherwise; they agree to rounding.
    """
    from boidlab.core import backend

    dv = _fluctuations(headings, speeds)
    pts = np.ascontiguousarray(positions, dtype=np.float64)
    sums = np.zeros(bins)
    counts = np.zeros(bins, np.int64)
    if backend.fast_path() and pts.shape[0] > 1:
        _correlation_bins(pts, np.ascontiguousarray(dv), float(r_max), int(bins), sums, counts)
    else:
        i, j, d = pairs_within(pts, r_max)
        k = np.minimum((d / (r_max / bins)).astype(np.int64), bins - 1)
        np.add.at(sums, k, (dv[i] * dv[j]).sum(axis=1))
        np.add.at(counts, k, 1)
    centres = (np.arange(bins) + 0.5) * r_max / bins
    with np.errstate(invalid="ignore", divide="ignore"):
        return centres, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def correlation_length(centres: NDArray[np.float64], c: NDArray[np.float64]) -> float:
    """The first distance at which C(r) crosses zero (linear between bin centres); NaN
    when it never does within the bins."""
    ok = ~np.isnan(c)
    r, c = centres[ok], c[ok]
    below = np.flatnonzero(c <= 0)
    if below.size == 0:
        return math.nan
    k = int(below[0])
    if k == 0:
        return float(r[0])
    return float(r[k - 1] + (r[k] - r[k - 1]) * c[k - 1] / (c[k - 1] - c[k]))


def flock_diameter(positions: NDArray[np.float64]) -> float:
    """Twice the largest distance of a bird to the flock's centroid: the flock's linear
    size L that Cavagna's correlation length is set against."""
    return float(2 * np.linalg.norm(positions - positions.mean(axis=0), axis=1).max())


def largest_group(positions: NDArray[np.float64], radius: float) -> NDArray[np.intp]:
    """The birds of the largest connected group (links between birds closer than
    ``radius``), as indices; ties go to the group holding the lowest index."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = positions.shape[0]
    i, j, _ = pairs_within(positions, radius)
    graph = coo_matrix((np.ones(i.size), (i, j)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    return np.flatnonzero(labels == int(np.argmax(sizes)))
