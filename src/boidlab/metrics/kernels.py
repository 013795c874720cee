"""Compiled flock metrics (numba): every metric of one instant in one or two calls.

The same definitions as the NumPy functions of :mod:`boidlab.metrics.flock`
(which stay the reference); sums run in a fixed order, so the values agree
with the reference to rounding (the tests hold them to 1e-9). Up to
:data:`ALL_PAIRS` birds the pair metrics (separation, nearest neighbour,
groups) look at every pair; above, the cell grid and a k-d tree do.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from boidlab.core.cells import _find, _grid, _sorted_copy

ALL_PAIRS = 64
"""Largest flock whose pair metrics are computed over all pairs."""

BRUTE_NEAREST = 1 << 20
"""Birds without a neighbour within the radii find their nearest by looking at every
other bird while (such birds) x N stays under this; a k-d tree beyond."""

COHESION, SEPARATION, ALIGNMENT, CIRCULAR, POLARIZATION, NEAREST, LEADER, GROUPS = range(8)
"""Where each metric is in :func:`flock_metrics`'s answer (FLOCK_METRICS's order)."""


@njit(cache=True)
def _fold(h):
    return h if h < 180.0 else 180.0 - h % 180.0


@njit(cache=True)
def _heading_metrics(pos, head, is_leader, leader, out):
    """Cohesion, alignment (equation 2 and circular), polarization, leader distance."""
    n = pos.shape[0]
    cx = 0.0
    cy = 0.0
    mh = 0.0
    vx = 0.0
    vy = 0.0
    for i in range(n):
        cx += pos[i, 0]
        cy += pos[i, 1]
        mh += head[i] % 360.0
        rad = math.radians(head[i])
        vx += math.sin(rad)
        vy -= math.cos(rad)
    cx /= n
    cy /= n
    mh /= n
    vx /= n
    vy /= n
    mean_heading = math.degrees(math.atan2(vx, -vy)) % 360.0
    folded = _fold(mh % 360.0)
    spread = 0.0
    aligned = 0.0
    circular = 0.0
    to_leader = 0.0
    followers = 0
    lx = pos[leader, 0]
    ly = pos[leader, 1]
    for i in range(n):
        spread += math.sqrt((pos[i, 0] - cx) ** 2 + (pos[i, 1] - cy) ** 2)
        aligned += abs(folded - _fold(head[i] % 360.0))
        d = (head[i] - mean_heading) % 360.0
        circular += min(d, 360.0 - d)
        if not is_leader[i]:
            to_leader += math.sqrt((pos[i, 0] - lx) ** 2 + (pos[i, 1] - ly) ** 2)
            followers += 1
    out[COHESION] = spread / n
    out[ALIGNMENT] = aligned / n
    out[CIRCULAR] = circular / n
    out[POLARIZATION] = math.sqrt(vx * vx + vy * vy)
    out[LEADER] = to_leader / followers if followers else np.nan


@njit(cache=True)
def _pair_metrics(pos, crash_radius, group_radius, out):
    """Separation, mean nearest-neighbour distance and groups over every pair."""
    n = pos.shape[0]
    nearest = np.full(n, np.inf)
    parent = np.arange(n)
    crashes = 0
    groups = n
    for i in range(n):
        for j in range(i + 1, n):
            d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2)
            if d < crash_radius:
                crashes += 1
            if d < nearest[i]:
                nearest[i] = d
            if d < nearest[j]:
                nearest[j] = d
            if d < group_radius:
                a = _find(parent, i)
                b = _find(parent, j)
                if a != b:
                    parent[max(a, b)] = min(a, b)
                    groups -= 1
    out[SEPARATION] = crashes
    out[NEAREST] = nearest.mean()
    out[GROUPS] = groups


@njit(cache=True)
def _grid_pair_metrics(points, crash_radius, group_radius, nearest, out):
    """The pair metrics through the cell grid (one pass over the pairs within the larger
    radius); ``nearest`` gets each bird's nearest distance within it, inf beyond."""
    reach = max(crash_radius, group_radius)
    order, starts, cells, nx, ny, _, _, _ = _grid(points, reach)
    sx, sy = _sorted_copy(points, order)
    n = order.shape[0]
    parent = np.arange(n)
    crashes = 0
    groups = n
    for a in range(n):
        p = order[a]
        cy, cx = divmod(cells[a], nx)
        lo = max(cx - 1, 0)
        hi = min(cx + 1, nx - 1)
        for oy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            for b in range(starts[oy * nx + lo], starts[oy * nx + hi + 1]):
                q = order[b]
                if q <= p:
                    continue
                d = math.sqrt((sx[a] - sx[b]) ** 2 + (sy[a] - sy[b]) ** 2)
                if d >= reach:
                    continue
                if d < crash_radius:
                    crashes += 1
                if d < group_radius:
                    ra = _find(parent, p)
                    rb = _find(parent, q)
                    if ra != rb:
                        parent[max(ra, rb)] = min(ra, rb)
                        groups -= 1
                nearest[p] = min(nearest[p], d)
                nearest[q] = min(nearest[q], d)
    out[SEPARATION] = crashes
    out[GROUPS] = groups


