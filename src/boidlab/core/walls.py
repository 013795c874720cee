"""Compiled wall sensing (numba): the nearest wall point within reach, per point.

The same arithmetic as :meth:`boidlab.core.maze.Maze.nearest_wall`'s NumPy
reference, cell by cell in the same order (rows, then columns, the first of
equal distances kept), so the answers are the same to the last bit wherever
NumPy's ``hypot`` is the C library's, as on our machines (the tests allow
1e-12). :func:`usable` says whether numba compiles here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from boidlab.core import compiled


@njit(cache=True)
def _nearest_wall(walls, cell_size, reach, points, out_dist, out_near):
    h, w = walls.shape
    s = cell_size
    k = int(np.ceil(reach / s))
    side = 2 * k + 1
    # Offsets nearest first (0, -1, 1, -2, 2, ...): the first walls met are the near
    # ones, and every cell farther on one axis than the nearest so far is skipped
    # unmeasured (hypot(x, y) >= max(|x|, |y|), rounded too), as is every cell beyond
    # reach on one axis. Equal distances go to the cell first in row-major order, as
    # the reference's scan keeps it, so the answer is the reference's.
    order = np.empty(side, np.int64)
    order[0] = 0
    for j in range(1, k + 1):
        order[2 * j - 1] = -j
        order[2 * j] = j
    for i in range(points.shape[0]):
        px = points[i, 0]
        py = points[i, 1]
        col = int(np.floor(px / s))
        row = int(np.floor(py / s))
        best = np.inf
        bx = px
        by = py
        found = False
        rank = side * side
        bound = reach
        for a in range(side):
            oy = order[a]
            rr = row + oy
            ny = min(max(py, rr * s), (rr + 1) * s)
            if abs(ny - py) > bound:
                continue
            for c in range(side):
                ox = order[c]
                cc = col + ox
                if 0 <= rr < h and 0 <= cc < w and not walls[rr, cc]:
                    continue
                nx = min(max(px, cc * s), (cc + 1) * s)
                if abs(nx - px) > bound:
                    continue
                d = math.hypot(nx - px, ny - py)
                here = (oy + k) * side + (ox + k)
                if not found or d < best or (d == best and here < rank):
                    best, bx, by, found, rank = d, nx, ny, True, here
                    bound = min(best, reach)
        if found and best <= reach:
            out_dist[i] = best
            out_near[i, 0] = bx
            out_near[i, 1] = by
        else:
            out_dist[i] = np.inf
            out_near[i, 0] = px
            out_near[i, 1] = py


def nearest_wall(
    walls: NDArray[np.bool_], cell_size: float, points: NDArray[np.float64], reach: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distance (...) from each point (..., 2) to the nearest wall point within ``reach``
    (inf where none is) and that point (..., 2), the query point itself where none is."""
    p = np.asarray(points, dtype=np.float64)
    flat = compiled.kernel_floats(p.reshape(-1, 2))  # one kernel signature
    dist = np.empty(flat.shape[0])
    near = np.empty_like(flat)
    _nearest_wall(np.ascontiguousarray(walls), float(cell_size), float(reach), flat, dist, near)
    return dist.reshape(p.shape[:-1]), near.reshape(p.shape)


def usable() -> bool:
    """True if the kernel compiles (or loads from the cache) here; else False, once warned."""
    return compiled.usable(
        "walls",
        lambda: nearest_wall(np.ones((1, 1), bool), 1.0, np.zeros((1, 2)), 1.0),
        "NumPy for wall sensing",
    )
