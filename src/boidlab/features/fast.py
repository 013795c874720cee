"""Compiled feature kernels (numba).

``flock-v1`` for every bird and all 91 actions: each bird gathers the birds
that any of its candidates could meet (within the crash radius plus the top
speed, through the cell grid) once, then scores its 91 candidates against
that short list, in parallel over birds. The arithmetic is the reference's,
so the features come out the same (the tests hold them to 1e-9).
Whether these run or the NumPy reference does: :mod:`boidlab.core.backend`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS, N_ACTIONS
from boidlab.core.cells import (
    _grid,
    _keep_nearest,
    _knn_grid,
    _query_cell,
    _ring_nearest,
    _sorted_copy,
)
from boidlab.core.compiled import kernel_floats
from boidlab.core.geometry import vector_headings
from boidlab.core.motion import _mod360
from boidlab.core.world import WorldConfig
from boidlab.features.base import MIN_DISTANCE, Snapshot


@njit(cache=True, inline="always")
def _near_list(bx, by, reach, sx, sy, skip, order, starts, nx, ny, x0, y0, inv, out):
    """Birds whose predicted place (``sx``, ``sy``: in cell order) is within ``reach`` of
    (bx, by), into ``out`` as positions in cell order; their count. (bx, by) may lie off
    the grid; its cells are at least ``reach`` wide."""
    count = 0
    gx = _query_cell(bx, x0, inv, nx)
    gy = _query_cell(by, y0, inv, ny)
    lo_x = max(gx - 1, 0)
    hi_x = min(gx + 1, nx - 1)
    if lo_x > hi_x:
        return 0
    r2 = reach * reach
    for oy in range(max(gy - 1, 0), min(gy + 1, ny - 1) + 1):
        for k in range(starts[oy * nx + lo_x], starts[oy * nx + hi_x + 1]):
            ex = bx - sx[k]
            ey = by - sy[k]
            if ex * ex + ey * ey < r2 and order[k] != skip:
                if count < out.shape[0]:
                    out[count] = k
                count += 1
    return count


CHUNK = 32
"""Birds per task of the parallel loop (each task allocates its scratch once)."""


@njit(cache=True, inline="always")
def _flock_v1_bird(
    b,
    pos,
    head,
    speed,
    pred,
    leader,
    radius,
    max_speed,
    sin_t,
    cos_t,
    dspeeds,
    grid,
    sums,
    near,
    qx,
    qy,
    cx,
    cy,
    m1,
    m2,
    phi,
):
    """flock-v1 of bird ``b`` for all 91 actions into ``phi`` (4, 91); the scratch arrays
    (``near``, ``qx``, ``qy`` of any length, the rest (91,)) come from the caller.
    Loops over the actions are the inner ones, so that they run on SIMD lanes.
    Returns ``near`` (replaced when it was too short)."""
    order, starts, nx, ny, x0, y0, inv, sx, sy = grid
    sum_x, sum_y, sum_px, sum_py, others = sums
    reach = radius + max_speed
    bx, by = pos[b, 0], pos[b, 1]
    count = _near_list(bx, by, reach, sx, sy, b, order, starts, nx, ny, x0, y0, inv, near)
    if count > near.shape[0]:
        near = np.empty(2 * count, np.int64)
        count = _near_list(bx, by, reach, sx, sy, b, order, starts, nx, ny, x0, y0, inv, near)
    if count > qx.shape[0]:
        qx = np.empty(near.shape[0])
        qy = np.empty(near.shape[0])
    # Every candidate lies within max_speed of the bird, so a near bird farther than the
    # second-nearest plus twice that can never be one of a candidate's two nearest. The
    # squared distances decide (the square root is monotonic: the same second-nearest,
    # and the bound squared, with room for rounding, keeps every bird it kept).
    e0a = np.inf
    e0b = np.inf
    for k in range(count):
        e0 = (bx - sx[near[k]]) ** 2 + (by - sy[near[k]]) ** 2
        if e0 < e0a:
            e0a, e0b = e0, e0a
        elif e0 < e0b:
            e0b = e0
    limit = np.sqrt(e0b) + 2.0 * max_speed + 1e-9
    bound = limit * limit * (1.0 + 1e-12)
    kept = 0
    for k in range(count):
        j = near[k]
        if (bx - sx[j]) ** 2 + (by - sy[j]) ** 2 <= bound:
            qx[kept] = sx[j]
            qy[kept] = sy[j]
            kept += 1
    rad = np.deg2rad(head[b])
    sh = np.sin(rad)
    ch = np.cos(rad)
    n_actions = dspeeds.shape[0]
    for a in range(n_actions):  # where each action takes the bird (sin/cos of h + turn)
        s = min(max(speed[b] + dspeeds[a], 0.0), max_speed)
        cx[a] = bx + s * (sh * cos_t[a] + ch * sin_t[a])
        cy[a] = by - s * (ch * cos_t[a] - sh * sin_t[a])
    r2 = radius * radius
    for a in range(n_actions):
        m1[a] = r2
        m2[a] = r2
    for k in range(kept):  # the two smallest squared distances under r2, per action
        ox = qx[k]
        oy = qy[k]
        for a in range(n_actions):
            e2 = (cx[a] - ox) ** 2 + (cy[a] - oy) ** 2
            m2[a] = min(m2[a], max(m1[a], e2))
            m1[a] = min(m1[a], e2)
    lx, ly = pos[leader, 0], pos[leader, 1]
    plx, ply = pred[leader, 0], pred[leader, 1]
    now_leader = np.sqrt((bx - lx) ** 2 + (by - ly) ** 2)
    c0x = (sum_x - bx) / others
    c0y = (sum_y - by) / others
    c1x = (sum_px - pred[b, 0]) / others
    c1y = (sum_py - pred[b, 1]) / others
    now_centre = np.sqrt((bx - c0x) ** 2 + (by - c0y) ** 2)
    for a in range(n_actions):
        phi[0, a] = radius / max(np.sqrt(m1[a]), MIN_DISTANCE) if m1[a] < r2 else 0.0
        phi[1, a] = radius / max(np.sqrt(m2[a]), MIN_DISTANCE) if m2[a] < r2 else 0.0
        phi[2, a] = np.sqrt((cx[a] - plx) ** 2 + (cy[a] - ply) ** 2) - now_leader
        phi[3, a] = np.sqrt((cx[a] - c1x) ** 2 + (cy[a] - c1y) ** 2) - now_centre
    return near, qx, qy


@njit(cache=True)
def _flock_v1_world(pos, pred, radius, max_speed):
    """What flock-v1 needs of the whole world: the cell grid of the predicted places
    (cells as wide as the reach, so a bird's near birds lie in its own and the 8
    adjacent, and the predicted places in cell order) and the sums of the positions and
    the predicted places."""
    n = pos.shape[0]
    order, starts, _, nx, ny, x0, y0, inv = _grid(pred, radius + max_speed)
    sx, sy = _sorted_copy(pred, order)
    sum_x = 0.0
    sum_y = 0.0
    sum_px = 0.0
    sum_py = 0.0
    for p in range(n):
        sum_x += pos[p, 0]
        sum_y += pos[p, 1]
        sum_px += pred[p, 0]
        sum_py += pred[p, 1]
    return (order, starts, nx, ny, x0, y0, inv, sx, sy), (
        sum_x,
        sum_y,
        sum_px,
        sum_py,
        float(max(n - 1, 1)),
    )


@njit(cache=True)
def _flock_v1_scratch(n_actions):
    """One task's scratch arrays for :func:`_flock_v1_choice` (near, qx, qy grow)."""
    return (
        np.empty(64, np.int64),
        np.empty(64),
        np.empty(64),
        np.empty(n_actions),
        np.empty(n_actions),
        np.empty(n_actions),
        np.empty(n_actions),
        np.empty((4, n_actions)),
        np.empty(n_actions),
    )


