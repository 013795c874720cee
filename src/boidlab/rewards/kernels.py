"""Compiled pieces of the rewards (numba), the same arithmetic as the NumPy reference.

The flocking reward needs, for each scored bird, its distance to the centroid
of the other birds and to the leader, before and after the step. NumPy sums
the positions row by row (a reduction down the first axis), and so does this
kernel, so the distances, and with them every reward, are the same to the
last bit (the tests hold them to it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from boidlab.core import compiled


@njit(cache=True)
def _centroid_and_leader(pos, birds, leader, to_centre, to_leader):
    n = pos.shape[0]
    tx = 0.0
    ty = 0.0
    for i in range(n):
        tx += pos[i, 0]
        ty += pos[i, 1]
    others = max(n - 1, 1)
    for m in range(birds.shape[0]):
        b = birds[m]
        x = pos[b, 0] - (tx - pos[b, 0]) / others
        y = pos[b, 1] - (ty - pos[b, 1]) / others
        to_centre[m] = math.sqrt(x * x + y * y)
        x = pos[b, 0] - pos[leader, 0]
        y = pos[b, 1] - pos[leader, 1]
        to_leader[m] = math.sqrt(x * x + y * y)


def centroid_and_leader_distances(
    positions: NDArray[np.float64], birds: NDArray[np.intp], leader: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each of ``birds``' distance (M,) to the centroid of all the other birds, and (M,)
    to bird ``leader``."""
    to_centre = np.empty(birds.shape[0])
    to_leader = np.empty(birds.shape[0])
    _centroid_and_leader(
        np.ascontiguousarray(positions, dtype=np.float64),
        np.ascontiguousarray(birds, dtype=np.int64),
        int(leader),
        to_centre,
        to_leader,
    )
    return to_centre, to_leader


@njit(cache=True)
def _batch_flock_terms(before, after, birds, leader, radius, crashes, cb, lb, ca, la):
    """Per world (arrays (B, N, 2)): each scored bird's crash count after the step (the
    others closer than ``radius``, compared as the cell grid compares them) and its
    distances to the centroid and the leader before and after, as alone."""
    for w in range(after.shape[0]):
        pos = after[w]
        for m in range(birds.shape[0]):
            b = birds[m]
            count = 0
            for j in range(pos.shape[0]):
                ddx = pos[b, 0] - pos[j, 0]
                ddy = pos[b, 1] - pos[j, 1]
                if j != b and np.sqrt(ddx * ddx + ddy * ddy) < radius:
                    count += 1
            crashes[w, m] = count
        _centroid_and_leader(before[w], birds, leader, cb[w], lb[w])
        _centroid_and_leader(after[w], birds, leader, ca[w], la[w])


def batch_flock_terms(
    before: NDArray[np.float64],
    after: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    radius: float,
) -> tuple[NDArray[np.intp], ...]:
    """What the flocking reward needs in each of B worlds (positions (B, N, 2) before and
    after the step): crash counts, centroid distances before and after, leader distances
    before and after, each (B, M)."""
    b, m = before.shape[0], birds.shape[0]
    crashes = np.empty((b, m), np.int64)
    cb, lb, ca, la = (np.empty((b, m)) for _ in range(4))
    _batch_flock_terms(
        np.ascontiguousarray(before, dtype=np.float64),
        np.ascontiguousarray(after, dtype=np.float64),
        np.ascontiguousarray(birds, dtype=np.int64),
        int(leader),
        float(radius),
        crashes,
        cb,
        lb,
        ca,
        la,
    )
    return crashes.astype(np.intp), cb, ca, lb, la


def usable() -> bool:
    """True if the kernel compiles (or loads from the cache) here; else False, once warned."""
    return compiled.usable(
        "rewards",
        lambda: centroid_and_leader_distances(np.zeros((2, 2)), np.array([1]), 0),
        "NumPy for the rewards",
    )
