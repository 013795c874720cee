"""Features for following a leader through a maze (Section 4.2.2): ``maze-v1``.

Those of ``follow-v2`` plus "too close to a wall" after the action: the
inverse distance to the nearest wall, in units of the wall radius (W / d),
when inside the wall radius, else 0. A bird senses walls only within
``WALL_REACH`` of itself, never the maze's map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import N_ACTIONS
from boidlab.core.batch import FlockBatch
from boidlab.core.maze import Maze
from boidlab.core.world import Candidates, WorldConfig
from boidlab.features.base import BatchFeatures, FeatureSet, Snapshot, inverse_distance
from boidlab.features.flock import FLOCK_V1, FLOCK_V3, FLOCK_V4, FLOCK_V7
from boidlab.features.follow import FOLLOW_V2

WALL_RADIUS = 15.0
"""Distance to a wall below which a bird is too close, world units (three quarters of a cell)."""

WALL_REACH = 60.0
"""How far a bird senses walls, world units."""


def wall_feature(snapshot: Snapshot, candidates: Candidates) -> NDArray[np.float64]:
    """(M, 91): W / d to the nearest wall after each action if d < W, else 0 (0 with no maze)."""
    if snapshot.maze is None:
        return np.zeros(candidates.positions.shape[:-1])
    return wall_closeness(snapshot.maze, candidates.positions)


def wall_closeness(maze: Maze, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """(...): W / d from each point (..., 2) to the nearest wall if d < W, else 0.

    Only a wall nearer than W counts, so the search looks no farther than W (within
    :data:`WALL_REACH`, what a bird senses): the same answers at a fraction of the cells."""
    d = maze.wall_distance(points, WALL_RADIUS)
    near = d < WALL_RADIUS
    return np.where(near, inverse_distance(np.where(near, d, 1.0), WALL_RADIUS), 0.0)


def batch_wall_closeness(
    batch: FlockBatch, birds: NDArray[np.intp], world: WorldConfig, maze: Maze | None
) -> NDArray[np.float64]:
    """:func:`wall_feature` (B, M, 91) in every world: where each action takes each bird,
    as ``candidate_moves`` places it (every bird of every world as one flock)."""
    if maze is None:
        return np.zeros((batch.shape[0], birds.shape[0], N_ACTIONS))
    return wall_closeness(maze, batch.candidates(birds, world.max_speed).positions)


@dataclass(frozen=True)
class _WithWalls:
    """A set's batched features followed by the wall feature (a class, so it pickles)."""

    base: BatchFeatures

    def __call__(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        birds: NDArray[np.intp],
        world: WorldConfig,
        maze: Maze | None,
    ) -> NDArray[np.float64]:
        phi = self.base(batch, predicted, birds, world, maze)
        walls = batch_wall_closeness(batch, birds, world, maze)
        return np.concatenate([phi, walls[..., None]], axis=-1)


@dataclass(frozen=True)
class _ThenWalls:
    """A set's features (its fastest form) followed by the wall feature: the ``compute``
    of a set with walls (a class, so it pickles)."""

    base: FeatureSet

    def __call__(self, snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
        phi = self.base(snapshot, birds)  # compiled where it can be (the same arithmetic)
        return np.concatenate([phi, wall_feature(snapshot, cand)[..., None]], axis=-1)


def with_walls(base: FeatureSet, name: str, task: str, description: str) -> FeatureSet:
    """``base`` followed by the wall feature ``wall_close_inverse``, on every path it has."""
    assert base.batched is not None
    return FeatureSet(
        name=name,
        task=task,
        feature_names=(*base.feature_names, "wall_close_inverse"),
        compute=_ThenWalls(base),
        description=description,
        batched=_WithWalls(base.batched),
    )


MAZE_V1 = with_walls(
    FOLLOW_V2,
    "maze-v1",
    "maze",
    "follow-v2 plus inverse distance to the nearest wall inside the wall radius",
)

FLOCK_WALLS_V1 = with_walls(
    FLOCK_V1,
    "flock-walls-v1",
    "flock",
    "flock-v1 plus maze-v1's inverse distance to the nearest wall or obstacle inside the "
    "wall radius: birds sense obstacles as they sense walls (0 where there are none)",
)

FLOCK_WALLS_V3 = with_walls(
    FLOCK_V3,
    "flock-walls-v3",
    "flock",
    "flock-v3 plus the inverse distance to the nearest wall or obstacle inside the wall "
    "radius, as flock-walls-v1 adds it to flock-v1",
)

FLOCK_WALLS_V4 = with_walls(
    FLOCK_V4,
    "flock-walls-v4",
    "flock",
    "flock-v4 plus the inverse distance to the nearest wall or obstacle inside the wall "
    "radius, as flock-walls-v1 adds it to flock-v1",
)

FLOCK_WALLS_V7 = with_walls(
    FLOCK_V7,
    "flock-walls-v7",
    "flock",
    "flock-v7 plus the inverse distance to the nearest wall or obstacle inside the wall "
    "radius, as flock-walls-v1 adds it to flock-v1",
)
