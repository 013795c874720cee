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

MARGIN = 1e-9
"""Cells are this much (relative) wider than the radius asked for, so that rounding in
``(x - x0) * inv`` can never put two points closer than the radius two cells apart."""


@njit(cache=True)
def _grid(points, radius):
    """Sort points by cell: (order, starts, cells, nx, ny, x0, y0, inv).

    order (N,): point indices in cell order; starts (nx*ny + 1,): where each cell's run
    begins in ``order``; cells (N,): the cell of each sorted point; the cell of (x, y)
    is ``int((y - y0) * inv) * nx + int((x - x0) * inv)``. Cells are at least
    ``radius`` wide, wider where the points are so spread out that more than 4 N + 64
    cells would be needed (a stray bird far away costs candidates, not memory).
    """
    n = points.shape[0]
    if n == 0:
        return (
            np.zeros(0, np.int64),
            np.zeros(2, np.int64),
            np.zeros(0, np.int64),
            1,
            1,
            0.0,
            0.0,
            1.0 / radius,
        )
    # The extent of the finite points (any other point goes to an edge cell: a NaN or an
    # infinity gets a wrong answer, never an index off the grid).
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for p in range(n):
        x, y = points[p, 0], points[p, 1]
        if abs(x) < np.inf:
            x0 = min(x0, x)
            x1 = max(x1, x)
        if abs(y) < np.inf:
            y0 = min(y0, y)
            y1 = max(y1, y)
    if x0 > x1:
        x0 = x1 = 0.0
    if y0 > y1:
        y0 = y1 = 0.0
    # Spans in floating point (no integer overflow), capped at the largest double.
    span_x = min(x1 - x0, 1.7e308)
    span_y = min(y1 - y0, 1.7e308)
    inv = 1.0 / (radius * (1.0 + MARGIN))
    cap = 4 * n + 64
    while (np.floor(span_x * inv) + 1.0) * (np.floor(span_y * inv) + 1.0) > cap:
        inv *= 0.5
    nx = int(span_x * inv) + 1
    ny = int(span_y * inv) + 1
    ids = np.empty(n, np.int64)
    starts = np.zeros(nx * ny + 1, np.int64)
    for p in range(n):
        c = _clamped(points[p, 1], y0, inv, ny) * nx + _clamped(points[p, 0], x0, inv, nx)
        ids[p] = c
        starts[c + 1] += 1
    for c in range(nx * ny):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    order = np.empty(n, np.int64)
    cells = np.empty(n, np.int64)
    for p in range(n):
        k = fill[ids[p]]
        order[k] = p
        cells[k] = ids[p]
        fill[ids[p]] = k + 1
    return order, starts, cells, nx, ny, x0, y0, inv


@njit(cache=True, inline="always")
def _clamped(x, x0, inv, nx):
    """The column (or row) of a grid point's coordinate ``x``, in [0, nx): the formula
    ``int((x - x0) * inv)``, with a non-finite coordinate put at an edge."""
    t = (x - x0) * inv
    if not t >= 0.0:  # also NaN
        return 0
    if t >= nx - 1.0:
        return nx - 1
    return int(t)


@njit(cache=True, inline="always")
def _query_cell(x, x0, inv, nx):
    """The column (or row) of coordinate ``x`` for a query point that may lie off the grid:
    -2 below it, ``nx + 1`` above (so that no adjacent column is on the grid)."""
    t = (x - x0) * inv
    if not t >= -1.0:  # also NaN
        return -2
    if t >= nx + 1.0:
        return nx + 1
    return int(np.floor(t))


@njit(cache=True)
def _find(parent, p):
    """The root of p in a union-find forest (with path halving)."""
    while parent[p] != p:
        parent[p] = parent[parent[p]]
        p = parent[p]
    return p


@njit(cache=True, inline="always")
def _sorted_copy(points, order):
    """x and y of the points in cell order: a row of three adjacent cells is one run."""
    n = order.shape[0]
    sx = np.empty(n)
    sy = np.empty(n)
    for k in range(n):
        sx[k] = points[order[k], 0]
        sy[k] = points[order[k], 1]
    return sx, sy


@njit(cache=True)
def _pairs(points, radius, count_only, out_i, out_j, out_d, parent):
    """Visit every unordered pair closer than radius once; count or fill the outputs, and
    join the two birds' trees in ``parent`` when it is not empty."""
    order, starts, cells, nx, ny, _, _, _ = _grid(points, radius)
    sx, sy = _sorted_copy(points, order)
    found = 0
    r2 = radius * radius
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
                ddx = sx[a] - sx[b]
                ddy = sy[a] - sy[b]
                d2 = ddx * ddx + ddy * ddy
                if d2 < r2:
                    if parent.shape[0] > 0:
                        ra, rb = _find(parent, p), _find(parent, q)
                        if ra != rb:
                            parent[max(ra, rb)] = min(ra, rb)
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


@njit(cache=True, inline="always")
def _keep_nearest(d, j, near_d, near_j, found, k):
    """Insert candidate ``j`` at distance ``d`` into the ascending list
    ``near_d[:found]``, ``near_j[:found]`` that keeps the k nearest seen so far, ordered
    by distance and then by index (ties to the lower index, whatever the order of the
    scan). Returns the list's new length."""
    m = found
    if m == k:
        if d > near_d[k - 1] or (d == near_d[k - 1] and j > near_j[k - 1]):
            return found
        m = k - 1
    else:
        found += 1
    while m > 0 and (d < near_d[m - 1] or (d == near_d[m - 1] and j < near_j[m - 1])):
        near_d[m] = near_d[m - 1]
        near_j[m] = near_j[m - 1]
        m -= 1
    near_d[m] = d
    near_j[m] = j
    return found