@njit(cache=True)
def _nearest_of(pos, birds, nearest):
    """The nearest distance of each of ``birds`` among all the other birds."""
    for i in birds:
        best = np.inf
        for j in range(pos.shape[0]):
            if j != i:
                best = min(
                    best, math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2)
                )
        nearest[i] = best


def flock_metrics(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    is_leader: NDArray[np.bool_],
    crash_radius: float,
    group_radius: float,
) -> NDArray[np.float64]:
    """The eight metrics of one instant in :data:`boidlab.metrics.flock.FLOCK_METRICS`'s
    order (8,). positions (N, 2), headings (N,) degrees, is_leader (N,) with at least one."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    head = np.ascontiguousarray(headings, dtype=np.float64)
    leaders = np.flatnonzero(is_leader)
    out = np.empty(8)
    _heading_metrics(pos, head, np.ascontiguousarray(is_leader), int(leaders[0]), out)
    if pos.shape[0] <= ALL_PAIRS:
        _pair_metrics(pos, float(crash_radius), float(group_radius), out)
    else:
        nearest = np.full(pos.shape[0], np.inf)
        _grid_pair_metrics(pos, float(crash_radius), float(group_radius), nearest, out)
        alone = np.flatnonzero(np.isinf(nearest))  # no other bird within the radii
        if alone.size * pos.shape[0] <= BRUTE_NEAREST:
            _nearest_of(pos, alone, nearest)
        else:
            d, _ = cKDTree(pos).query(pos[alone], k=2)
            nearest[alone] = d[:, 1]
        out[NEAREST] = nearest.mean()
    return out


@njit(cache=True)
def _world_metrics(pos, head, is_leader, leader, crash_radius, group_radius, out, near):
    """World ``w``'s part of :func:`_batch_metrics` (arrays of that world)."""
    _heading_metrics(pos, head, is_leader, leader, out)
    if pos.shape[0] <= ALL_PAIRS:
        _pair_metrics(pos, crash_radius, group_radius, out)
    else:
        near[:] = np.inf
        _grid_pair_metrics(pos, crash_radius, group_radius, near, out)
        _nearest_of(pos, np.flatnonzero(np.isinf(near)), near)


@njit(cache=True, parallel=True)
def _batch_metrics(pos, head, leader, crash_radius, group_radius, out, nearest):
    """:func:`flock_metrics` of B worlds (B, N, ...) into ``out`` (B, 8), in parallel over
    worlds; a lone bird's nearest neighbour by looking at every other bird. Above
    ``ALL_PAIRS`` birds each bird's nearest distance goes into ``nearest`` (B, N) for
    NumPy to average, as :func:`flock_metrics` does (its pairwise sum)."""
    n_worlds, n = head.shape
    is_leader = np.zeros(n, np.bool_)
    is_leader[leader] = True
    for w in prange(n_worlds):
        _world_metrics(
            pos[w], head[w], is_leader, leader, crash_radius, group_radius, out[w], nearest[w]
        )


@njit(cache=True)
def _one_world_metrics(pos, head, leader, crash_radius, group_radius, out, nearest):
    """:func:`_batch_metrics` of a batch of one world, without waking the thread pool (a
    one-world step, as an environment's, would wait on it longer than it computes)."""
    is_leader = np.zeros(head.shape[1], np.bool_)
    is_leader[leader] = True
    _world_metrics(
        pos[0], head[0], is_leader, leader, crash_radius, group_radius, out[0], nearest[0]
    )


def batch_flock_metrics(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    leader: int,
    crash_radius: float,
    group_radius: float,
) -> NDArray[np.float64]:
    """:func:`flock_metrics` of every world of a batch: positions (B, N, 2), headings
    (B, N), bird ``leader`` each world's leader. Returns (B, 8)."""
    b, n = headings.shape
    out = np.empty((b, 8))
    nearest = np.empty((b, n) if n > ALL_PAIRS else (b, 0))
    kernel = _one_world_metrics if b == 1 else _batch_metrics
    kernel(
        np.ascontiguousarray(positions, dtype=np.float64),
        np.ascontiguousarray(headings, dtype=np.float64),
        int(leader),
        float(crash_radius),
        float(group_radius),
        out,
        nearest,
    )
    if n > ALL_PAIRS:
        out[:, NEAREST] = nearest.mean(axis=1)
    return out
