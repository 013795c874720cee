"""Neighbour search with one API, whatever the method underneath.

``method="brute"`` computes all pairs (fine for a handful of birds);
``method="tree"`` uses ``scipy.spatial.cKDTree``; ``method="grid"`` is a
compiled cell list (:mod:`boidlab.core.cells`, numba), O(N). Neither of the
last two builds an N x N matrix. ``"auto"`` picks brute up to
:data:`BRUTE_LIMIT` birds, then the grid for a finite radius, else the tree;
without numba the grid falls back to the tree with one warning. Features,
rules and metrics all find neighbours here, with the same answers whichever
method runs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from boidlab.core.errors import ConfigError

BRUTE_LIMIT = 8
METHODS = ("auto", "brute", "tree", "grid")
DEFAULT_METHOD = "auto"
"""What ``method="default"`` means; the benchmark switches it to time each method."""


def _grid_module():
    """boidlab.core.cells on the fast path (:func:`boidlab.core.backend.fast_path`: on,
    and numba works here), else None."""
    from boidlab.core import backend

    if not backend.fast_path():
        return None
    from boidlab.core import cells

    return cells


def _choose(n_points: int, radius: float, method: str) -> str:
    if method == "default":
        method = DEFAULT_METHOD
    if method not in METHODS:
        raise ValueError(f"unknown neighbour method {method!r}; expected one of {METHODS}")
    if method == "auto":
        if n_points <= BRUTE_LIMIT:
            return "brute"
        method = "grid" if np.isfinite(radius) and radius > 0 else "tree"
    if method == "grid" and (not np.isfinite(radius) or _grid_module() is None):
        return "tree"
    return method


def pairs_within(
    positions: NDArray[np.float64], radius: float, method: str = "default"
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Unordered pairs closer than ``radius`` (strictly).

    positions: (N, 2). Returns i (P,), j (P,) with i < j, sorted by (i, j), and
    their distances (P,).
    """
    n = positions.shape[0]
    how = _choose(n, radius, method)
    if how == "grid":
        return _grid_module().grid_pairs(positions, radius)
    if how == "brute":
        i, j = np.triu_indices(n, k=1)
        d = np.linalg.norm(positions[i] - positions[j], axis=1)
        keep = d < radius
        return i[keep], j[keep], d[keep]
    found = cKDTree(positions).query_pairs(radius, output_type="ndarray")
    if found.size == 0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty, np.zeros(0)
    found = np.sort(found, axis=1)
    found = found[np.lexsort((found[:, 1], found[:, 0]))]
    d = np.linalg.norm(positions[found[:, 0]] - positions[found[:, 1]], axis=1)
    keep = d < radius  # query_pairs includes distance == radius
    return found[keep, 0].astype(np.intp), found[keep, 1].astype(np.intp), d[keep]


