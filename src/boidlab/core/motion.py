"""The world's motion compiled (numba): :func:`boidlab.core.world.moved` bird by bird,
with the same operations in the same order (the tests hold the compiled Reynolds step
to ``act`` then ``integrate``), for the kernels that move birds themselves.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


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


@njit(cache=True, inline="always")
def _heading_vector(h):
    """(sin h, -cos h) of a heading in degrees, as boidlab.core.geometry computes it."""
    rad = np.deg2rad(h)
    return np.sin(rad), -np.cos(rad)


@njit(cache=True, parallel=True)
def _motion(pos, head, speed, extrapolate):
    """Velocities (N, 2) and the places the others are predicted at (N, 2)."""
    n = head.shape[0]
    vel = np.empty((n, 2))
    pred = np.empty((n, 2))
    for p in prange(n):
        hx, hy = _heading_vector(head[p])
        vel[p, 0] = speed[p] * hx
        vel[p, 1] = speed[p] * hy
        pred[p, 0] = pos[p, 0] + vel[p, 0] if extrapolate else pos[p, 0]
        pred[p, 1] = pos[p, 1] + vel[p, 1] if extrapolate else pos[p, 1]
    return vel, pred


@njit(cache=True, inline="always")
def _move_one(pos, head, speed, turn, dspeed, max_speed, out_pos, out_head, out_speed, p):
    """boidlab.core.world.integrate for bird ``p``."""
    h = _mod360(head[p] + turn[p])
    s = min(max(speed[p] + dspeed[p], 0.0), max_speed)
    hx, hy = _heading_vector(h)
    out_head[p] = h
    out_speed[p] = s
    out_pos[p, 0] = pos[p, 0] + s * hx
    out_pos[p, 1] = pos[p, 1] + s * hy


@njit(cache=True, inline="always")
def _move(pos, head, speed, turn, dspeed, max_speed, out_pos, out_head, out_speed):
    """boidlab.core.world.integrate, bird by bird."""
    for p in range(head.shape[0]):
        _move_one(pos, head, speed, turn, dspeed, max_speed, out_pos, out_head, out_speed, p)


@njit(cache=True, parallel=True)
def _integrate(pos, head, speed, turn, dspeed, max_speed, out_pos, out_head, out_speed):
    """boidlab.core.world.integrate, in parallel over birds."""
    for p in prange(head.shape[0]):
        _move_one(pos, head, speed, turn, dspeed, max_speed, out_pos, out_head, out_speed, p)
