"""The Reynolds flock step compiled with numba: each bird scans only the grid cells
around it, the urges of :mod:`boidlab.policies.flock_rules` summed bird by bird.

The arithmetic is the reference's; only the order of the sums differs, so the
controls agree to rounding (the tests hold them to 1e-9). The scan over the
candidates is written without branches, over slices (so that its loads are plain
vector loads, not gathers), and compiled with reassociation allowed
(:data:`SCAN_MATH`), so that it runs on SIMD lanes. On the grid (one world) the three
runs of cells around a cell are copied once into one contiguous block that every
bird of the cell scans in one pass. The order of every sum is fixed by the cell
order, never by the number of threads, so a step is the same bit for bit on 1
thread or 16.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.cells import _grid, _keep_nearest
from boidlab.core.motion import _heading_vector, _integrate, _mod360, _motion, _move
from boidlab.core.neighbours import check_topological, topological_pairs
from boidlab.core.world import FlockState, WorldConfig
from boidlab.features.base import MIN_DISTANCE, Snapshot

SCAN_MATH = {"reassoc", "contract", "nsz", "arcp"}
"""LLVM fast-math flags of the scans: reorder and fuse sums, no NaN or inf assumptions."""


@njit(cache=True, inline="always")
def _scan(px, py, lo, hi, skip, sx, sy, vx, vy, flock, r2, sep_d, sep_w, sums):
    """Add the birds ``lo..hi-1`` of the sorted arrays (all but ``skip``) that are closer
    than sqrt(r2) to a bird's neighbour sums (count, velocity x/y, position x/y,
    separation x/y); ``flock[k]`` is 1 for a bird flocked with, 0 for the leader.

    Branchless: every candidate computes its terms and a far one adds zeros.
    """
    count, svx, svy, spx, spy, sepx, sepy = sums
    # slices, so that the loop runs from 0 and its loads are plain vector loads
    xs, ys, us, ws, fs = sx[lo:hi], sy[lo:hi], vx[lo:hi], vy[lo:hi], flock[lo:hi]
    own = skip - lo
    for k in range(xs.shape[0]):
        x, y = xs[k], ys[k]
        ex = px - x
        ey = py - y
        e2 = ex * ex + ey * ey
        near = (e2 < r2) and (k != own)
        d = max(np.sqrt(e2), MIN_DISTANCE)
        f = fs[k] if near else 0.0
        count += f
        svx += f * us[k]
        svy += f * ws[k]
        spx += f * x
        spy += f * y
        push = sep_w * (sep_d / d - 1.0) / d if (near and d < sep_d) else 0.0
        sepx += ex * push
        sepy += ey * push
    return count, svx, svy, spx, spy, sepx, sepy


@njit(cache=True, inline="always")
def _listed_scan(px, py, near_j, found, sx, sy, vx, vy, flock, sep_d, sep_w, bx, by, bu, bw, bf):
    """A bird's neighbour sums over the birds ``near_j[:found]`` (its topological
    neighbours, whatever their distance): copied into the block ``b*``, then
    :func:`_scan` over it with no radius."""
    for m in range(found):
        j = near_j[m]
        bx[m] = sx[j]
        by[m] = sy[j]
        bu[m] = vx[j]
        bw[m] = vy[j]
        bf[m] = flock[j]
    sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return _scan(px, py, 0, found, -1, bx, by, bu, bw, bf, np.inf, sep_d, sep_w, sums)


@njit(cache=True, parallel=True, fastmath=SCAN_MATH)
def _listed_rules(
    pos,
    vel,
    head,
    speed,
    slot,
    leader,
    near,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    out_turn,
    out_dspeed,
):
    """The controls of every bird with ``slot[b] >= 0`` into ``out_*[slot[b]]``, each
    flocking with the birds of its row of ``near`` (N, k): the topological flock.
    In :data:`BLOCKS` shares of the birds, in parallel; every bird's sums are its own,
    so nothing depends on the number of threads."""
    n, k = near.shape
    sx, sy = pos[:, 0].copy(), pos[:, 1].copy()
    vx, vy = vel[:, 0].copy(), vel[:, 1].copy()
    flock = np.ones(n)
    flock[leader] = 0.0  # the leader is followed, not flocked with
    sep_d, sep_w = params[6], params[7]
    lx, ly = pos[leader, 0], pos[leader, 1]
    lvx, lvy = vel[leader, 0], vel[leader, 1]
    for share in prange(BLOCKS):
        bx, by, bu, bw, bf = np.empty(k), np.empty(k), np.empty(k), np.empty(k), np.empty(k)
        for b in range(share * n // BLOCKS, (share + 1) * n // BLOCKS):
            m = slot[b]
            if m < 0:
                continue
            sums = _listed_scan(
                sx[b], sy[b], near[b], k, sx, sy, vx, vy, flock, sep_d, sep_w, bx, by, bu, bw, bf
            )
            out_turn[m], out_dspeed[m] = _finish(
                sums,
                sx[b],
                sy[b],
                lx,
                ly,
                lvx,
                lvy,
                head[b],
                speed[b],
                params,
                max_speed,
                max_turn,
                max_dspeed,
            )


@njit(cache=True, inline="always")
def _finish(
    sums, px, py, lx, ly, lvx, lvy, head_b, speed_b, params, max_speed, max_turn, max_dspeed
):
    """A bird's turn and speed change from its neighbour sums (the reference's arithmetic)."""
    count, svx, svy, spx, spy, desx, desy = sums
    fd, seek_gain, seek_max, lead_w0, align_w, coh_gain, _, _ = params
    if count > 0:
        desx += align_w * svx / count + coh_gain * (spx / count - px)
        desy += align_w * svy / count + coh_gain * (spy / count - py)
        lead_w = lead_w0
    else:
        lead_w = lead_w0 + align_w
    tx = lx - px
    ty = ly - py
    gap = max(np.sqrt(tx * tx + ty * ty), MIN_DISTANCE)
    pull = min(seek_gain * max(gap - fd, 0.0), seek_max)
    desx += lead_w * lvx + pull / gap * tx
    desy += lead_w * lvy + pull / gap * ty
    want_speed = min(np.sqrt(desx * desx + desy * desy), max_speed)
    want_head = _mod360(np.rad2deg(np.arctan2(desx, -desy)))
    turn = _mod360((want_head - head_b) + 180.0) - 180.0
    return min(max(turn, -max_turn), max_turn), min(
        max(want_speed - speed_b, -max_dspeed), max_dspeed
    )


@njit(cache=True, inline="always")
def _around(gx, gy, nx, ny):
    """The columns and rows (first and last, on the grid) of cell (gx, gy) and its 8
    neighbours."""
    return max(gx - 1, 0), min(gx + 1, nx - 1), max(gy - 1, 0), min(gy + 1, ny - 1)


@njit(cache=True, inline="always")
def _gather_block(starts, nx, ny, gx, gy, sx, sy, vx, vy, flock, bx, by, bu, bw, bf):
    """Copy the three runs (rows of three adjacent cells) around cell (gx, gy) into one
    contiguous block ``b*``; the block's length, and where the cell's own row begins in
    it less that row's start in the sorted arrays (a bird ``a`` of the cell is at
    ``a + shift`` in the block)."""
    lo_x, hi_x, lo_y, hi_y = _around(gx, gy, nx, ny)
    t = 0
    shift = 0
    for oy in range(lo_y, hi_y + 1):
        lo, hi = starts[oy * nx + lo_x], starts[oy * nx + hi_x + 1]
        if oy == gy:
            shift = t - lo
        for k in range(lo, hi):
            bx[t] = sx[k]
            by[t] = sy[k]
            bu[t] = vx[k]
            bw[t] = vy[k]
            bf[t] = flock[k]
            t += 1
    return t, shift


@njit(cache=True, inline="always")
def _block_size(starts, nx, ny, gx, gy):
    """How many birds the three runs around cell (gx, gy) hold."""
    lo_x, hi_x, lo_y, hi_y = _around(gx, gy, nx, ny)
    t = 0
    for oy in range(lo_y, hi_y + 1):
        t += starts[oy * nx + hi_x + 1] - starts[oy * nx + lo_x]
    return t


BLOCKS = 64
"""Shares of the flock (equal in birds, whole cells) that the grid kernel hands to
threads; a fixed number, so that nothing depends on how many threads there are."""


@njit(cache=True, parallel=True, fastmath=SCAN_MATH)
def _flock_rules(
    pos,
    vel,
    head,
    speed,
    slot,
    leader,
    radius,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    out_turn,
    out_dspeed,
):
    """The controls of every bird with ``slot[b] >= 0`` into ``out_*[slot[b]]``.

    Birds are sorted by cell; the flock is cut into :data:`BLOCKS` shares of whole
    cells, equal in birds, in parallel. For each cell the three runs around it are
    copied into one contiguous block, and each bird of the cell scans that block in
    one pass (one long SIMD loop instead of three short ones). The order of every
    sum is the block's, whatever the number of threads.
    """
    order, starts, _, nx, ny, _, _, _ = _grid(pos, radius)
    n = pos.shape[0]
    sx = np.empty(n)
    sy = np.empty(n)
    vx = np.empty(n)
    vy = np.empty(n)
    flock = np.empty(n)
    for k in prange(n):
        o = order[k]
        sx[k] = pos[o, 0]
        sy[k] = pos[o, 1]
        vx[k] = vel[o, 0]
        vy[k] = vel[o, 1]
        flock[k] = 0.0 if o == leader else 1.0  # the leader is followed, not flocked with
    sep_d, sep_w = params[6], params[7]
    r2 = radius * radius
    lx, ly = pos[leader, 0], pos[leader, 1]
    lvx, lvy = vel[leader, 0], vel[leader, 1]
    n_cells = nx * ny
    for share in prange(BLOCKS):
        # the cells whose first bird falls in this share's equal part of the flock
        c0 = np.searchsorted(starts[:n_cells], share * n // BLOCKS, side="left")
        c1 = np.searchsorted(starts[:n_cells], (share + 1) * n // BLOCKS, side="left")
        if share == BLOCKS - 1:
            c1 = n_cells
        cap = 0
        for c in range(c0, c1):
            if starts[c + 1] > starts[c]:
                gy, gx = divmod(c, nx)
                cap = max(cap, _block_size(starts, nx, ny, gx, gy))
        bx, by, bu, bw, bf = (
            np.empty(cap),
            np.empty(cap),
            np.empty(cap),
            np.empty(cap),
            np.empty(cap),
        )
        for c in range(c0, c1):
            if starts[c + 1] == starts[c]:
                continue
            gy, gx = divmod(c, nx)
            t, shift = _gather_block(
                starts, nx, ny, gx, gy, sx, sy, vx, vy, flock, bx, by, bu, bw, bf
            )
            for a in range(starts[c], starts[c + 1]):
                b = order[a]
                m = slot[b]
                if m < 0:
                    continue
                px, py = sx[a], sy[a]
                sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                sums = _scan(px, py, 0, t, a + shift, bx, by, bu, bw, bf, r2, sep_d, sep_w, sums)
                out_turn[m], out_dspeed[m] = _finish(
                    sums,
                    px,
                    py,
                    lx,
                    ly,
                    lvx,
                    lvy,
                    head[b],
                    speed[b],
                    params,
                    max_speed,
                    max_turn,
                    max_dspeed,
                )


def _rules_controls(
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    head: NDArray[np.float64],
    speed: NDArray[np.float64],
    slot: NDArray[np.int64],
    leader: int,
    radius: float,
    max_speed: float,
    params: NDArray[np.float64],
    topological: int,
    max_turn: float,
    max_dspeed: float,
    out_turn: NDArray[np.float64],
    out_dspeed: NDArray[np.float64],
) -> None:
    """One world's controls into ``out_*``: the grid kernel for a metric flock, the
    listed one over each bird's k nearest (found by :func:`topological_pairs`, the
    reference's search) for a topological one."""
    if topological:
        n = pos.shape[0]
        near = np.ascontiguousarray(topological_pairs(pos, topological)[1].reshape(n, topological))
        _listed_rules(
            pos, vel, head, speed, slot, int(leader), near.astype(np.int64), float(max_speed),
            params, float(max_turn), float(max_dspeed), out_turn, out_dspeed,
        )  # fmt: skip
        return
    _flock_rules(
        pos, vel, head, speed, slot, int(leader), float(radius), float(max_speed), params,
        float(max_turn), float(max_dspeed), out_turn, out_dspeed,
    )  # fmt: skip


