"""Compiled wall sensing (numba): the nearest wall point within reach, per point, and
whether lines of sight pass near a wall (:func:`lines_blocked`, :func:`first_clear`).

The same arithmetic as :meth:`boidlab.core.maze.Maze.nearest_wall`'s NumPy
reference, cell by cell in the same order (rows, then columns, the first of
equal distances kept), so the answers are the same to the last bit wherever
NumPy's ``hypot`` is the C library's, as on our machines (the tests allow
1e-12). :func:`usable` says whether numba compiles here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from boidlab.core import compiled


@njit(cache=True)
def _offsets(k):
    """Cell offsets nearest first: 0, -1, 1, -2, 2, ..., -k, k."""
    order = np.empty(2 * k + 1, np.int64)
    order[0] = 0
    for j in range(1, k + 1):
        order[2 * j - 1] = -j
        order[2 * j] = j
    return order


@njit(cache=True)
def _point_nearest(walls, s, reach, k, order, px, py):
    """(distance, x, y, found) of the nearest wall point within ``reach`` of (px, py)."""
    h, w = walls.shape
    side = 2 * k + 1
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
    return best, bx, by, found


@njit(cache=True)
def _nearest_wall(walls, cell_size, reach, points, out_dist, out_near):
    # Offsets nearest first (0, -1, 1, -2, 2, ...): the first walls met are the near
    # ones, and every cell farther on one axis than the nearest so far is skipped
    # unmeasured (hypot(x, y) >= max(|x|, |y|), rounded too), as is every cell beyond
    # reach on one axis. Equal distances go to the cell first in row-major order, as
    # the reference's scan keeps it, so the answer is the reference's.
    k = int(np.ceil(reach / cell_size))
    order = _offsets(k)
    for i in range(points.shape[0]):
        px = points[i, 0]
        py = points[i, 1]
        best, bx, by, found = _point_nearest(walls, cell_size, reach, k, order, px, py)
        if found and best <= reach:
            out_dist[i] = best
            out_near[i, 0] = bx
            out_near[i, 1] = by
        else:
            out_dist[i] = np.inf
            out_near[i, 0] = px
            out_near[i, 1] = py


@njit(cache=True)
def _line_blocked(walls, cell_size, reach, k, order, x, y, ux, uy, along, length, margin):
    # A line walked from (x, y) look by look, left at its first look nearer a wall
    # than ``margin`` or at its length: the looks a NumPy reference makes all of, at
    # the same points (start + along * unit, in that order of operations).
    for t in range(along.shape[0]):
        a = along[t]
        if a > length:
            break
        best, _, _, found = _point_nearest(
            walls, cell_size, reach, k, order, x + a * ux, y + a * uy
        )
        if found and best <= reach and best < margin:
            return True
    return False


@njit(cache=True)
def _lines_blocked(walls, cell_size, reach, starts, units, along, lengths, margins, out):
    k = int(np.ceil(reach / cell_size))
    order = _offsets(k)
    for m in range(units.shape[0]):
        x, y = starts[m, 0], starts[m, 1]
        for j in range(units.shape[1]):
            out[m, j] = _line_blocked(
                walls, cell_size, reach, k, order, x, y, units[m, j, 0], units[m, j, 1],
                along, lengths[m], margins[m],
            )  # fmt: skip


@njit(cache=True)
def _first_clear(walls, cell_size, reach, starts, units, along, lengths, margins, walked, out):
    k = int(np.ceil(reach / cell_size))
    order = _offsets(k)
    for m in range(units.shape[0]):
        x, y = starts[m, 0], starts[m, 1]
        out[m] = -1
        for j in range(units.shape[1]):
            if walked[m, j] and not _line_blocked(
                walls, cell_size, reach, k, order, x, y, units[m, j, 0], units[m, j, 1],
                along, lengths[m], margins[m],
            ):  # fmt: skip
                out[m] = j
                break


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


def lines_blocked(
    walls: NDArray[np.bool_],
    cell_size: float,
    starts: NDArray[np.float64],
    units: NDArray[np.float64],
    along: NDArray[np.float64],
    lengths: NDArray[np.float64],
    margins: NDArray[np.float64],
    reach: float,
) -> NDArray[np.bool_]:
    """(M, K): whether the line from each of ``starts`` (M, 2) along each of its unit
    vectors ``units`` (M, K, 2), looked along at the distances ``along`` (S,,
    increasing) up to its ``lengths`` (M,), has a look nearer a wall than its
    ``margins`` (M,), the walls sensed within ``reach``: :func:`nearest_wall` at
    every look, each line left at its first blocked look."""
    out = np.empty(units.shape[:2], dtype=np.bool_)
    _walk(_lines_blocked, walls, cell_size, reach, (starts, units, along, lengths, margins), out)
    return out


def first_clear(
    walls: NDArray[np.bool_],
    cell_size: float,
    starts: NDArray[np.float64],
    units: NDArray[np.float64],
    along: NDArray[np.float64],
    lengths: NDArray[np.float64],
    margins: NDArray[np.float64],
    reach: float,
    walked: NDArray[np.bool_] | None = None,
) -> NDArray[np.int64]:
    """(M,): the first of each start's lines (its units (M, K, 2), in order) that
    :func:`lines_blocked` finds clear, -1 where none is; the lines after it are not
    walked, nor those ``walked`` (M, K) marks False (None: every line is a candidate),
    which are never the answer."""
    out = np.empty(units.shape[0], dtype=np.int64)
    candidates = np.ones(units.shape[:2], dtype=np.bool_) if walked is None else walked
    lines = (starts, units, along, lengths, margins)
    _walk(_first_clear, walls, cell_size, reach, lines, out, np.ascontiguousarray(candidates))
    return out


def _walk(
    kernel: Any, walls: Any, cell_size: float, reach: float, lines: Any, out: Any, *extra: Any
) -> None:
    """Run a line-walking kernel on one form of its arrays (one signature each), the
    ``extra`` arrays passed as they are after the lines'."""
    floats = (compiled.kernel_floats(a) for a in lines)
    kernel(np.ascontiguousarray(walls), float(cell_size), float(reach), *floats, *extra, out)


def usable() -> bool:
    """True if the kernel compiles (or loads from the cache) here; else False, once warned."""
    return compiled.usable(
        "walls",
        lambda: nearest_wall(np.ones((1, 1), bool), 1.0, np.zeros((1, 2)), 1.0),
        "NumPy for wall sensing",
    )