@njit(cache=True)
def _flock_v1_birds(
    lo, hi, birds, pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t, dspeeds,
    grid, sums, out_phi,
):  # fmt: skip
    """flock-v1 of the birds ``birds[lo:hi]`` into ``out_phi[lo:hi]``, one after another
    (each by :func:`_flock_v1_bird`, with one scratch): the serial body of both parallel
    loops below. It is called, not inlined, so numba compiles it once for both, and their
    parallel loops stay small (compiling a parallel loop costs with the size of its body;
    one call a chunk or a world costs nothing measurable)."""
    near, qx, qy, cx, cy, m1, m2, phi, _ = _flock_v1_scratch(dspeeds.shape[0])
    for m in range(lo, hi):
        near, qx, qy = _flock_v1_bird(
            birds[m], pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t,
            dspeeds, grid, sums, near, qx, qy, cx, cy, m1, m2, phi,
        )  # fmt: skip
        out_phi[m] = phi


_SIN_T = np.sin(np.deg2rad(ACTION_TURNS))
_COS_T = np.cos(np.deg2rad(ACTION_TURNS))


@njit(cache=True, parallel=True)
def _flock_v1_features_all(
    pos, head, speed, pred, birds, leader, radius, max_speed, sin_t, cos_t, dspeeds, out_phi
):
    """flock-v1 of every bird in ``birds`` and each of its actions, into ``out_phi``
    (M, 4, 91): in parallel over chunks of birds, each by :func:`_flock_v1_birds`."""
    grid, sums = _flock_v1_world(pos, pred, radius, max_speed)
    m_birds = birds.shape[0]
    for c in prange((m_birds + CHUNK - 1) // CHUNK):
        _flock_v1_birds(
            c * CHUNK, min((c + 1) * CHUNK, m_birds), birds, pos, head, speed, pred, leader,
            radius, max_speed, sin_t, cos_t, dspeeds, grid, sums, out_phi,
        )  # fmt: skip


@njit(cache=True, parallel=True)
def _batch_flock_v1_features_all(
    pos, head, speed, pred, birds, leader, radius, max_speed, sin_t, cos_t, dspeeds, out_phi
):
    """:func:`_flock_v1_features_all` in each of B worlds (arrays (B, N, ...)), into
    ``out_phi`` (B, M, 4, 91), in parallel over worlds."""
    m_birds = birds.shape[0]
    for w in prange(pos.shape[0]):
        grid, sums = _flock_v1_world(pos[w], pred[w], radius, max_speed)
        # np.int64: a literal 0 would compile the callee a second time
        _flock_v1_birds(
            np.int64(0), m_birds, birds, pos[w], head[w], speed[w], pred[w], leader, radius,
            max_speed, sin_t, cos_t, dspeeds, grid, sums, out_phi[w],
        )  # fmt: skip


HOOD = 7
"""Width of a neighbourhood row: the centroid of a bird's nearest now (2) and after the
step (2), the sum of their unit heading vectors (2) and how many there are."""


@njit(cache=True, inline="always")
def _neighbour_sums(pos, pred, head, near_j, found, k, out):
    """The row (:data:`HOOD`) of the neighbours ``near_j[:found]`` (of at most ``k``) at
    ``pos``, ``pred`` and ``head``, into ``out``: summed nearest first from the nearest,
    as the reference sums its k slots (an empty one adds 0.0)."""
    for f in range(6):
        out[f] = 0.0
    for s in range(found):
        j = near_j[s]
        rad = np.deg2rad(head[j])
        values = (pos[j, 0], pos[j, 1], pred[j, 0], pred[j, 1], np.sin(rad), -np.cos(rad))
        for f in range(6):
            out[f] = values[f] if s == 0 else out[f] + values[f]
    if found < k:
        for f in range(6):
            out[f] = out[f] + 0.0
    for f in range(4):
        out[f] = out[f] / max(found, 1)
    out[6] = found


@njit(cache=True, inline="always")
def _nearest_neighbourhood_of(pos, pred, head, b, k, near_d, near_j, out):
    """The row of bird ``b``'s ``k`` nearest other birds by distance (nearest first,
    ties to the lower index: :func:`boidlab.core.cells._keep_nearest`), into ``out``."""
    found = 0
    bx = pos[b, 0]
    by = pos[b, 1]
    for j in range(pos.shape[0] if k > 0 else 0):
        if j != b:
            ex = bx - pos[j, 0]
            ey = by - pos[j, 1]
            found = _keep_nearest(np.sqrt(ex * ex + ey * ey), j, near_d, near_j, found, k)
    _neighbour_sums(pos, pred, head, near_j, found, k, out)


@njit(cache=True, inline="always")
def _sensed_neighbourhood_of(ox, oy, pos, pred, head, seen, k, near_d, near_j, out):
    """The row of the ``k`` nearest of the birds an observer at (ox, oy) sees (``seen``),
    at their sensed places ``pos`` and ``pred`` and headings ``head`` (its view's row),
    by sensed distance (``hypot``, ties to the lower index), into ``out``."""
    found = 0
    for j in range(pos.shape[0] if k > 0 else 0):
        if seen[j]:
            d = np.hypot(pos[j, 0] - ox, pos[j, 1] - oy)
            found = _keep_nearest(d, j, near_d, near_j, found, k)
    _neighbour_sums(pos, pred, head, near_j, found, k, out)


@njit(cache=True, parallel=True)
def _batch_nearest_neighbourhood(pos, pred, head, birds, k, out):
    """:func:`_nearest_neighbourhood_of` for every bird of ``birds`` in each of B worlds
    (arrays (B, N, ...)), into ``out`` (B, M, HOOD), in parallel over chunks of birds."""
    m = birds.shape[0]
    tasks = pos.shape[0] * m
    for c in prange((tasks + CHUNK - 1) // CHUNK):
        near_d = np.empty(max(k, 1))
        near_j = np.empty(max(k, 1), np.int64)
        for t in range(c * CHUNK, min((c + 1) * CHUNK, tasks)):
            w = t // m
            i = t - w * m
            _nearest_neighbourhood_of(
                pos[w], pred[w], head[w], birds[i], k, near_d, near_j, out[w, i]
            )


GRID_FROM = 512
"""From this many birds a world's nearest are found through a grid of cells
(:func:`boidlab.core.cells._ring_nearest`, O(1) a bird) instead of a scan of all."""


@njit(cache=True, parallel=True)
def _grid_nearest_neighbourhood(pos, pred, head, birds, k, out):
    """:func:`_batch_nearest_neighbourhood` of one world (N, ...) through a grid of cells:
    the same neighbours (by the same distances, ties to the lower index) and rows."""
    order, starts, _, nx, ny, x0, y0, inv = _knn_grid(pos)
    sx, sy = _sorted_copy(pos, order)
    m = birds.shape[0]
    for c in prange((m + CHUNK - 1) // CHUNK):
        near_d = np.empty(max(k, 1))
        near_j = np.empty(max(k, 1), np.int64)
        for i in range(c * CHUNK, min((c + 1) * CHUNK, m)):
            b = birds[i]
            found = 0
            if k > 0:
                found = _ring_nearest(
                    pos[b, 0], pos[b, 1], b, k, sx, sy, order, starts, nx, ny, x0, y0, inv,
                    near_d, near_j,
                )  # fmt: skip
            _neighbour_sums(pos, pred, head, near_j, found, k, out[i])


@njit(cache=True, parallel=True)
def _batch_sensed_neighbourhood(own, pos, pred, head, seen, k, out):
    """:func:`_sensed_neighbourhood_of` for every observer (own places (B, M, 2), views
    (B, M, N, ...)), into ``out`` (B, M, HOOD), in parallel over chunks of observers."""
    m = own.shape[1]
    tasks = own.shape[0] * m
    for c in prange((tasks + CHUNK - 1) // CHUNK):
        near_d = np.empty(max(k, 1))
        near_j = np.empty(max(k, 1), np.int64)
        for t in range(c * CHUNK, min((c + 1) * CHUNK, tasks)):
            w = t // m
            i = t - w * m
            _sensed_neighbourhood_of(
                own[w, i, 0], own[w, i, 1], pos[w, i], pred[w, i], head[w, i], seen[w, i],
                k, near_d, near_j, out[w, i],
            )  # fmt: skip


@njit(cache=True, parallel=True)
def _batch_flock_v4_local(
    pos, head, speed, birds, max_speed, hood, target, lead, turns, dspeeds, lead_after,
    margin, out,
):  # fmt: skip
    """flock-v4's last three features (B, M, 91, 3) in each of B worlds: the change,
    under each action, of the distance to the nearest birds' centroid and of the angles
    to their mean heading (``target``, (B, M)) and to the leader's heading (``lead``,
    (B, M), as each bird has it), from each bird's neighbourhood row ``hood``
    (B, M, HOOD); the first two are 0 for a bird with no neighbours. The operations of
    :func:`boidlab.features.flock.local_terms` and ``leader_heading_change`` in their
    order (candidate moves as ``candidate_moves``), so they agree to the bit. With a
    fourth column in ``out`` (B, M, 91, 4), flock-v5's leader closeness there too:
    ``margin`` / distance to where each bird has the leader after the step
    (``lead_after`` (B, M, 2)) inside ``margin``, else 0, as
    :func:`boidlab.features.flock.leader_closeness` computes it."""
    to_rad = np.pi / 180.0
    close = out.shape[3] > 3
    m = birds.shape[0]
    tasks = pos.shape[0] * m
    for t in prange(tasks):
        w = t // m
        i = t - w * m
        b = birds[i]
        bx = pos[w, b, 0]
        by = pos[w, b, 1]
        own = head[w, b]
        has = hood[w, i, 6] > 0
        ex = bx - hood[w, i, 0]
        ey = by - hood[w, i, 1]
        to_now = np.sqrt(ex * ex + ey * ey)
        d = _mod360(own - target[w, i])
        now_mean = min(d, 360.0 - d)
        d = _mod360(own - lead[w, i])
        now_lead = min(d, 360.0 - d)
        last = np.nan
        h = ux = uy = 0.0
        for a in range(turns.shape[0]):
            if turns[a] != last:
                last = turns[a]
                h, ux, uy = _turned(own, last)
            x, y = _moved(bx, by, speed[w, b], dspeeds[a], max_speed, ux, uy)
            ex = x - hood[w, i, 2]
            ey = y - hood[w, i, 3]
            out[w, i, a, 0] = np.sqrt(ex * ex + ey * ey) - to_now if has else 0.0
            d = _mod360(h - target[w, i])
            out[w, i, a, 1] = (min(d, 360.0 - d) - now_mean) * to_rad if has else 0.0
            d = _mod360(h - lead[w, i])
            out[w, i, a, 2] = (min(d, 360.0 - d) - now_lead) * to_rad
            if close:
                ex = x - lead_after[w, i, 0]
                ey = y - lead_after[w, i, 1]
                d = np.sqrt(ex * ex + ey * ey)
                out[w, i, a, 3] = margin / max(d, MIN_DISTANCE) if d < margin else 0.0


def _taken(k: int, n: int) -> int:
    """How many neighbours a bird of a flock of ``n`` looks for: ``k``, at most n - 1."""
    return max(min(int(k), n - 1), 0)


def _neighbourhood_rows(
    positions: NDArray[np.float64],
    predicted: NDArray[np.float64],
    headings: NDArray[np.float64],
    birds: NDArray[np.intp],
    k: int,
) -> NDArray[np.float64]:
    """:func:`_batch_nearest_neighbourhood`'s rows (B, M, HOOD) of B worlds (arrays
    (B, N, ...))."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    pred = np.ascontiguousarray(predicted, dtype=np.float64)
    head = np.ascontiguousarray(headings, dtype=np.float64)
    index = np.asarray(birds).astype(np.int64)
    out = np.empty((pos.shape[0], index.shape[0], HOOD))
    take = _taken(k, pos.shape[1])
    if pos.shape[1] < GRID_FROM:
        _batch_nearest_neighbourhood(pos, pred, head, index, take, out)
        return out
    for w in range(pos.shape[0]):  # a big flock: its grid, world by world
        _grid_nearest_neighbourhood(pos[w], pred[w], head[w], index, take, out[w])
    return out


def nearest_neighbourhood(
    positions: NDArray[np.float64],
    predicted: NDArray[np.float64],
    headings: NDArray[np.float64],
    birds: NDArray[np.intp],
    k: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`boidlab.features.flock.world_neighbourhood`, compiled, of one world
    (positions and predicted places (N, 2), headings (N,)) or each of B worlds (B, N, ...):
    the centroid of each bird's ``k`` nearest others now and after the step (..., M, 2),
    the sum of their unit heading vectors (..., M, 2) and whether it has any (..., M),
    the same numbers as the reference, bit for bit."""
    one = np.ndim(headings) == 1
    if one:
        positions, predicted, headings = positions[None], predicted[None], headings[None]
    rows = _neighbourhood_rows(positions, predicted, headings, birds, k)
    if one:
        rows = rows[0]
    return rows[..., 0:2], rows[..., 2:4], rows[..., 4:6], rows[..., 6] > 0


def _local_from_rows(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    max_speed: float,
    rows: NDArray[np.float64],
    lead: NDArray[np.float64],
    lead_after: NDArray[np.float64] | None = None,
    margin: float = 0.0,
) -> NDArray[np.float64]:
    """:func:`_batch_flock_v4_local` (B, M, 91, 3) from neighbourhood rows, or
    (B, M, 91, 4) with the leader's closeness where ``lead_after`` (B, M, 2) is given;
    the mean heading is NumPy's ``arctan2`` between the kernels, as in the reference."""
    width = 3 if lead_after is None else 4
    out = np.empty((*rows.shape[:2], N_ACTIONS, width))
    after = np.zeros((0, 0, 2)) if lead_after is None else lead_after
    _batch_flock_v4_local(
        np.ascontiguousarray(positions),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        np.asarray(birds).astype(np.int64),
        float(max_speed),
        rows,
        vector_headings(rows[..., 4:6]),
        kernel_floats(lead),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        kernel_floats(after),
        float(margin),
        out,
    )
    return out


def flock_v4_local_features(
    positions: NDArray[np.float64],
    predicted: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    k: int,
    leader_margin: float | None = None,
) -> NDArray[np.float64]:
    """flock-v4's local-centroid, local-heading and leader-heading features
    (B, M, 91, 3) of ``birds`` in each of B worlds (arrays (B, N, ...)), compiled: the
    reference's numbers (:func:`boidlab.features.flock.local_terms` over the ``k``
    nearest, ``leader_heading_change``) to the bit. With ``leader_margin``, flock-v5's
    leader closeness inside it as a fourth (B, M, 91, 4), to the bit of
    :func:`boidlab.features.flock.leader_closeness` at the leader's predicted place."""
    rows = _neighbourhood_rows(positions, predicted, headings, birds, k)
    return _world_local(
        positions, predicted, headings, speeds, birds, leader, world, rows, leader_margin
    )


def _world_local(
    positions: NDArray[np.float64],
    predicted: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    rows: NDArray[np.float64],
    leader_margin: float | None,
) -> NDArray[np.float64]:
    """:func:`flock_v4_local_features` from the neighbourhood ``rows`` it takes."""
    lead = np.broadcast_to(np.asarray(headings)[:, leader, None], rows.shape[:2])
    after = None
    if leader_margin is not None:
        after = np.broadcast_to(np.asarray(predicted)[:, leader, None, :], (*rows.shape[:2], 2))
    return _local_from_rows(
        positions, headings, speeds, birds, world.max_speed, rows, lead, after, leader_margin or 0.0
    )


def flock_v7_features(
    positions: NDArray[np.float64],
    predicted: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    leader_margin: float,
) -> NDArray[np.float64]:
    """flock-v7 (B, M, 91, 7) of ``birds`` in each of B worlds (arrays (B, N, ...)),
    compiled: flock-v5's features, crash-bird 1 and 2 measured from each action's
    outcome with the bird's local flow (over its ``FLOW_NEAREST`` nearest) taken off
    to the others where they are now (:func:`boidlab.features.flock.local_flow`,
    ``flowed_candidates``); the reference's numbers."""
    from boidlab.features.flock import FLOW_NEAREST, NEAREST

    rows = _neighbourhood_rows(positions, predicted, headings, birds, NEAREST)
    local = _world_local(
        positions, predicted, headings, speeds, birds, leader, world, rows, leader_margin
    )
    v1 = batch_flock_v1_features(positions, headings, speeds, predicted, birds, leader, world)
    wide = _neighbourhood_rows(positions, predicted, headings, birds, FLOW_NEAREST)
    flow = _flow_of(wide)
    start = np.array(positions, dtype=np.float64, copy=True)
    start[:, birds] = start[:, birds] - flow
    crash = batch_flock_v1_features(start, headings, speeds, positions, birds, leader, world)
    return np.concatenate([crash[..., :2], v1[..., 2:3], local], axis=-1)


def sensed_flock_v4_local_features(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    view_positions: NDArray[np.float64],
    view_predicted: NDArray[np.float64],
    view_headings: NDArray[np.float64],
    view_seen: NDArray[np.bool_],
    leader: int,
    max_speed: float,
    k: int,
    leader_margin: float | None = None,
) -> NDArray[np.float64]:
    """:func:`flock_v4_local_features` from what each bird senses (views (B, M, N, ...)
    of B worlds (B, N, ...)): the ``k`` nearest of the birds it sees, at their sensed
    places and headings, and the leader's heading as it senses it; the numbers of
    :func:`boidlab.policies.noisy.perceived_neighbourhood` and ``perceived_leader_turn``
    to the bit. With ``leader_margin``, the leader's closeness to where each bird senses
    the leader will be, as a fourth feature."""
    own = np.asarray(positions)[:, birds]
    m = own.shape[1]
    rows = _sensed_rows(own, view_positions, view_predicted, view_headings, view_seen, k)
    lead = np.asarray(view_headings)[:, np.arange(m), leader]
    after = None if leader_margin is None else np.asarray(view_predicted)[:, np.arange(m), leader]
    return _local_from_rows(
        positions, headings, speeds, birds, max_speed, rows, lead, after, leader_margin or 0.0
    )


def _sensed_rows(
    own: NDArray[np.float64],
    view_positions: NDArray[np.float64],
    view_predicted: NDArray[np.float64],
    view_headings: NDArray[np.float64],
    view_seen: NDArray[np.bool_],
    k: int,
) -> NDArray[np.float64]:
    """The neighbourhood rows (B, M, HOOD) of the ``k`` nearest birds each observer at
    ``own`` (B, M, 2) sees, from its view (B, M, N, ...)."""
    rows = np.empty((*own.shape[:2], HOOD))
    _batch_sensed_neighbourhood(
        np.ascontiguousarray(own, dtype=np.float64),
        np.ascontiguousarray(view_positions, dtype=np.float64),
        np.ascontiguousarray(view_predicted, dtype=np.float64),
        kernel_floats(view_headings),
        np.ascontiguousarray(view_seen),
        _taken(k, view_seen.shape[-1]),
        rows,
    )
    return rows


def sensed_local_flow(
    own: NDArray[np.float64],
    view_positions: NDArray[np.float64],
    view_predicted: NDArray[np.float64],
    view_headings: NDArray[np.float64],
    view_seen: NDArray[np.bool_],
    k: int,
) -> NDArray[np.float64]:
    """flock-v7's local flow (B, M, 2) from what each observer at ``own`` (B, M, 2) senses
    (views (B, M, N, ...)): how far the centroid of the ``k`` nearest birds it sees moves
    in the step as it places them, 0 where it sees none; the numbers of
    :func:`boidlab.policies.noisy.perceived_flow` to the bit."""
    return _flow_of(_sensed_rows(own, view_positions, view_predicted, view_headings, view_seen, k))


def _flow_of(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """The local flow (B, M, 2) of neighbourhood rows: their centroid after the step
    less now, 0 where a bird has none (:func:`boidlab.features.flock.local_flow`)."""
    return np.where(rows[..., 6:7] > 0, rows[..., 2:4] - rows[..., 0:2], 0.0)


def flock_v1_inputs(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
) -> tuple[Any, ...]:
    """The first arguments of every flock-v1 kernel (its features alone, or with the
    linear Q's choice), one world's arrays (N, ...) or B worlds' (B, N, ...): the birds'
    arrays contiguous, the deciders, the leader, the too-close radius, the top speed and
    the actions' turn sines and cosines and speed changes."""
    return (
        np.ascontiguousarray(positions),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        np.ascontiguousarray(predicted),
        np.asarray(birds).astype(np.int64),
        int(leader),
        float(world.too_close_radius),
        float(world.max_speed),
        _SIN_T,
        _COS_T,
        ACTION_SPEED_CHANGES,
    )


def snapshot_inputs(snapshot: Snapshot, birds: NDArray[np.intp]) -> tuple[Any, ...]:
    """:func:`flock_v1_inputs` of one world's snapshot."""
    s = snapshot.state
    args = (s.positions, s.headings, s.speeds, snapshot.predicted, birds, snapshot.leader)
    return flock_v1_inputs(*args, snapshot.world)


def _flock_v1_phi(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """flock-v1 phi (M, 4, 91), as the kernels lay it out."""
    out = np.empty((birds.shape[0], 4, N_ACTIONS))
    _flock_v1_features_all(*snapshot_inputs(snapshot, birds), out)
    return out


def flock_v1_features(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """flock-v1 phi (M, 91, 4), compiled."""
    return np.ascontiguousarray(_flock_v1_phi(snapshot, birds).transpose(0, 2, 1))


def _batch_flock_v1_phi(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
) -> NDArray[np.float64]:
    """flock-v1 phi (B, M, 4, 91) in each of B worlds, as the kernels lay it out."""
    out = np.empty((positions.shape[0], birds.shape[0], 4, N_ACTIONS))
    args = (positions, headings, speeds, predicted, birds, leader, world)
    _batch_flock_v1_features_all(*flock_v1_inputs(*args), out)
    return out


def batch_flock_v1_features(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
) -> NDArray[np.float64]:
    """flock-v1 phi (B, M, 91, 4) of ``birds`` in each of B worlds (positions and
    predicted places (B, N, 2), headings and speeds (B, N)), each as
    :func:`flock_v1_features` computes it alone."""
    phi = _batch_flock_v1_phi(positions, headings, speeds, predicted, birds, leader, world)
    return np.ascontiguousarray(phi.transpose(0, 1, 3, 2))


@njit(cache=True, inline="always")
def _turned(heading, turn):
    """The heading after ``turn`` and its unit vector (x, y): the operations of
    :func:`boidlab.core.world.candidate_moves`, in its order. The actions come turn by
    turn (seven speeds each), so the kernels call it once a turn, not once an action."""
    h = (heading + turn) % 360.0
    rad = h * (np.pi / 180.0)
    return h, np.sin(rad), -np.cos(rad)


@njit(cache=True, inline="always")
def _moved(x0, y0, speed, dspeed, max_speed, ux, uy):
    """Where a bird at (x0, y0) ends after changing its speed by ``dspeed`` and flying
    along (ux, uy): :func:`boidlab.core.world.candidate_moves`' operations."""
    s = min(max(speed + dspeed, 0.0), max_speed)
    return x0 + s * ux, y0 + s * uy


@njit(cache=True)
def _follow_v2_all(pos, head, speed, lead_x, lead_y, birds, turns, dspeeds, crash, max_speed, out):
    """follow-v2 for every bird and action: the reference's operations in its order
    (candidate moves as ``candidate_moves``, distances as ``distances``), so the
    features agree to the last bit wherever NumPy's sine is the C library's."""
    for m in range(birds.shape[0]):
        b = birds[m]
        dx = pos[b, 0] - lead_x[0]
        dy = pos[b, 1] - lead_y[0]
        now = np.sqrt(dx * dx + dy * dy)
        last = np.nan
        ux = uy = 0.0
        for a in range(turns.shape[0]):
            if turns[a] != last:
                last = turns[a]
                _, ux, uy = _turned(head[b], last)
            x, y = _moved(pos[b, 0], pos[b, 1], speed[b], dspeeds[a], max_speed, ux, uy)
            ex = x - lead_x[1]
            ey = y - lead_y[1]
            after = np.sqrt(ex * ex + ey * ey)
            inv = crash / max(after, MIN_DISTANCE)
            out[m, a, 0] = after - now
            out[m, a, 1] = inv
            out[m, a, 2] = inv if after < crash else 0.0


def follow_v2_features(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """follow-v2 phi (M, 91, 3), compiled (the NumPy reference's arithmetic)."""
    s, leader = snapshot.state, snapshot.leader
    out = np.empty((birds.shape[0], N_ACTIONS, 3))
    _follow_v2_all(
        np.ascontiguousarray(s.positions),
        np.ascontiguousarray(s.headings),
        np.ascontiguousarray(s.speeds),
        np.array([s.positions[leader, 0], snapshot.predicted[leader, 0]]),
        np.array([s.positions[leader, 1], snapshot.predicted[leader, 1]]),
        np.ascontiguousarray(birds, dtype=np.int64),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        float(snapshot.world.crash_radius),
        float(snapshot.world.max_speed),
        out,
    )
    return out


@njit(cache=True, parallel=True)
def _batch_follow_v2(
    pos, head, speed, lead_x, lead_y, birds, turns, dspeeds, crash, max_speed, out
):
    """:func:`_follow_v2_all` in each of B worlds, in parallel over worlds."""
    for w in prange(pos.shape[0]):
        _follow_v2_all(
            pos[w],
            head[w],
            speed[w],
            lead_x[w],
            lead_y[w],
            birds,
            turns,
            dspeeds,
            crash,
            max_speed,
            out[w],
        )


def batch_follow_v2_features(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
) -> NDArray[np.float64]:
    """:func:`follow_v2_features` (B, M, 91, 3) in each of B worlds (arrays (B, N, ...))."""
    out = np.empty((positions.shape[0], birds.shape[0], N_ACTIONS, 3))
    _batch_follow_v2(
        np.ascontiguousarray(positions),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        np.stack([positions[:, leader, 0], predicted[:, leader, 0]], axis=1),
        np.stack([positions[:, leader, 1], predicted[:, leader, 1]], axis=1),
        np.ascontiguousarray(birds, dtype=np.int64),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        float(world.crash_radius),
        float(world.max_speed),
        out,
    )
    return out


@njit(cache=True)
def _perceived_flock_v1(
    pos, head, speed, birds, seen_pos, seen_pred, seen, leader, radius, max_speed, turns, dspeeds,
    out,
):  # fmt: skip
    """flock-v1 from each observer's own view (``boidlab.policies.noisy``), the
    reference's operations in its order. A bird whose squared distance (rounded) is
    past the radius squared by far more than rounding is not within the radius: its
    distance is not taken."""
    n = seen.shape[1]
    far = radius * radius * (1.0 + 1e-9)
    for m in range(birds.shape[0]):
        b = birds[m]
        ox = pos[b, 0]
        oy = pos[b, 1]
        count = 0
        cx_now = cy_now = cx_next = cy_next = 0.0
        for j in range(n):
            if seen[m, j]:
                count += 1
                cx_now += seen_pos[m, j, 0]
                cy_now += seen_pos[m, j, 1]
                cx_next += seen_pred[m, j, 0]
                cy_next += seen_pred[m, j, 1]
        safe = max(count, 1)
        cx_now /= safe
        cy_now /= safe
        cx_next /= safe
        cy_next /= safe
        ex = seen_pos[m, leader, 0] - ox
        ey = seen_pos[m, leader, 1] - oy
        lead_now = np.sqrt(ex * ex + ey * ey)
        ex = ox - cx_now
        ey = oy - cy_now
        to_now = np.sqrt(ex * ex + ey * ey)
        last = np.nan
        ux = uy = 0.0
        for a in range(turns.shape[0]):
            if turns[a] != last:
                last = turns[a]
                _, ux, uy = _turned(head[b], last)
            x, y = _moved(ox, oy, speed[b], dspeeds[a], max_speed, ux, uy)
            first = np.inf
            second = np.inf
            for j in range(n):
                if seen[m, j]:
                    gx = x - seen_pred[m, j, 0]
                    gy = y - seen_pred[m, j, 1]
                    if gx * gx + gy * gy >= far:  # surely not within the radius: skip
                        continue
                    d = np.hypot(gx, gy)
                    if d < radius:
                        if d < first:
                            second = first
                            first = d
                        elif d < second:
                            second = d
            out[m, a, 0] = radius / max(first, MIN_DISTANCE) if first < np.inf else 0.0
            out[m, a, 1] = radius / max(second, MIN_DISTANCE) if second < np.inf else 0.0
            ex = x - seen_pred[m, leader, 0]
            ey = y - seen_pred[m, leader, 1]
            out[m, a, 2] = np.sqrt(ex * ex + ey * ey) - lead_now
            ex = x - cx_next
            ey = y - cy_next
            out[m, a, 3] = np.sqrt(ex * ex + ey * ey) - to_now if count > 0 else 0.0


def perceived_flock_v1(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    positions: NDArray[np.float64],
    predicted: NDArray[np.float64],
    seen: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """flock-v1 phi (M, 91, 4) from each observer's view: where it sees the others now
    and one step on (M, N, 2) and which it sees (M, N); compiled."""
    s, world = snapshot.state, snapshot.world
    out = np.empty((birds.shape[0], N_ACTIONS, 4))
    _perceived_flock_v1(
        np.ascontiguousarray(s.positions),
        np.ascontiguousarray(s.headings),
        np.ascontiguousarray(s.speeds),
        np.ascontiguousarray(birds, dtype=np.int64),
        np.ascontiguousarray(positions),
        np.ascontiguousarray(predicted),
        np.ascontiguousarray(seen),
        int(snapshot.leader),
        float(world.too_close_radius),
        float(world.max_speed),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        out,
    )
    return out


@njit(cache=True, parallel=True)
def _batch_perceived_flock_v1(
    pos, head, speed, birds, seen_pos, seen_pred, seen, leader, radius, max_speed, turns, dspeeds,
    out,
):  # fmt: skip
    """:func:`_perceived_flock_v1` in each of B worlds, in parallel over worlds."""
    for w in prange(pos.shape[0]):
        _perceived_flock_v1(
            pos[w], head[w], speed[w], birds, seen_pos[w], seen_pred[w], seen[w], leader, radius,
            max_speed, turns, dspeeds, out[w],
        )  # fmt: skip


def batch_perceived_flock_v1(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    seen_positions: NDArray[np.float64],
    seen_predicted: NDArray[np.float64],
    seen: NDArray[np.bool_],
    leader: int,
    world: WorldConfig,
) -> NDArray[np.float64]:
    """:func:`perceived_flock_v1` (B, M, 91, 4) in each of B worlds: the birds' arrays
    (B, N, ...) and each world's views (B, M, N, 2) and (B, M, N)."""
    out = np.empty((positions.shape[0], birds.shape[0], N_ACTIONS, 4))
    _batch_perceived_flock_v1(
        np.ascontiguousarray(positions),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        np.ascontiguousarray(birds, dtype=np.int64),
        np.ascontiguousarray(seen_positions),
        np.ascontiguousarray(seen_predicted),
        np.ascontiguousarray(seen),
        int(leader),
        float(world.too_close_radius),
        float(world.max_speed),
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        out,
    )
    return out


@njit(cache=True)
def _neighbour_headings(pos, head, birds, neighbour_radius, out_sum, out_has):
    """The sum of the unit heading vectors of each bird's neighbours (all pairs, as the
    reference takes them up to ``BRUTE_LIMIT`` birds), in the order NumPy's ``bincount``
    adds them over the sorted pairs: the birds after ``b``, then those before it."""
    to_rad = np.pi / 180.0
    n = pos.shape[0]
    for m in range(birds.shape[0]):
        b = birds[m]
        sx = 0.0
        sy = 0.0
        count = 0
        for k in range(n - 1):
            j = b + 1 + k if b + 1 + k < n else b + 1 + k - n
            lo, hi = min(b, j), max(b, j)
            ex = pos[lo, 0] - pos[hi, 0]
            ey = pos[lo, 1] - pos[hi, 1]
            if np.sqrt(ex * ex + ey * ey) < neighbour_radius:
                rad = head[j] * to_rad
                sx += np.sin(rad)
                sy += -np.cos(rad)
                count += 1
        out_sum[m, 0] = sx
        out_sum[m, 1] = sy
        out_has[m] = count > 0


@njit(cache=True)
def _flock_v2_small(
    pos, head, speed, pred, birds, leader, radius, max_speed, mean, has, turns, dspeeds, out
):
    """flock-v2 of a small flock (all pairs, as the reference takes them up to
    ``BRUTE_LIMIT`` birds) given each bird's neighbours' mean heading, the reference's
    operations in its order."""
    to_rad = np.pi / 180.0
    n = pos.shape[0]
    tx = ty = px = py = 0.0
    for i in range(n):
        tx += pos[i, 0]
        ty += pos[i, 1]
        px += pred[i, 0]
        py += pred[i, 1]
    others = max(n - 1, 1)
    for m in range(birds.shape[0]):
        b = birds[m]
        bx = pos[b, 0]
        by = pos[b, 1]
        ex = bx - pos[leader, 0]
        ey = by - pos[leader, 1]
        lead_now = np.sqrt(ex * ex + ey * ey)
        ex = bx - (tx - bx) / others
        ey = by - (ty - by) / others
        centre_now = np.sqrt(ex * ex + ey * ey)
        c1x = (px - pred[b, 0]) / others
        c1y = (py - pred[b, 1]) / others
        d = (head[b] - mean[m]) % 360.0
        now = min(d, 360.0 - d)
        last = np.nan
        h = ux = uy = 0.0
        for a in range(turns.shape[0]):
            if turns[a] != last:
                last = turns[a]
                h, ux, uy = _turned(head[b], last)
            x, y = _moved(bx, by, speed[b], dspeeds[a], max_speed, ux, uy)
            first = np.inf
            second = np.inf
            for j in range(n):
                if j != b:
                    ex = x - pred[j, 0]
                    ey = y - pred[j, 1]
                    dj = np.sqrt(ex * ex + ey * ey)
                    if dj < first:
                        second = first
                        first = dj
                    elif dj < second:
                        second = dj
            out[m, a, 0] = radius / max(first, MIN_DISTANCE) if first < radius else 0.0
            out[m, a, 1] = radius / max(second, MIN_DISTANCE) if second < radius else 0.0
            ex = x - pred[leader, 0]
            ey = y - pred[leader, 1]
            out[m, a, 2] = np.sqrt(ex * ex + ey * ey) - lead_now
            ex = x - c1x
            ey = y - c1y
            out[m, a, 3] = np.sqrt(ex * ex + ey * ey) - centre_now
            d = (h - mean[m]) % 360.0
            out[m, a, 4] = (min(d, 360.0 - d) - now) * to_rad if has[m] else 0.0


def flock_v2_features(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """flock-v2 phi (M, 91, 5). For a flock small enough that the reference takes all
    pairs, one kernel does the reference's operations in its order; the neighbours' mean
    heading is NumPy's own ``arctan2`` (its SIMD arctangent is not the C library's),
    between the two compiled calls. Above that, the flock-v1 kernel (:func:`flock_v1_features`,
    to rounding the reference) and the heading feature from the neighbours the grid of
    cells finds, summed in the reference's order."""
    from boidlab.core.neighbours import BRUTE_LIMIT

    s, world = snapshot.state, snapshot.world
    m = birds.shape[0]
    if s.n > BRUTE_LIMIT:
        index = np.ascontiguousarray(birds, dtype=np.int64)
        head = np.ascontiguousarray(s.headings)
        summed = np.empty((m, 2))
        has = np.empty(m, np.bool_)
        _grid_neighbour_headings(
            np.ascontiguousarray(s.positions),
            head,
            index,
            float(world.neighbour_radius),
            summed,
            has,
        )
        phi4 = _flock_v1_phi(snapshot, birds)
        out = np.empty((m, N_ACTIONS, 5))
        _with_heading_feature(phi4, head, index, vector_headings(summed), has, ACTION_TURNS, out)
        return out
    pos = np.ascontiguousarray(s.positions)
    head = np.ascontiguousarray(s.headings)
    index = np.ascontiguousarray(birds, dtype=np.int64)
    summed = np.empty((m, 2))
    has = np.empty(m, np.bool_)
    _neighbour_headings(pos, head, index, float(world.neighbour_radius), summed, has)
    mean = vector_headings(summed)
    out = np.empty((m, N_ACTIONS, 5))
    _flock_v2_small(
        pos,
        head,
        np.ascontiguousarray(s.speeds),
        np.ascontiguousarray(snapshot.predicted),
        index,
        int(snapshot.leader),
        float(world.too_close_radius),
        float(world.max_speed),
        mean,
        has,
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        out,
    )
    return out


@njit(cache=True)
def _grid_neighbour_headings(pos, head, birds, neighbour_radius, out_sum, out_has):
    """:func:`_neighbour_headings` for a flock the reference takes from the grid of cells
    (above ``BRUTE_LIMIT`` birds): the same neighbours (squared distance against the
    squared radius, as ``grid_pairs`` keeps a pair) and their heading vectors summed in
    the reference's order (``np.bincount`` over the sorted pairs: the neighbours after
    the bird, then those before it, each in index order)."""
    to_rad = np.pi / 180.0
    n = pos.shape[0]
    ux = np.empty(n)
    uy = np.empty(n)
    for j in range(n):  # each bird's heading vector, once (heading_vectors' operations)
        rad = head[j] * to_rad
        ux[j] = np.sin(rad)
        uy[j] = -np.cos(rad)
    order, starts, _, nx, ny, x0, y0, inv = _grid(pos, neighbour_radius)
    r2 = neighbour_radius * neighbour_radius
    found = np.empty(n, np.int64)
    for m in range(birds.shape[0]):
        b = birds[m]
        cx = _query_cell(pos[b, 0], x0, inv, nx)
        cy = _query_cell(pos[b, 1], y0, inv, ny)
        lo = max(cx - 1, 0)
        hi = min(cx + 1, nx - 1)
        count = 0
        for oy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            for k in range(starts[oy * nx + lo], starts[oy * nx + hi + 1]):
                j = order[k]
                if j == b:
                    continue
                first, last = min(b, j), max(b, j)
                ex = pos[first, 0] - pos[last, 0]
                ey = pos[first, 1] - pos[last, 1]
                if ex * ex + ey * ey < r2:
                    found[count] = j
                    count += 1
        near = np.sort(found[:count])
        sx = 0.0
        sy = 0.0
        for after in (True, False):
            for k in range(count):
                j = near[k]
                if (j > b) == after:
                    sx += ux[j]
                    sy += uy[j]
        out_sum[m, 0] = sx
        out_sum[m, 1] = sy
        out_has[m] = count > 0


@njit(cache=True)
def _with_heading_feature(phi4, head, birds, mean, has, turns, out):
    """flock-v2 (M, 91, 5) from flock-v1's features (M, 4, 91) and each bird's
    neighbours' mean heading: the reference's heading feature, its operations in order."""
    to_rad = np.pi / 180.0
    for m in range(birds.shape[0]):
        b = birds[m]
        d = _mod360(head[b] - mean[m])
        now = min(d, 360.0 - d)
        for a in range(turns.shape[0]):
            for f in range(4):
                out[m, a, f] = phi4[m, f, a]
            d = _mod360(_mod360(head[b] + turns[a]) - mean[m])
            out[m, a, 4] = (min(d, 360.0 - d) - now) * to_rad if has[m] else 0.0


@njit(cache=True, parallel=True)
def _batch_grid_neighbour_headings(pos, head, birds, neighbour_radius, out_sum, out_has):
    """:func:`_grid_neighbour_headings` in each of B worlds, in parallel over worlds."""
    for w in prange(pos.shape[0]):
        _grid_neighbour_headings(pos[w], head[w], birds, neighbour_radius, out_sum[w], out_has[w])


@njit(cache=True, parallel=True)
def _batch_with_heading_feature(phi4, head, birds, mean, has, turns, out):
    """:func:`_with_heading_feature` in each of B worlds, in parallel over worlds."""
    for w in prange(phi4.shape[0]):
        _with_heading_feature(phi4[w], head[w], birds, mean[w], has[w], turns, out[w])


@njit(cache=True, parallel=True)
def _batch_neighbour_headings(pos, head, birds, neighbour_radius, out_sum, out_has):
    """:func:`_neighbour_headings` in each of B worlds, in parallel over worlds."""
    for w in prange(pos.shape[0]):
        _neighbour_headings(pos[w], head[w], birds, neighbour_radius, out_sum[w], out_has[w])


@njit(cache=True, parallel=True)
def _batch_flock_v2_small(
    pos, head, speed, pred, birds, leader, radius, max_speed, mean, has, turns, dspeeds, out
):
    """:func:`_flock_v2_small` in each of B worlds, in parallel over worlds."""
    for w in prange(pos.shape[0]):
        _flock_v2_small(
            pos[w], head[w], speed[w], pred[w], birds, leader, radius, max_speed, mean[w],
            has[w], turns, dspeeds, out[w],
        )  # fmt: skip


def batch_flock_v2_features(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
) -> NDArray[np.float64]:
    """:func:`flock_v2_features` (B, M, 91, 5) in each of B worlds (arrays (B, N, ...)),
    as each world alone computes them."""
    from boidlab.core.neighbours import BRUTE_LIMIT

    (b, n), m = headings.shape, birds.shape[0]
    pos = np.ascontiguousarray(positions)
    head = np.ascontiguousarray(headings)
    index = np.ascontiguousarray(birds, dtype=np.int64)
    summed = np.empty((b, m, 2))
    has = np.empty((b, m), np.bool_)
    out = np.empty((b, m, N_ACTIONS, 5))
    if n > BRUTE_LIMIT:
        _batch_grid_neighbour_headings(pos, head, index, float(world.neighbour_radius), summed, has)
        phi4 = _batch_flock_v1_phi(positions, headings, speeds, predicted, birds, leader, world)
        mean = vector_headings(summed)  # NumPy's arctangent, as alone
        _batch_with_heading_feature(phi4, head, index, mean, has, ACTION_TURNS, out)
        return out
    _batch_neighbour_headings(pos, head, index, float(world.neighbour_radius), summed, has)
    mean = vector_headings(summed)  # NumPy's arctangent, as alone
    _batch_flock_v2_small(
        pos,
        head,
        np.ascontiguousarray(speeds),
        np.ascontiguousarray(predicted),
        index,
        int(leader),
        float(world.too_close_radius),
        float(world.max_speed),
        mean,
        has,
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        out,
    )
    return out
