"""Compiled kernels (numba) that fuse features, Q-values and the greedy choice.

For ``flock-v1`` the reference path builds the (M, 91, 4) feature array and
multiplies it by the weights; this kernel walks the same arithmetic bird by
bird and action by action without building it, finding each candidate's two
nearest birds through the cell grid. The answers are the reference's (the
tests hold them to 1e-9, and to the same chosen actions).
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
def _near_list(bx, by, reach, pred, skip, radius, order, starts, nx, ny, x0, y0, out):
    """Birds whose predicted place is within ``reach`` of (bx, by), into ``out``; their count."""
    count = 0
    gx = int(np.floor((bx - x0) / radius))
    gy = int(np.floor((by - y0) / radius))
    span = int(np.ceil(reach / radius))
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
def _flock_v1(
    pos,
    head,
    speed,
    pred,
    birds,
    leader,
    radius,
    max_speed,
    turns,
    dspeeds,
    weights,
    actions,
    out_phi,
    out_q,
    out_arg,
):
    n = pos.shape[0]
    order, starts, nx, ny, x0, y0 = _grid(pred, radius)
    # Every candidate lies within max_speed of its bird, so the birds within
    # radius + max_speed of the bird are the only ones any candidate can meet.
    reach = radius + max_speed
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
        count = _near_list(bx, by, reach, pred, b, radius, order, starts, nx, ny, x0, y0, near)
        if count > near.shape[0]:  # a dense clump: make room and gather again
            near = np.empty(count, np.int64)
            count = _near_list(bx, by, reach, pred, b, radius, order, starts, nx, ny, x0, y0, near)
        now_leader = np.sqrt((bx - lx) ** 2 + (by - ly) ** 2)
        c0x = (sum_x - bx) / others
        c0y = (sum_y - by) / others
        c1x = (sum_px - pred[b, 0]) / others
        c1y = (sum_py - pred[b, 1]) / others
        now_centre = np.sqrt((bx - c0x) ** 2 + (by - c0y) ** 2)
        best = -np.inf
        arg = 0
        first = 0 if actions[m] < 0 else actions[m]
        last = turns.shape[0] if actions[m] < 0 else actions[m] + 1
        for a in range(first, last):
            h = (head[b] + turns[a]) % 360.0
            s = min(max(speed[b] + dspeeds[a], 0.0), max_speed)
            rad = np.deg2rad(h)
            cx = bx + s * np.sin(rad)
            cy = by + s * -np.cos(rad)
            d1 = np.inf
            d2 = np.inf
            i1 = -1
            i2 = -1
            for k in range(count):
                p = near[k]
                ex = cx - pred[p, 0]
                ey = cy - pred[p, 1]
                e2 = ex * ex + ey * ey
                if e2 >= r2:
                    continue
                d = np.sqrt(e2)
                if d < d1 or (d == d1 and p < i1):
                    d2, i2 = d1, i1
                    d1, i1 = d, p
                elif d < d2 or (d == d2 and p < i2):
                    d2, i2 = d, p
            f0 = radius / max(d1, MIN_DISTANCE) if d1 < np.inf else 0.0
            f1 = radius / max(d2, MIN_DISTANCE) if d2 < np.inf else 0.0
            f2 = np.sqrt((cx - plx) ** 2 + (cy - ply) ** 2) - now_leader
            f3 = np.sqrt((cx - c1x) ** 2 + (cy - c1y) ** 2) - now_centre
            q = weights[0] * f0 + weights[1] * f1 + weights[2] * f2 + weights[3] * f3
            if q > best:
                best = q
                arg = a
                out_phi[m, 0] = f0
                out_phi[m, 1] = f1
                out_phi[m, 2] = f2
                out_phi[m, 3] = f3
        out_q[m] = best
        out_arg[m] = arg


def _run(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    weights: NDArray[np.float64],
    actions: NDArray[np.intp],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s, w = snapshot.state, snapshot.world
    m = birds.shape[0]
    phi = np.empty((m, 4))
    q = np.empty(m)
    arg = np.empty(m, np.int64)
    _flock_v1(
        np.ascontiguousarray(s.positions),
        s.headings,
        s.speeds,
        np.ascontiguousarray(snapshot.predicted),
        birds.astype(np.int64),
        snapshot.leader,
        float(w.crash_radius),
        float(w.max_speed),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        np.ascontiguousarray(weights, dtype=np.float64),
        actions.astype(np.int64),
        phi,
        q,
        arg,
    )
    return phi, q, arg


def flock_v1_best(
    snapshot: Snapshot, birds: NDArray[np.intp], weights: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """max_a Q(s, a) (M,) and the greedy action (M,) (ties to the lowest index)."""
    _, q, arg = _run(snapshot, birds, weights, np.full(birds.shape[0], -1))
    return q, arg.astype(np.intp)


def flock_v1_at(
    snapshot: Snapshot, birds: NDArray[np.intp], actions: NDArray[np.intp]
) -> NDArray[np.float64]:
    """phi(s, a) (M, 4) of one given action per bird."""
    phi, _, _ = _run(snapshot, birds, np.zeros(4), np.asarray(actions))
    return phi
