"""The authors' rewards: one bird in each of B worlds, one step."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from boidlab.authors.protocol import AuthorsProtocol
from boidlab.core.geometry import distances

WALL = -1000.0


def follow_reward(
    distance_before: NDArray[np.float64],
    distance_after: NDArray[np.float64],
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    """(B,) -600 for ending inside the crash radius; else +10 for a step closer to the
    leader, -5 for a step away, 0 for the same distance."""
    follow = np.where(
        distance_before > distance_after,
        10.0,
        np.where(distance_before < distance_after, -5.0, 0.0),
    )
    return np.where(distance_after < protocol.crash_radius, -600.0, follow)


def flock_reward(
    bird_before: NDArray[np.float64],
    flock_before: NDArray[np.float64],
    bird_after: NDArray[np.float64],
    flock_after: NDArray[np.float64],
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    """(B,) the flock learner's reward: a crash replaces the other terms.

    bird_before/after: (B, 2); flock_before/after: (B, K + 1, 2), the leader first,
    then the other birds. Ending within the crash radius of one bird (the leader
    counts) gives -20, of two or more -40, and nothing else; otherwise +2 for not
    ending farther from the centroid of the leader and the others (the centroid
    before against the centroid after), and +5 for not ending farther from the leader,
    -1 for ending farther.
    """
    close = np.sum(distances(bird_after[:, None, :], flock_after) < protocol.crash_radius, -1)
    centre_before = distances(bird_before, flock_before.mean(axis=1))
    centre_after = distances(bird_after, flock_after.mean(axis=1))
    lead_before = distances(bird_before, flock_before[:, 0])
    lead_after = distances(bird_after, flock_after[:, 0])
    terms = np.where(centre_after <= centre_before, 2.0, 0.0) + np.where(
        lead_before >= lead_after, 5.0, -1.0
    )
    return np.where(close > 1, -40.0, np.where(close == 1, -20.0, terms))


def maze_reward(
    distance_before: NDArray[np.float64],
    distance_after: NDArray[np.float64],
    clear: NDArray[np.bool_],
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    """(...) -1000 where the bird's box touches a wall or leaves the map (``clear`` is
    False: :meth:`PixelMaze.box_clear`), replacing the rest; else -2 / d inside the
    crash radius, d / 8 for a step closer, -d / 2 for a step away, 0 for the same
    distance (d: the distance after the step)."""
    d = distance_after
    follow = np.where(distance_before > d, d / 8.0, np.where(distance_before < d, -d / 2.0, 0.0))
    follow = np.where(d < protocol.crash_radius, -2.0 / np.maximum(d, 1e-9), follow)
    return np.where(clear, follow, WALL)


def total_maze_reward(
    follower: NDArray[np.float64],
    leader: NDArray[np.float64],
    clear: NDArray[np.bool_],
    protocol: AuthorsProtocol,
) -> float:
    """The authors' measure of a recorded maze run, any world's: their reward summed
    over the run. follower, leader: (T + 1, 2), where each was at the start and after
    each of T steps; clear: (T,) whether the follower's box was off the walls after
    each step."""
    d = distances(follower, leader)
    return float(maze_reward(d[:-1], d[1:], clear, protocol).sum())
