"""Compiled feature kernels (numba).

``flock-v1`` for every bird and all 91 actions: each bird gathers the birds
that any of its candidates could meet (within the crash radius plus the top
speed, through the cell grid) once, then scores its 91 candidates against
that short list, in parallel over birds. The arithmetic is the reference's,
so the features come out the same (the tests hold them to 1e-9).
:data:`ENABLED` switches the fast path off (the benchmark times both).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS
from boidlab.core.cells import _grid
from boidlab.features.base import MIN_DISTANCE, Snapshot

ENABLED = True


@njit(cache=True)
def _near_list(bx, by, reach, pred, skip, cell, order, starts, nx, ny, x0, y0, out):
    """Birds whose predicted place is within ``reach`` of (bx, by), into ``out``; their count."""
    count = 0
    gx = int(np.floor((bx - x0) / cell))
    gy = int(np.floor((by - y0) / cell))
    span = int(np.ceil(reach / cell))
    r2 = reach * reach
    for dy in range(-span, span + 1):
        for dx in range(-span, span + 1):
            ox, oy = gx + dx, gy + dy
            if ox < 0 or oy < 0 or ox >= nx or oy >= ny:
                continue
            o = oy * nx + ox
            for k in range(starts[o], starts[o + 1]):
                p = order[k]
                if p == skip:
                    continue
                ex = bx - pred[p, 0]
                ey = by - pred[p, 1]
                if ex * ex + ey * ey < r2:
                    if count < out.shape[0]:
                        out[count] = p
                    count += 1
    return count


@njit(cache=True, parallel=True)
def _flock_v1_all(pos, head, speed, pred, birds, leader, radius, max_speed, turns, dspeeds, out):
    """flock-v1 for every bird and action into out (M, 91, 4): the reference's arithmetic."""
    n = pos.shape[0]
    reach = radius + max_speed
    # Cells as wide as the reach: a bird's near birds lie in its own and the 8 adjacent.
    order, starts, nx, ny, x0, y0 = _grid(pred, reach)
    sum_x = 0.0
    sum_y = 0.0
    sum_px = 0.0
    sum_py = 0.0
    for p in range(n):
        sum_x += pos[p, 0]
        sum_y += pos[p, 1]
        sum_px += pred[p, 0]
        sum_py += pred[p, 1]
    others = max(n - 1, 1)
    r2 = radius * radius
    lx, ly = pos[leader, 0], pos[leader, 1]
    plx, ply = pred[leader, 0], pred[leader, 1]
    for m in prange(birds.shape[0]):
        b = birds[m]
        bx, by = pos[b, 0], pos[b, 1]
        near = np.empty(64, np.int64)
        count = _near_list(bx, by, reach, pred, b, reach, order, starts, nx, ny, x0, y0, near)
        if count > near.shape[0]:
            near = np.empty(count, np.int64)
            count = _near_list(bx, by, reach, pred, b, reach, order, starts, nx, ny, x0, y0, near)
        # Every candidate lies within max_speed of the bird, so a near bird farther than
        # the second-nearest plus twice that can never be one of a candidate's two
        # nearest: drop it (exact; the order of the rest is kept).
        d0a = np.inf
        d0b = np.inf
        for k in range(count):
            d0 = np.sqrt((bx - pred[near[k], 0]) ** 2 + (by - pred[near[k], 1]) ** 2)
            if d0 < d0a:
                d0a, d0b = d0, d0a
            elif d0 < d0b:
                d0b = d0
        limit = d0b + 2.0 * max_speed + 1e-9
        qx = np.empty(count)  # the near birds' places, contiguous for the 91 scans
        qy = np.empty(count)
        kept = 0
        for k in range(count):
            p = near[k]
            if np.sqrt((bx - pred[p, 0]) ** 2 + (by - pred[p, 1]) ** 2) <= limit:
                near[kept] = p
                qx[kept] = pred[p, 0]
                qy[kept] = pred[p, 1]
                kept += 1
        count = kept
        now_leader = np.sqrt((bx - lx) ** 2 + (by - ly) ** 2)
        c0x = (sum_x - bx) / others
        c0y = (sum_y - by) / others
        c1x = (sum_px - pred[b, 0]) / others
        c1y = (sum_py - pred[b, 1]) / others
        now_centre = np.sqrt((bx - c0x) ** 2 + (by - c0y) ** 2)
        sin_h = 0.0
        cos_h = 0.0
        for a in range(turns.shape[0]):
            if a == 0 or turns[a] != turns[a - 1]:  # one heading per turn, shared by its speeds
                rad = np.deg2rad((head[b] + turns[a]) % 360.0)
                sin_h = np.sin(rad)
                cos_h = -np.cos(rad)
            s = min(max(speed[b] + dspeeds[a], 0.0), max_speed)
            cx = bx + s * sin_h
            cy = by + s * cos_h
            d1 = np.inf
            d2 = np.inf
            i1 = -1
            i2 = -1
            for k in range(count):
                ex = cx - qx[k]
                ey = cy - qy[k]
                e2 = ex * ex + ey * ey
                if e2 >= r2:
                    continue
                p = near[k]
                d = np.sqrt(e2)
                if d < d1 or (d == d1 and p < i1):
                    d2, i2 = d1, i1
                    d1, i1 = d, p
                elif d < d2 or (d == d2 and p < i2):
                    d2, i2 = d, p
            out[m, a, 0] = radius / max(d1, MIN_DISTANCE) if d1 < np.inf else 0.0
            out[m, a, 1] = radius / max(d2, MIN_DISTANCE) if d2 < np.inf else 0.0
            out[m, a, 2] = np.sqrt((cx - plx) ** 2 + (cy - ply) ** 2) - now_leader
            out[m, a, 3] = np.sqrt((cx - c1x) ** 2 + (cy - c1y) ** 2) - now_centre


def flock_v1_features(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """flock-v1 phi (M, 91, 4), compiled."""
    s, w = snapshot.state, snapshot.world
    out = np.empty((birds.shape[0], ACTION_TURNS.shape[0], 4))
    _flock_v1_all(
        np.ascontiguousarray(s.positions),
        s.headings,
        s.speeds,
        np.ascontiguousarray(snapshot.predicted),
        birds.astype(np.int64),
        snapshot.leader,
        float(w.too_close_radius),
        float(w.max_speed),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        out,
    )
    return out