def flock_rules_controls(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    params: NDArray[np.float64],
    topological: int,
    max_turn: float,
    max_dspeed: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Turns and speed changes (M,) of the Reynolds flock for ``birds`` (metric, or
    with each bird's ``topological`` nearest if that is not 0)."""
    state, world = snapshot.state, snapshot.world
    m = birds.shape[0]
    turns = np.empty(m)
    dspeeds = np.empty(m)
    slot = np.full(state.n, -1, np.int64)
    slot[birds] = np.arange(m)
    _rules_controls(
        np.ascontiguousarray(snapshot.predicted),
        np.ascontiguousarray(state.velocities),
        state.headings,
        state.speeds,
        slot,
        snapshot.leader,
        world.neighbour_radius,
        world.max_speed,
        params,
        topological,
        max_turn,
        max_dspeed,
        turns,
        dspeeds,
    )
    return turns, dspeeds


def rules_step(
    state: FlockState,
    world: WorldConfig,
    leader: int,
    params: NDArray[np.float64],
    topological: int,
    max_turn: float,
    max_dspeed: float,
    leader_turn: float = 0.0,
    leader_speed_change: float = 0.0,
) -> FlockState:
    """The next state of a Reynolds flock in one compiled call: every bird but the
    leader flocks, the leader turns and changes speed as given, all move at once."""
    n = state.n
    head = np.ascontiguousarray(state.headings)
    speed = np.ascontiguousarray(state.speeds)
    vel, pred = _motion(
        np.ascontiguousarray(state.positions), head, speed, world.predict_others != "current"
    )
    turn, dspeed = np.empty(n), np.empty(n)
    slot = np.arange(n)
    slot[leader] = -1
    _rules_controls(
        pred,
        vel,
        head,
        speed,
        slot,
        leader,
        world.neighbour_radius,
        world.max_speed,
        params,
        topological,
        max_turn,
        max_dspeed,
        turn,
        dspeed,
    )
    turn[leader] = leader_turn
    dspeed[leader] = leader_speed_change
    pos, new_head, new_speed = np.empty((n, 2)), np.empty(n), np.empty(n)
    _integrate(
        state.positions,
        head,
        speed,
        turn,
        dspeed,
        float(world.max_speed),
        pos,
        new_head,
        new_speed,
    )
    return FlockState(pos, new_head, new_speed, state.roles)


@njit(cache=True, inline="always")
def _world_controls(
    sx,
    sy,
    vx,
    vy,
    flock,
    head,
    speed,
    leader,
    r2,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    turn,
    dspeed,
):
    """The Reynolds controls of one small world, all pairs (the leader's left at 0)."""
    n = head.shape[0]
    sep_d, sep_w = params[6], params[7]
    for b in range(n):
        turn[b] = 0.0
        dspeed[b] = 0.0
        if b == leader:
            continue
        sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        sums = _scan(sx[b], sy[b], 0, n, b, sx, sy, vx, vy, flock, r2, sep_d, sep_w, sums)
        turn[b], dspeed[b] = _finish(
            sums, sx[b], sy[b], sx[leader], sy[leader], vx[leader], vy[leader], head[b],
            speed[b], params, max_speed, max_turn, max_dspeed,
        )  # fmt: skip


@njit(cache=True, inline="always")
def _world_topological(
    sx,
    sy,
    vx,
    vy,
    flock,
    head,
    speed,
    leader,
    k,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    turn,
    dspeed,
    scratch,
    near_j,
):
    """:func:`_world_controls` for a topological flock: each bird's k nearest, found
    over all pairs (``scratch`` (6, k) and ``near_j`` (k,) the room to find and copy
    them)."""
    n = head.shape[0]
    sep_d, sep_w = params[6], params[7]
    near_d, bx, by, bu = scratch[0], scratch[1], scratch[2], scratch[3]
    bw, bf = scratch[4], scratch[5]
    for b in range(n):
        turn[b] = 0.0
        dspeed[b] = 0.0
        if b == leader:
            continue
        found = 0
        for j in range(n):
            if j != b:
                ex = sx[j] - sx[b]
                ey = sy[j] - sy[b]
                found = _keep_nearest(np.sqrt(ex * ex + ey * ey), j, near_d, near_j, found, k)
        sums = _listed_scan(
            sx[b], sy[b], near_j, found, sx, sy, vx, vy, flock, sep_d, sep_w, bx, by, bu, bw, bf
        )
        turn[b], dspeed[b] = _finish(
            sums, sx[b], sy[b], sx[leader], sy[leader], vx[leader], vy[leader], head[b],
            speed[b], params, max_speed, max_turn, max_dspeed,
        )  # fmt: skip


@njit(cache=True, inline="always")
def _world_motion(pos, head, speed, leader, extrapolate, sx, sy, vx, vy, flock):
    """Velocities, predicted places and the flocking flags of one world, as arrays."""
    for p in range(head.shape[0]):
        hx, hy = _heading_vector(head[p])
        vx[p] = speed[p] * hx
        vy[p] = speed[p] * hy
        sx[p] = pos[p, 0] + vx[p] if extrapolate else pos[p, 0]
        sy[p] = pos[p, 1] + vy[p] if extrapolate else pos[p, 1]
        flock[p] = 0.0 if p == leader else 1.0


@njit(cache=True, parallel=True, fastmath=SCAN_MATH)
def _batch_rules(
    pos, vel, head, speed, leader, radius, k, max_speed, params, max_turn, max_dspeed, turn, dspeed
):
    """The Reynolds controls of B independent worlds (B, N, ...), in parallel over worlds."""
    n_worlds, n = head.shape
    r2 = radius * radius
    rooms = n_worlds if k else 1  # room for the k nearest: one allocation a call
    scratch = np.empty((rooms, 6, max(k, 1)))
    near_j = np.empty((rooms, max(k, 1)), np.int64)
    for w in prange(n_worlds):
        sx, sy = pos[w, :, 0].copy(), pos[w, :, 1].copy()
        vx, vy = vel[w, :, 0].copy(), vel[w, :, 1].copy()
        flock = np.ones(n)
        flock[leader] = 0.0
        if k == 0:
            _world_controls(
                sx, sy, vx, vy, flock, head[w], speed[w], leader, r2, max_speed, params,
                max_turn, max_dspeed, turn[w], dspeed[w],
            )  # fmt: skip
        else:
            _world_topological(
                sx, sy, vx, vy, flock, head[w], speed[w], leader, k, max_speed, params,
                max_turn, max_dspeed, turn[w], dspeed[w], scratch[w], near_j[w],
            )  # fmt: skip


@njit(cache=True, parallel=True, fastmath=SCAN_MATH)
def _batch_step(
    pos,
    head,
    speed,
    leader,
    extrapolate,
    radius,
    k,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    leader_turn,
    leader_dspeed,
    out_pos,
    out_head,
    out_speed,
):
    """One whole step of B independent Reynolds worlds, each leader turning and changing
    speed as ``leader_turn`` and ``leader_dspeed`` (B,) say."""
    n_worlds, n = head.shape
    r2 = radius * radius
    rooms = n_worlds if k else 1  # room for the k nearest: one allocation a call
    scratch = np.empty((rooms, 6, max(k, 1)))
    near_j = np.empty((rooms, max(k, 1)), np.int64)
    for w in prange(n_worlds):
        sx, sy, vx, vy, flock = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        turn, dspeed = np.empty(n), np.empty(n)
        _world_motion(pos[w], head[w], speed[w], leader, extrapolate, sx, sy, vx, vy, flock)
        if k == 0:
            _world_controls(
                sx, sy, vx, vy, flock, head[w], speed[w], leader, r2, max_speed, params,
                max_turn, max_dspeed, turn, dspeed,
            )  # fmt: skip
        else:
            _world_topological(
                sx, sy, vx, vy, flock, head[w], speed[w], leader, k, max_speed, params,
                max_turn, max_dspeed, turn, dspeed, scratch[w], near_j[w],
            )  # fmt: skip
        turn[leader] = leader_turn[w]
        dspeed[leader] = leader_dspeed[w]
        _move(
            pos[w],
            head[w],
            speed[w],
            turn,
            dspeed,
            max_speed,
            out_pos[w],
            out_head[w],
            out_speed[w],
        )


def batch_rules_controls(
    predicted: NDArray[np.float64],
    velocities: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    leader: int,
    neighbour_radius: float,
    max_speed: float,
    params: NDArray[np.float64],
    topological: int,
    max_turn: float,
    max_dspeed: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Turns and speed changes (B, N) of the Reynolds flock in B worlds (0 for the
    leader), metric or with each bird's ``topological`` nearest."""
    shape = headings.shape
    if topological:
        check_topological(topological, shape[1])
    turns = np.empty(shape)
    dspeeds = np.empty(shape)
    _batch_rules(
        np.ascontiguousarray(predicted),
        np.ascontiguousarray(velocities),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        int(leader),
        float(neighbour_radius),
        int(topological),
        float(max_speed),
        params,
        float(max_turn),
        float(max_dspeed),
        turns,
        dspeeds,
    )
    return turns, dspeeds


def batch_rules_step(
    batch: FlockBatch,
    world: WorldConfig,
    params: NDArray[np.float64],
    topological: int,
    max_turn: float,
    max_dspeed: float,
    leader_turns: NDArray[np.float64],
    leader_speed_changes: NDArray[np.float64],
) -> FlockBatch:
    """The next state of B Reynolds worlds in one compiled call; the leaders turn and
    change speed by ``leader_turns`` and ``leader_speed_changes`` (B,)."""
    b, n = batch.shape
    if topological:
        check_topological(topological, n)
    pos, head, speed = np.empty((b, n, 2)), np.empty((b, n)), np.empty((b, n))
    _batch_step(
        np.ascontiguousarray(batch.positions),
        np.ascontiguousarray(batch.headings),
        np.ascontiguousarray(batch.speeds),
        int(batch.leader),
        world.predict_others != "current",
        float(world.neighbour_radius),
        int(topological),
        float(world.max_speed),
        params,
        float(max_turn),
        float(max_dspeed),
        np.ascontiguousarray(leader_turns, dtype=np.float64),
        np.ascontiguousarray(leader_speed_changes, dtype=np.float64),
        pos,
        head,
        speed,
    )
    return FlockBatch(pos, head, speed, batch.leader)
