"""Maze metrics (Section 5.2.3 and beyond): total reward, wall touches, losing the leader."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

MAZE_METRICS: dict[str, str] = {
    "total_reward": "the paper's measure: the reward summed over the run (higher is better)",
    "wall_touches": "moves stopped by a wall (fewer is better)",
    "ideal_distance": "steps ending 28 to 40 units from the leader (more is better)",
    "lost_leader": "times the follower was over 150 units away for 50 steps in a row",
}
HIGHER_IS_BETTER = {
    "total_reward": True,
    "wall_touches": False,
    "ideal_distance": True,
    "lost_leader": False,
}


def lost_leader_events(distance: NDArray[np.float64], threshold: float, min_steps: int) -> int:
    """How many runs of at least ``min_steps`` consecutive steps have distance > threshold."""
    far = np.concatenate([[False], np.asarray(distance) > threshold, [False]])
    edges = np.flatnonzero(np.diff(far.astype(np.int8)))
    starts, ends = edges[::2], edges[1::2]
    return int(np.sum(ends - starts >= min_steps))