def nearest_others(
    queries: NDArray[np.float64],
    points: NDArray[np.float64],
    exclude: NDArray[np.intp],
    k: int,
    radius: float = np.inf,
    method: str = "default",
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The ``k`` nearest points to each query, leaving out one point per query row.

    queries: (M, ..., 2), e.g. (M, 91, 2) candidate positions of M birds;
    points: (N, 2); exclude: (M,) the index in ``points`` of the bird that
    asks (it does not count as its own neighbour). Only points closer than
    ``radius`` count. Returns distances (M, ..., k), ascending, inf where
    fewer than k qualify, and indices (M, ..., k), -1 there.
    """
    m = queries.shape[0]
    lead = queries.shape[:-1]
    flat = queries.reshape(m, -1, 2)  # (M, A, 2)
    a = flat.shape[1]
    n = points.shape[0]
    owner = np.repeat(np.asarray(exclude, dtype=np.intp), a)  # (M*A,)
    q = flat.reshape(-1, 2)
    how = _choose(n, radius, method)
    if how == "grid":
        dist, idx = _grid_module().grid_nearest(q, points, owner, k, radius)
        return dist.reshape(*lead, k), idx.reshape(*lead, k)
    if how == "brute":
        d = np.linalg.norm(q[:, None, :] - points[None, :, :], axis=-1)  # (M*A, N)
        d[np.arange(q.shape[0]), owner] = np.inf
        take = min(k, n)
        if take < n:  # the k smallest in any order, then sorted: O(N) rather than O(N log N)
            idx = np.argpartition(d, take - 1, axis=1)[:, :take]
        else:
            idx = np.broadcast_to(np.arange(n), d.shape).copy()
        dist = np.take_along_axis(d, idx, axis=1)
        order = np.argsort(dist, axis=1, kind="stable")
        idx = np.take_along_axis(idx, order, axis=1)
        dist = np.take_along_axis(dist, order, axis=1)
    else:
        take = min(k + 1, n)
        dist, idx = cKDTree(points).query(q, k=take, distance_upper_bound=radius)
        dist = dist.reshape(-1, take)
        idx = idx.reshape(-1, take)
        own = idx == owner[:, None]
        dist = np.where(own, np.inf, dist)
        order = np.argsort(dist, axis=1, kind="stable")
        dist = np.take_along_axis(dist, order, axis=1)[:, :k]
        idx = np.take_along_axis(idx, order, axis=1)[:, :k]
    far = ~(dist < radius)
    dist = np.where(far, np.inf, dist)
    idx = np.where(far, -1, idx)
    if dist.shape[1] < k:  # fewer points than k
        pad = k - dist.shape[1]
        dist = np.pad(dist, ((0, 0), (0, pad)), constant_values=np.inf)
        idx = np.pad(idx, ((0, 0), (0, pad)), constant_values=-1)
    return dist.reshape(*lead, k), idx.reshape(*lead, k).astype(np.intp)


def count_within(
    queries: NDArray[np.float64],
    points: NDArray[np.float64],
    exclude: NDArray[np.intp],
    radius: float,
) -> NDArray[np.intp]:
    """How many points are closer than ``radius`` (strictly) to each query, leaving out
    one point per query: queries (M, 2), points (N, 2), exclude (M,) as in
    :func:`nearest_others`. Returns counts (M,).

    Compiled through the cell grid for any N (it answers as the all-pairs
    reference does, the same distances compared the same way); without numba,
    all pairs for a few birds and the k-d tree above.
    """
    grid = _grid_module() if np.isfinite(radius) else None
    if grid is not None:
        return grid.grid_count_within(queries, points, exclude, radius)
    own = np.linalg.norm(queries - points[exclude], axis=1) < radius
    if points.shape[0] <= BRUTE_LIMIT:
        d = np.linalg.norm(queries[:, None, :] - points[None, :, :], axis=-1)
        return ((d < radius).sum(axis=1) - own).astype(np.intp)
    inside = cKDTree(points).query_ball_point(
        queries, np.nextafter(radius, 0.0), return_length=True
    )
    return (np.asarray(inside) - own).astype(np.intp)


def check_topological(k: int, n: int) -> None:
    """Refuse a topological neighbourhood of k birds in a flock of n in one sentence:
    k must be at least 1 and fewer than n."""
    if not 1 <= k < n:
        raise ConfigError(
            f"a topological neighbourhood needs 1 <= k < N birds, got k={k} with N={n}"
        )


def topological_pairs(
    positions: NDArray[np.float64], k: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Each point's ``k`` nearest others, whatever their distance (Ballerini et al.
    2008), as directed pairs: src (N*k,) the asking point, repeated k times; dst (N*k,)
    its neighbours, nearest first (equally far ones in the search's order, which the
    k-d tree does not promise to be by index); their distances."""
    n = positions.shape[0]
    check_topological(k, n)
    dist, idx = nearest_others(positions, positions, np.arange(n), k)
    return np.repeat(np.arange(n), k), idx.ravel(), dist.ravel()