@njit(cache=True)
def _knn_grid(points):
    """A grid of cells for k-nearest searches whatever the distance: cells sized so that
    each holds about two points on average over the points' extent (:func:`_grid`)."""
    n = points.shape[0]
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for p in range(n):
        x0 = min(x0, points[p, 0])
        x1 = max(x1, points[p, 0])
        y0 = min(y0, points[p, 1])
        y1 = max(y1, points[p, 1])
    span = max(x1 - x0, y1 - y0, 0.0)
    area = max((x1 - x0) * (y1 - y0), span * span / n)  # a line of birds: cells along it
    cell = max(np.sqrt(2.0 * area / n), 1e-9)
    if not cell < np.inf:  # a point at infinity: every point in one cell
        cell = 1e300
    return _grid(points, cell)


@njit(cache=True, inline="always")
def _ring_nearest(qx, qy, skip, k, sx, sy, order, starts, nx, ny, x0, y0, inv, near_d, near_j):
    """The k nearest points to (qx, qy), a point of the grid's own (``skip``, its index,
    left out), into ``near_d`` and ``near_j`` by :func:`_keep_nearest`: rings of cells
    scanned outwards from its cell until no point of a further ring could be nearer than
    the k-th (a point r + 1 rings out lies at least r cells' width away). ``sx``, ``sy``:
    the points in cell order. Returns how many were found (k unless fewer exist)."""
    cx = _clamped(qx, x0, inv, nx)
    cy = _clamped(qy, y0, inv, ny)
    width = 1.0 / inv
    found = 0
    for r in range(max(nx, ny)):
        for gy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
            edge = gy == cy - r or gy == cy + r
            step = 1 if edge else 2 * r
            gx = cx - r
            while gx <= cx + r:
                if 0 <= gx < nx:
                    cell = gy * nx + gx
                    for b in range(starts[cell], starts[cell + 1]):
                        p = order[b]
                        if p != skip:
                            ex = qx - sx[b]
                            ey = qy - sy[b]
                            found = _keep_nearest(
                                np.sqrt(ex * ex + ey * ey), p, near_d, near_j, found, k
                            )
                gx += step
        if found == k and near_d[k - 1] < (r - 1e-6) * width:
            break
    return found


@njit(cache=True)
def _nearest(queries, points, exclude, k, radius, out_d, out_i):
    """The k nearest points within radius of each query, skipping the excluded index
    (:func:`_keep_nearest`: ties to the lower index)."""
    if k == 0:
        return
    order, starts, _, nx, ny, x0, y0, inv = _grid(points, radius)
    sx, sy = _sorted_copy(points, order)
    r2 = radius * radius
    for q in range(queries.shape[0]):
        for m in range(k):
            out_d[q, m] = np.inf
            out_i[q, m] = -1
        found = 0
        qx = queries[q, 0]
        qy = queries[q, 1]
        cx = _query_cell(qx, x0, inv, nx)
        cy = _query_cell(qy, y0, inv, ny)
        lo = max(cx - 1, 0)
        hi = min(cx + 1, nx - 1)
        if lo > hi:
            continue
        for oy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            for b in range(starts[oy * nx + lo], starts[oy * nx + hi + 1]):
                p = order[b]
                if p == exclude[q]:
                    continue
                ddx = qx - sx[b]
                ddy = qy - sy[b]
                d2 = ddx * ddx + ddy * ddy
                if d2 >= r2:
                    continue
                found = _keep_nearest(np.sqrt(d2), p, out_d[q], out_i[q], found, k)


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


@njit(cache=True)
def _count_within(queries, points, exclude, radius, out):
    order, starts, _, nx, ny, x0, y0, inv = _grid(points, radius)
    sx, sy = _sorted_copy(points, order)
    for q in range(queries.shape[0]):
        qx = queries[q, 0]
        qy = queries[q, 1]
        cx = _query_cell(qx, x0, inv, nx)
        cy = _query_cell(qy, y0, inv, ny)
        lo = max(cx - 1, 0)
        hi = min(cx + 1, nx - 1)
        count = 0
        if lo <= hi:
            for oy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
                for b in range(starts[oy * nx + lo], starts[oy * nx + hi + 1]):
                    ddx = qx - sx[b]
                    ddy = qy - sy[b]
                    if order[b] != exclude[q] and np.sqrt(ddx * ddx + ddy * ddy) < radius:
                        count += 1
        out[q] = count


def grid_count_within(
    queries: NDArray[np.float64],
    points: NDArray[np.float64],
    exclude: NDArray[np.intp],
    radius: float,
) -> NDArray[np.intp]:
    """How many points (not the excluded one) are closer than ``radius`` to each query (Q,)."""
    q = np.ascontiguousarray(queries, dtype=np.float64)
    out = np.empty(q.shape[0], np.int64)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    _count_within(q, pts, np.ascontiguousarray(exclude, dtype=np.int64), float(radius), out)
    return out.astype(np.intp)
