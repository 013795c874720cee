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


def usable() -> bool:
    """True if the kernel compiles (or loads from the cache) here; else False, once warned."""
    return compiled.usable(
        "rewards",
        lambda: centroid_and_leader_distances(np.zeros((2, 2)), np.array([1]), 0),
        "NumPy for the rewards",
    )
