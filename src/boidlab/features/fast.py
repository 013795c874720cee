"""Compiled feature kernels (numba).

``flock-v1`` for every bird and all 91 actions: each bird gathers the birds
that any of its candidates could meet (within the crash radius plus the top
speed, through the cell grid) once, then scores its 91 candidates against
that short list, in parallel over birds. The arithmetic is the reference's,
so the features come out the same (the tests hold them to 1e-9).
Whether these run or the NumPy reference does: :mod:`boidlab.core.backend`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS, N_ACTIONS
from boidlab.core.cells import _grid, _query_cell, _sorted_copy
from boidlab.core.geometry import vector_headings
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


@njit(cache=True, inline="always")
def _linear_greedy(phi, weights, q):
    """The greedy action (lowest index among ties) of w . phi for flock-v1 phi (4, 91);
    the values go into ``q``."""
    n_actions = q.shape[0]
    for a in range(n_actions):
        q[a] = (
            weights[0] * phi[0, a]
            + weights[1] * phi[1, a]
            + weights[2] * phi[2, a]
            + weights[3] * phi[3, a]
        )
    best = 0
    for a in range(1, n_actions):
        if q[a] > q[best]:
            best = a
    return best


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


@njit(cache=True, inline="always")
def _flock_v1_choice(
    b, pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t, dspeeds, grid, sums,
    weights, scratch,
):  # fmt: skip
    """Bird ``b``'s flock-v1 features (into the scratch's ``phi`` (4, 91)) and Q-values
    (its ``q``), and its greedy action; returns the action and the scratch (near, qx and
    qy replaced when they were too short)."""
    near, qx, qy, cx, cy, m1, m2, phi, q = scratch
    near, qx, qy = _flock_v1_bird(
        b, pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t, dspeeds, grid,
        sums, near, qx, qy, cx, cy, m1, m2, phi,
    )  # fmt: skip
    return _linear_greedy(phi, weights, q), (near, qx, qy, cx, cy, m1, m2, phi, q)


@njit(cache=True, inline="always")
def _write_choice(phi, q, best, override, out_max, out_arg, out_chosen, out_phi, m):
    """A bird's greedy value and action into ``out_max[m]`` and ``out_arg[m]``, the
    features of the action taken (``override`` when >= 0) into ``out_chosen[m]`` and,
    when ``out_phi`` has rows, all its features into ``out_phi[m]``."""
    out_max[m] = q[best]
    out_arg[m] = best
    taken = override if override >= 0 else best
    for f in range(4):
        out_chosen[m, f] = phi[f, taken]
    if out_phi.shape[0] > 0:
        for f in range(4):
            for a in range(phi.shape[1]):
                out_phi[m, f, a] = phi[f, a]


@njit(cache=True, parallel=True)
def _flock_v1_all(
    pos,
    head,
    speed,
    pred,
    birds,
    leader,
    radius,
    max_speed,
    sin_t,
    cos_t,
    dspeeds,
    weights,
    override,
    out_phi,
    out_chosen,
    out_max,
    out_arg,
):
    """flock-v1 of every bird in ``birds`` and each of its actions, and what a linear
    Q-function with ``weights`` makes of them: the best value into ``out_max``, the best
    action (lowest index among ties) into ``out_arg``, the features of the action taken
    (``override[m]`` when that is >= 0, else the best) into ``out_chosen`` (M, 4), and,
    when ``out_phi`` has rows, all features into it (M, 4, 91)."""
    grid, sums = _flock_v1_world(pos, pred, radius, max_speed)
    m_birds = birds.shape[0]
    for c in prange((m_birds + CHUNK - 1) // CHUNK):
        scratch = _flock_v1_scratch(dspeeds.shape[0])
        for m in range(c * CHUNK, min((c + 1) * CHUNK, m_birds)):
            best, scratch = _flock_v1_choice(
                birds[m], pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t,
                dspeeds, grid, sums, weights, scratch,
            )  # fmt: skip
            phi, q = scratch[7], scratch[8]
            _write_choice(phi, q, best, override[m], out_max, out_arg, out_chosen, out_phi, m)


_SIN_T = np.sin(np.deg2rad(ACTION_TURNS))
_COS_T = np.cos(np.deg2rad(ACTION_TURNS))


def _run_flock_v1(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    weights: NDArray[np.float64],
    override: NDArray[np.intp] | None,
    keep_all: bool,
    out: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    s, w = snapshot.state, snapshot.world
    m = birds.shape[0]
    if not keep_all:
        out_phi = np.empty((0, 4, N_ACTIONS))
    elif out is not None and out.shape == (m, 4, N_ACTIONS):
        out_phi = out
    else:
        out_phi = np.empty((m, 4, N_ACTIONS))
    out_chosen = np.empty((m, 4))
    out_max = np.empty(m)
    out_arg = np.empty(m, np.int64)
    _flock_v1_all(
        np.ascontiguousarray(s.positions),
        s.headings,
        s.speeds,
        np.ascontiguousarray(snapshot.predicted),
        birds.astype(np.int64),
        snapshot.leader,
        float(w.too_close_radius),
        float(w.max_speed),
        _SIN_T,
        _COS_T,
        ACTION_SPEED_CHANGES,
        np.ascontiguousarray(weights, dtype=np.float64),
        np.full(m, -1, np.int64) if override is None else override.astype(np.int64),
        out_phi,
        out_chosen,
        out_max,
        out_arg,
    )
    return out_phi, out_chosen, out_max, out_arg.astype(np.intp)


def flock_v1_features(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """flock-v1 phi (M, 91, 4), compiled."""
    phi = _run_flock_v1(snapshot, birds, np.zeros(4), None, True)[0]
    return np.ascontiguousarray(phi.transpose(0, 2, 1))


def flock_v1_decide(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    weights: NDArray[np.float64],
    override: NDArray[np.intp] | None = None,
    keep: bool = False,
    out: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """What a linear Q-function on flock-v1 decides, in one pass over the birds:
    the greedy actions (M,) (lowest index among ties), the features (M, 4) of the action
    taken (``override[m]`` where that is >= 0, else the greedy one), the greedy values
    max_a Q (M,), and, with ``keep``, every feature (M, 4, 91) for :func:`decide_again`
    (else an empty array: nothing of size M x 91 is built), written into ``out`` when
    that has the shape."""
    phi, chosen, best, greedy = _run_flock_v1(snapshot, birds, weights, override, keep, out)
    return greedy, chosen, best, phi


@njit(cache=True, parallel=True)
def _batch_flock_v1(
    pos,
    head,
    speed,
    pred,
    birds,
    leader,
    radius,
    max_speed,
    sin_t,
    cos_t,
    dspeeds,
    weights,
    override,
    actions_only,
    out_phi,
    out_chosen,
    out_max,
    out_arg,
):
    """:func:`_flock_v1_all` in each of B worlds (arrays (B, N, ...)), world ``w`` with
    its own ``weights[w]`` and ``override[w]``; outputs (B, M, ...). In parallel over
    worlds; in each world the arithmetic of :func:`_flock_v1_all`, so a world decides
    as it would alone. ``actions_only``: only ``out_arg``, the action taken (the
    override where there is one, its features left uncomputed, else the greedy one)."""
    m_birds = birds.shape[0]
    for w in prange(pos.shape[0]):
        grid, sums = _flock_v1_world(pos[w], pred[w], radius, max_speed)
        scratch = _flock_v1_scratch(dspeeds.shape[0])
        for m in range(m_birds):
            if actions_only and override[w, m] >= 0:
                out_arg[w, m] = override[w, m]
                continue
            best, scratch = _flock_v1_choice(
                birds[m], pos[w], head[w], speed[w], pred[w], leader, radius, max_speed,
                sin_t, cos_t, dspeeds, grid, sums, weights[w], scratch,
            )  # fmt: skip
            if actions_only:
                out_arg[w, m] = best
            else:
                _write_choice(
                    scratch[7], scratch[8], best, override[w, m], out_max[w], out_arg[w],
                    out_chosen[w], out_phi[w] if out_phi.shape[0] > 0 else out_phi[0:0, 0],
                    m,
                )  # fmt: skip


def _run_batch_flock_v1(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    weights: NDArray[np.float64],
    override: NDArray[np.intp],
    actions_only: bool,
    keep_all: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    b, m = override.shape
    out_phi = np.empty((b, m, 4, N_ACTIONS) if keep_all else (0, 0, 4, N_ACTIONS))
    out_chosen = np.empty((b, m, 4))
    out_max = np.empty((b, m))
    out_arg = np.empty((b, m), np.int64)
    _batch_flock_v1(
        np.ascontiguousarray(positions),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        np.ascontiguousarray(predicted),
        birds.astype(np.int64),
        int(leader),
        float(world.too_close_radius),
        float(world.max_speed),
        _SIN_T,
        _COS_T,
        ACTION_SPEED_CHANGES,
        np.ascontiguousarray(weights, dtype=np.float64),
        np.ascontiguousarray(override, dtype=np.int64),
        actions_only,
        out_phi,
        out_chosen,
        out_max,
        out_arg,
    )
    return out_phi, out_chosen, out_max, out_arg.astype(np.intp)


def batch_flock_v1_decide(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    weights: NDArray[np.float64],
    override: NDArray[np.intp],
    keep: bool = False,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`flock_v1_decide` in each of B worlds (positions and predicted places
    (B, N, 2), headings and speeds (B, N)), each with its weights (B, 4) and overrides
    (B, M): the greedy actions (B, M), the taken actions' features (B, M, 4), the
    greedy values (B, M) and, with ``keep``, every feature (B, M, 4, 91)."""
    phi, chosen, best, greedy = _run_batch_flock_v1(
        positions, headings, speeds, predicted, birds, leader, world, weights, override, False, keep
    )
    return greedy, chosen, best, phi


