"""The authors' features phi(s, a) of a deciding bird, for all its actions at once.

Each function takes one deciding bird in each of B worlds (positions (B, 2), headings
(B,)) and returns (B, A, F) for the A actions of :data:`FOLLOW_ACTIONS` (the 91) or
:data:`MAZE_ACTIONS` (98: their maze code adds a 180-degree turn). Feature names are
theirs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from boidlab.authors.mazes import PixelMaze
from boidlab.authors.protocol import AuthorsProtocol
from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS, SPEED_CHANGES, TURNS
from boidlab.core.geometry import distances
from boidlab.core.world import moved

FOLLOW_ACTIONS = (ACTION_TURNS, ACTION_SPEED_CHANGES)
"""The paper's 91 actions, in boidlab's order: turns ascending, speed changes fastest.
Their greedy choice breaks ties towards the largest (turn, speed change), which in
this order is the highest index."""

MAZE_ACTIONS = (
    np.concatenate([ACTION_TURNS, np.full(SPEED_CHANGES.size, 180.0)]),
    np.concatenate([ACTION_SPEED_CHANGES, SPEED_CHANGES]),
)
"""Their maze code's 98 actions: the 91 and a turn of 180 degrees with each speed change."""

FOLLOW_FEATURES = ("too-close", "distance-delta", "distance")
FLOCK_FEATURES = ("closest", "second", "centroid", "leader-delta")
MAZE_FEATURES = ("too-close", "distance-delta", "distance", "very_nearby")

_TINY = 1e-9  # where their code would divide by a distance of exactly 0


