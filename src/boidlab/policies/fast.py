"""The Reynolds flock step compiled with numba: each bird scans only the grid cells
around it, the urges of :mod:`boidlab.policies.flock_rules` summed bird by bird.

The arithmetic is the reference's; only the order of the sums differs, so the
controls agree to rounding (the tests hold them to 1e-9).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from boidlab.core.cells import _grid
from boidlab.features.base import MIN_DISTANCE, Snapshot


@njit(cache=True, inline="always")
def _meet(ex, ey, qvx, qvy, qx, qy, flock_with, r2, sep_d, sep_w, sums):
    """Add one other bird, ``(ex, ey)`` away, to a bird's neighbour sums
    (count, velocity x/y, position x/y, separation x/y); the sums come back updated."""
    count, svx, svy, spx, spy, sepx, sepy = sums
    e2 = ex * ex + ey * ey
    if e2 >= r2:
        return sums
    d = max(np.sqrt(e2), MIN_DISTANCE)
    if flock_with:
        count += 1.0
        svx += qvx
        svy += qvy
        spx += qx
        spy += qy
    if d < sep_d:
        push = sep_w * (sep_d / d - 1.0)
        sepx += ex / d * push
        sepy += ey / d * push
    return count, svx, svy, spx, spy, sepx, sepy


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
    want_head = np.rad2deg(np.arctan2(desx, -desy)) % 360.0
    turn = ((want_head - head_b) + 180.0) % 360.0 - 180.0
    return min(max(turn, -max_turn), max_turn), min(
        max(want_speed - speed_b, -max_dspeed), max_dspeed
    )


@njit(cache=True, parallel=True)
def _flock_rules(
    pos,
    vel,
    head,
    speed,
    birds,
    leader,
    radius,
    crash_radius,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    out_turn,
    out_dspeed,
):
    order, starts, nx, ny, x0, y0 = _grid(pos, radius)
    # Copies in cell order: a row of three adjacent cells is one contiguous run.
    n = pos.shape[0]
    spos = np.empty((n, 2))
    svel = np.empty((n, 2))
    for k in range(n):
        spos[k, 0] = pos[order[k], 0]
        spos[k, 1] = pos[order[k], 1]
        svel[k, 0] = vel[order[k], 0]
        svel[k, 1] = vel[order[k], 1]
    sep_d, sep_w = params[6], params[7]
    r2 = radius * radius
    lvx = vel[leader, 0]
    lvy = vel[leader, 1]
    for m in prange(birds.shape[0]):
        b = birds[m]
        px, py = pos[b, 0], pos[b, 1]
        sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        gx = int((px - x0) // radius)
        gy = int((py - y0) // radius)
        lo_x = max(gx - 1, 0)
        hi_x = min(gx + 1, nx - 1)
        for oy in range(max(gy - 1, 0), min(gy + 1, ny - 1) + 1):
            for k in range(starts[oy * nx + lo_x], starts[oy * nx + hi_x + 1]):
                q = order[k]
                if q == b:
                    continue
                qx, qy = spos[k, 0], spos[k, 1]
                sums = _meet(
                    px - qx,
                    py - qy,
                    svel[k, 0],
                    svel[k, 1],
                    qx,
                    qy,
                    q != leader,
                    r2,
                    sep_d,
                    sep_w,
                    sums,
                )
        out_turn[m], out_dspeed[m] = _finish(
            sums,
            px,
            py,
            pos[leader, 0],
            pos[leader, 1],
            lvx,
            lvy,
            head[b],
            speed[b],
            params,
            max_speed,
            max_turn,
            max_dspeed,
        )


def flock_rules_controls(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    params: NDArray[np.float64],
    max_turn: float,
    max_dspeed: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Turns and speed changes (M,) of the Reynolds flock for ``birds``."""
    state, world = snapshot.state, snapshot.world
    m = birds.shape[0]
    turns = np.empty(m)
    dspeeds = np.empty(m)
    _flock_rules(
        np.ascontiguousarray(snapshot.predicted),
        np.ascontiguousarray(state.velocities),
        state.headings,
        state.speeds,
        birds.astype(np.int64),
        snapshot.leader,
        float(world.neighbour_radius),
        float(world.crash_radius),
        float(world.max_speed),
        params,
        float(max_turn),
        float(max_dspeed),
        turns,
        dspeeds,
    )
    return turns, dspeeds


@njit(cache=True, parallel=True)
def _batch_rules(
    pos,
    vel,
    head,
    speed,
    leader,
    radius,
    max_speed,
    params,
    max_turn,
    max_dspeed,
    out_turn,
    out_dspeed,
):
    """The Reynolds step of B independent worlds (B, N, ...): all pairs within each world,
    in parallel over worlds; the leader's controls are left at 0."""
    n_worlds, n = head.shape
    sep_d, sep_w = params[6], params[7]
    r2 = radius * radius
    for w in prange(n_worlds):
        lvx = vel[w, leader, 0]
        lvy = vel[w, leader, 1]
        for b in range(n):
            out_turn[w, b] = 0.0
            out_dspeed[w, b] = 0.0
            if b == leader:
                continue
            px, py = pos[w, b, 0], pos[w, b, 1]
            sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            for q in range(n):
                if q == b:
                    continue
                qx, qy = pos[w, q, 0], pos[w, q, 1]
                sums = _meet(
                    px - qx,
                    py - qy,
                    vel[w, q, 0],
                    vel[w, q, 1],
                    qx,
                    qy,
                    q != leader,
                    r2,
                    sep_d,
                    sep_w,
                    sums,
                )
            out_turn[w, b], out_dspeed[w, b] = _finish(
                sums,
                px,
                py,
                pos[w, leader, 0],
                pos[w, leader, 1],
                lvx,
                lvy,
                head[w, b],
                speed[w, b],
                params,
                max_speed,
                max_turn,
                max_dspeed,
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
    max_turn: float,
    max_dspeed: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Turns and speed changes (B, N) of the Reynolds flock in B worlds (0 for the leader)."""
    shape = headings.shape
    turns = np.empty(shape)
    dspeeds = np.empty(shape)
    _batch_rules(
        np.ascontiguousarray(predicted),
        np.ascontiguousarray(velocities),
        np.ascontiguousarray(headings),
        np.ascontiguousarray(speeds),
        int(leader),
        float(neighbour_radius),
        float(max_speed),
        params,
        float(max_turn),
        float(max_dspeed),
        turns,
        dspeeds,
    )
    return turns, dspeeds
