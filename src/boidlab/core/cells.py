"""A uniform grid of cells for neighbour search, compiled with numba.

Cells are at least as wide as the search radius, birds are sorted by cell
(a counting sort, O(N)), and a bird's candidates are the birds in its own
and the 8 adjacent cells: the cost per bird stays flat as the flock grows,
and nothing N x N is ever built. :mod:`boidlab.core.neighbours` calls these
kernels and falls back to a k-d tree where numba is missing.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def _grid(points, cell):
    """Sort points by cell: (order, starts, nx, ny, x0, y0) with starts (nx*ny + 1,)."""
    n = points.shape[0]
    x0 = points[:, 0].min()
    y0 = points[:, 1].min()
    nx = int((points[:, 0].max() - x0) // cell) + 1
    ny = int((points[:, 1].max() - y0) // cell) + 1
    ids = np.empty(n, np.int64)
    counts = np.zeros(nx * ny + 1, np.int64)
    for p in range(n):
        cx = int((points[p, 0] - x0) // cell)
        cy = int((points[p, 1] - y0) // cell)
        ids[p] = cy * nx + cx
        counts[ids[p] + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    order = np.empty(n, np.int64)
    for p in range(n):
        order[fill[ids[p]]] = p
        fill[ids[p]] += 1
    return order, starts, nx, ny, x0, y0


@njit(cache=True)
def _find(parent, p):
    """The root of p in a union-find forest (with path halving)."""
    while parent[p] != p:
        parent[p] = parent[parent[p]]
        p = parent[p]
    return p


@njit(cache=True)
def _pairs(points, radius, count_only, out_i, out_j, out_d, parent):
    """Visit every unordered pair closer than radius once; count or fill the outputs, and
    join the two birds' trees in ``parent`` when it is not empty."""
    order, starts, nx, ny, _, _ = _grid(points, radius)
    found = 0
    r2 = radius * radius
    for cy in range(ny):
        for cx in range(nx):
            c = cy * nx + cx
            for a in range(starts[c], starts[c + 1]):
                p = order[a]
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        ox, oy = cx + dx, cy + dy
                        if ox < 0 or oy < 0 or ox >= nx or oy >= ny:
                            continue
                        o = oy * nx + ox
                        for b in range(starts[o], starts[o + 1]):
                            q = order[b]
                            if q <= p:
                                continue
                            ddx = points[p, 0] - points[q, 0]
                            ddy = points[p, 1] - points[q, 1]
                            d2 = ddx * ddx + ddy * ddy
                            if d2 < r2:
                                if parent.shape[0] > 0:
                                    a, b = _find(parent, p), _find(parent, q)
                                    if a != b:
                                        parent[max(a, b)] = min(a, b)
                                if not count_only:
                                    out_i[found] = p
                                    out_j[found] = q
                                    out_d[found] = np.sqrt(d2)
                                found += 1
    return found


def grid_pairs(
    points: NDArray[np.float64], radius: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Unordered pairs (i < j) closer than ``radius``, sorted by (i, j), and their distances."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    empty_i = np.zeros(0, np.int64)
    n = _pairs(pts, float(radius), True, empty_i, empty_i, np.zeros(0), empty_i)
    i = np.empty(n, np.int64)
    j = np.empty(n, np.int64)
    d = np.empty(n)
    _pairs(pts, float(radius), False, i, j, d, empty_i)
    order = np.lexsort((j, i))
    return i[order].astype(np.intp), j[order].astype(np.intp), d[order]


def grid_pair_count(points: NDArray[np.float64], radius: float) -> int:
    """How many unordered pairs are closer than ``radius``."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    empty = np.zeros(0, np.int64)
    return int(_pairs(pts, float(radius), True, empty, empty, np.zeros(0), empty))


@njit(cache=True)
def _count_roots(parent):
    roots = 0
    for p in range(parent.shape[0]):
        if _find(parent, p) == p:
            roots += 1
    return roots


def grid_components(points: NDArray[np.float64], radius: float) -> int:
    """Connected components of the graph linking points closer than ``radius``."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    empty = np.zeros(0, np.int64)
    parent = np.arange(pts.shape[0], dtype=np.int64)
    _pairs(pts, float(radius), True, empty, empty, np.zeros(0), parent)
    return int(_count_roots(parent))


@njit(cache=True)
def _nearest(queries, points, exclude, k, radius, out_d, out_i):
    """The k nearest points within radius of each query, skipping the excluded index."""
    order, starts, nx, ny, x0, y0 = _grid(points, radius)
    r2 = radius * radius
    for q in range(queries.shape[0]):
        for m in range(k):
            out_d[q, m] = np.inf
            out_i[q, m] = -1
        qx = queries[q, 0]
        qy = queries[q, 1]
        cx = int(np.floor((qx - x0) / radius))
        cy = int(np.floor((qy - y0) / radius))
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ox, oy = cx + dx, cy + dy
                if ox < 0 or oy < 0 or ox >= nx or oy >= ny:
                    continue
                o = oy * nx + ox
                for b in range(starts[o], starts[o + 1]):
                    p = order[b]
                    if p == exclude[q]:
                        continue
                    ddx = qx - points[p, 0]
                    ddy = qy - points[p, 1]
                    d2 = ddx * ddx + ddy * ddy
                    if d2 >= r2:
                        continue
                    d = np.sqrt(d2)
                    # insert (d, p) into the sorted row; ties go to the lower index
                    m = k - 1
                    if d > out_d[q, m] or (d == out_d[q, m] and p > out_i[q, m] >= 0):
                        continue
                    while m > 0 and (
                        d < out_d[q, m - 1] or (d == out_d[q, m - 1] and p < out_i[q, m - 1])
                    ):
                        out_d[q, m] = out_d[q, m - 1]
                        out_i[q, m] = out_i[q, m - 1]
                        m -= 1
                    out_d[q, m] = d
                    out_i[q, m] = p


def grid_nearest(
    queries: NDArray[np.float64],
    points: NDArray[np.float64],
    exclude: NDArray[np.intp],
    k: int,
    radius: float,
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Distances (Q, k) ascending (inf where missing) and indices (Q, k) (-1 there)."""
    q = np.ascontiguousarray(queries, dtype=np.float64)
    out_d = np.empty((q.shape[0], k))
    out_i = np.empty((q.shape[0], k), np.int64)
    _nearest(
        q,
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(exclude, dtype=np.int64),
        int(k),
        float(radius),
        out_d,
        out_i,
    )
    return out_d, out_i.astype(np.intp)