def batch_flock_v1_actions(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    weights: NDArray[np.float64],
    override: NDArray[np.intp],
) -> NDArray[np.intp]:
    """The actions (B, M) of ``birds`` in B worlds (positions and predicted places
    (B, N, 2), headings and speeds (B, N)), each world's linear Q-function on flock-v1
    with its weights (B, 4): ``override`` (B, M) where that is >= 0 (the explorers'
    actions), else the greedy one, as :func:`flock_v1_decide` chooses it."""
    return _run_batch_flock_v1(
        positions, headings, speeds, predicted, birds, leader, world, weights, override, True, False
    )[3]


@njit(cache=True, parallel=True)
def _decide_again(phi, weights, override, out_chosen, out_max, out_arg):
    """The greedy action, its value and the taken action's features from kept features
    phi (M, F, 91) and (new) weights (F,)."""
    m_birds, n_features, n_actions = phi.shape
    for c in prange((m_birds + CHUNK - 1) // CHUNK):
        q = np.empty(n_actions)
        for m in range(c * CHUNK, min((c + 1) * CHUNK, m_birds)):
            for a in range(n_actions):
                q[a] = 0.0
            for f in range(n_features):
                for a in range(n_actions):
                    q[a] += weights[f] * phi[m, f, a]
            best = 0
            for a in range(1, n_actions):
                if q[a] > q[best]:
                    best = a
            out_max[m] = q[best]
            out_arg[m] = best
            taken = override[m] if override[m] >= 0 else best
            for f in range(n_features):
                out_chosen[m, f] = phi[m, f, taken]


def decide_again(
    phi: NDArray[np.float64], weights: NDArray[np.float64], override: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`flock_v1_decide`'s answer for other weights, from the features it kept."""
    m, f, _ = phi.shape
    out_chosen = np.empty((m, f))
    out_max = np.empty(m)
    out_arg = np.empty(m, np.int64)
    _decide_again(
        phi,
        np.ascontiguousarray(weights, dtype=np.float64),
        override.astype(np.int64),
        out_chosen,
        out_max,
        out_arg,
    )
    return out_arg.astype(np.intp), out_chosen, out_max


@njit(cache=True, parallel=True)
def _batch_decide_again(phi, weights, override, out_chosen, out_max, out_arg):
    """:func:`_decide_again` in each of B worlds: phi (B, M, F, 91), weights (B, F),
    override (B, M); the same loops, world ``w`` with ``weights[w]``."""
    n_worlds, m_birds, n_features, n_actions = phi.shape
    for w in prange(n_worlds):
        q = np.empty(n_actions)
        for m in range(m_birds):
            for a in range(n_actions):
                q[a] = 0.0
            for f in range(n_features):
                for a in range(n_actions):
                    q[a] += weights[w, f] * phi[w, m, f, a]
            best = 0
            for a in range(1, n_actions):
                if q[a] > q[best]:
                    best = a
            out_max[w, m] = q[best]
            out_arg[w, m] = best
            taken = override[w, m] if override[w, m] >= 0 else best
            for f in range(n_features):
                out_chosen[w, m, f] = phi[w, m, f, taken]


def batch_decide_again(
    phi: NDArray[np.float64], weights: NDArray[np.float64], override: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`decide_again` in each of B worlds: kept features (B, M, F, 91), each
    world's weights (B, F) and overrides (B, M)."""
    b, m, f, _ = phi.shape
    out_chosen = np.empty((b, m, f))
    out_max = np.empty((b, m))
    out_arg = np.empty((b, m), np.int64)
    _batch_decide_again(
        phi,
        np.ascontiguousarray(weights, dtype=np.float64),
        np.ascontiguousarray(override, dtype=np.int64),
        out_chosen,
        out_max,
        out_arg,
    )
    return out_arg.astype(np.intp), out_chosen, out_max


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
        np.asarray(birds, dtype=np.int64),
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
        np.asarray(birds, dtype=np.int64),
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
        np.asarray(birds, dtype=np.int64),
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
        np.asarray(birds, dtype=np.int64),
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
        index = np.asarray(birds, dtype=np.int64)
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
        phi4 = _run_flock_v1(snapshot, birds, np.zeros(4), None, True)[0]
        out = np.empty((m, N_ACTIONS, 5))
        _with_heading_feature(phi4, head, index, vector_headings(summed), has, ACTION_TURNS, out)
        return out
    pos = np.ascontiguousarray(s.positions)
    head = np.ascontiguousarray(s.headings)
    index = np.asarray(birds, dtype=np.int64)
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


@njit(cache=True, inline="always")
def _mod360(x):
    """``x % 360.0`` (Python's and ``np.mod``'s, to the bit and the sign of zero) without
    the division where x lies in (-360, 720), as headings and their differences do."""
    if 0.0 <= x < 360.0:
        return x + 0.0  # -0.0 becomes 0.0, as the modulo makes it
    if 360.0 <= x < 720.0:
        return x - 360.0  # exact (the two are within a factor 2)
    if -360.0 < x < 0.0:
        return x + 360.0  # the modulo's own last step: fmod leaves x, then adds 360
    return x % 360.0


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
    index = np.asarray(birds, dtype=np.int64)
    summed = np.empty((b, m, 2))
    has = np.empty((b, m), np.bool_)
    out = np.empty((b, m, N_ACTIONS, 5))
    if n > BRUTE_LIMIT:
        _batch_grid_neighbour_headings(pos, head, index, float(world.neighbour_radius), summed, has)
        none = np.full((b, m), -1, np.intp)
        phi4 = batch_flock_v1_decide(
            positions, headings, speeds, predicted, birds, leader, world, np.zeros((b, 4)), none,
            keep=True,
        )[3]  # fmt: skip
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