def follow_features(
    position: NDArray[np.float64],
    heading: NDArray[np.float64],
    leader: NDArray[np.float64],
    leader_speed: float,
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    """(B, 91, 3): too-close, distance-delta, distance.

    The candidate move takes the *leader's* speed plus the speed change (their state
    carries the leader's speed, not the bird's). Inside the crash radius only
    too-close = 1 / d is on; outside it distance-delta is the change in distance to
    the leader and distance is 1 / d (raw, not scaled).
    """
    turns, changes = FOLLOW_ACTIONS
    return _leader_features(position, heading, leader, leader_speed, turns, changes, protocol)


def _leader_features(
    position: NDArray[np.float64],
    heading: NDArray[np.float64],
    leader: NDArray[np.float64],
    leader_speed: float,
    turns: NDArray[np.float64],
    changes: NDArray[np.float64],
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    cand, _, _ = moved(
        position[:, None, :], heading[:, None], leader_speed, turns, changes, protocol.max_speed
    )
    now = distances(position, leader)[:, None]
    after = distances(cand, leader[:, None, :])
    inside = after < protocol.crash_radius
    inverse = 1.0 / np.maximum(after, _TINY)
    out = np.empty((*after.shape, 3))
    out[..., 0] = np.where(inside, inverse, 0.0)
    out[..., 1] = np.where(inside, 0.0, after - now)
    out[..., 2] = np.where(inside, 0.0, inverse)
    return out


def flock_features(
    position: NDArray[np.float64],
    heading: NDArray[np.float64],
    leader: NDArray[np.float64],
    others: NDArray[np.float64],
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    """(B, 91, 4): closest, second, centroid, leader-delta.

    ``others``: (B, K, 2) every other bird but the leader. The candidate move is always
    ``flock_move`` long, so speed changes do not change it (the features are computed
    once a turn and repeated for its 7 speed changes). Too-close birds (the leader
    among them) are those within the crash radius after the move: closest is 1 / the
    nearest one's distance, second 1 / the second nearest's (with the
    ``second_is_nearest`` bug, the nearest's again), each 0 when there is no such
    bird; if any bird is too close, centroid and leader-delta are 0 (switched off).
    Else centroid is the change in distance to the centroid of the leader and the
    others, leader-delta the change in distance to the leader.
    """
    p = protocol
    # always flock_move long: their move ignores the speed change and is not bounded
    cand, _, _ = moved(
        position[:, None, :], heading[:, None], p.flock_move, TURNS, 0.0, p.flock_move
    )  # (B, 13, 2)
    flock = np.concatenate([leader[:, None, :], others], axis=1)  # (B, K + 1, 2)
    centroid = flock.mean(axis=1)
    d = distances(cand[:, :, None, :], flock[:, None, :, :])  # (B, 13, K + 1)
    close = np.where(d < p.crash_radius, d, np.inf)
    if close.shape[-1] > 2:
        close = np.partition(close, 1, axis=-1)[..., :2]
    close.sort(axis=-1)
    n_close = np.isfinite(close).sum(axis=-1)
    out = np.zeros((*d.shape[:2], 4))
    any_close = n_close > 0
    out[..., 0] = np.where(any_close, 1.0 / np.maximum(close[..., 0], _TINY), 0.0)
    second = close[..., 0] if p.second_is_nearest else close[..., min(1, close.shape[-1] - 1)]
    out[..., 1] = np.where(n_close > 1, 1.0 / np.maximum(second, _TINY), 0.0)
    clear = ~any_close
    if clear.any():
        centre_now = distances(position, centroid)[:, None]
        lead_now = distances(position, leader)[:, None]
        out[..., 2] = np.where(clear, distances(cand, centroid[:, None, :]) - centre_now, 0.0)
        out[..., 3] = np.where(clear, d[..., 0] - lead_now, 0.0)
    return np.repeat(out, SPEED_CHANGES.size, axis=1)


def maze_features(
    position: NDArray[np.float64],
    heading: NDArray[np.float64],
    leader: NDArray[np.float64],
    leader_speed: float,
    maze: PixelMaze,
    protocol: AuthorsProtocol,
) -> NDArray[np.float64]:
    """(B, 98, 4): too-close, distance-delta, distance, very_nearby.

    The candidate move takes the leader's speed plus the speed change, as in follow.
    Within 60 units (twice the crash radius) of the leader too-close is the change in
    distance and the others 0; outside it distance-delta is that change and distance
    1 / d. very_nearby is 1 when a pixel within 3 of the candidate position is a wall
    of the sensing map or off it. With ``float_wall_lookup`` (their bug) a position
    that is not a whole pixel finds no pixel in the map and reads 1.
    """
    turns, changes = MAZE_ACTIONS
    p = protocol
    cand, _, _ = moved(
        position[:, None, :], heading[:, None], leader_speed, turns, changes, p.max_speed
    )
    now = distances(position, leader)[:, None]
    after = distances(cand, leader[:, None, :])
    delta = after - now
    near = after < 2 * p.crash_radius
    out = np.empty((*after.shape, 4))
    out[..., 0] = np.where(near, delta, 0.0)
    out[..., 1] = np.where(near, 0.0, delta)
    out[..., 2] = np.where(near, 0.0, 1.0 / np.maximum(after, _TINY))
    out[..., 3] = very_nearby(cand, maze.sensing, p.float_wall_lookup)
    return out


def very_nearby(
    points: NDArray[np.float64], sensing: NDArray[np.bool_], float_lookup: bool, reach: int = 3
) -> NDArray[np.float64]:
    """(...) 1.0 where a pixel within ``reach`` (a square) of a point (..., 2) is a wall
    of ``sensing`` (width, height) or off the map, else 0.0; with ``float_lookup`` a
    point that is not on a whole pixel reads 1.0 (no such key in their map)."""
    w, h = sensing.shape
    out = np.ones(points.shape[:-1])
    if float_lookup:
        look = np.all(points == np.floor(points), axis=-1)
        if not look.any():
            return out
    else:
        look = np.ones(points.shape[:-1], dtype=bool)
    base = np.floor(points[look]).astype(np.int64)  # (L, 2)
    offsets = np.arange(-reach, reach + 1)
    xs = base[:, 0, None, None] + offsets[None, :, None]
    ys = base[:, 1, None, None] + offsets[None, None, :]
    xs, ys = np.broadcast_arrays(xs, ys)
    inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    wall = np.ones(xs.shape, dtype=bool)
    wall[inside] = sensing[xs[inside], ys[inside]]
    out[look] = np.where(wall.any(axis=(1, 2)), 1.0, 0.0)
    return out
