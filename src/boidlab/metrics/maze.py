"""Maze metrics (Section 5.2.3 and beyond): total reward, wall touches, losing the leader."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from boidlab.metrics import catalog

MAZE_METRICS: dict[str, str] = catalog.descriptions(catalog.MAZE)
HIGHER_IS_BETTER: dict[str, bool] = catalog.directions(catalog.MAZE)


def lost_leader_events(distance: NDArray[np.float64], threshold: float, min_steps: int) -> int:
    """How many runs of at least ``min_steps`` consecutive steps have distance > threshold."""
    far = np.concatenate([[False], np.asarray(distance) > threshold, [False]])
    edges = np.flatnonzero(np.diff(far.astype(np.int8)))
    starts, ends = edges[::2], edges[1::2]
    return int(np.sum(ends - starts >= min_steps))
