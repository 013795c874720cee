"""``rules-walls``: the rule-based follower that also steers away from walls.

It senses walls exactly as the learner does (the nearest wall point within
``WALL_REACH``) and adds a separation urge from that point, growing as
(D / d - 1) inside a wall distance D, to the follower's desired velocity.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.geometry import heading_vectors, vector_headings
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.features.base import MIN_DISTANCE, Snapshot
from boidlab.features.maze import WALL_REACH
from boidlab.policies.base import BatchTeam, Controls, Policy
from boidlab.policies.rules import (
    FollowerRulesConfig,
    FollowerRulesPolicy,
    FollowerRulesTeam,
    limited_controls,
)


@dataclass(frozen=True)
class WallRulesConfig:
    """How strongly the rule-based follower keeps off walls."""

    wall_distance: float = doc("Distance to a wall inside which it steers away, world units.", 30.0)
    wall_weight: float = doc("Speed away from the wall, times (D / d - 1).", 3.0)

    def __post_init__(self) -> None:
        check_fields(self, "wall_rules")
        require_positive(
            "wall_rules", wall_distance=self.wall_distance, wall_weight=self.wall_weight
        )


class WallAwareFollowerPolicy(Policy):
    """The Reynolds-style follower with wall separation; needs a maze in the snapshot.

    ``base`` puts the same wall urge on another rule-based policy instead (the
    obstacle course's Reynolds flock).
    """

    name = "rules-walls"

    def __init__(
        self,
        follower: FollowerRulesConfig | None = None,
        walls: WallRulesConfig | None = None,
        *,
        base: Policy | None = None,
    ) -> None:
        # base: any rule-based policy to add the wall urge to (the Reynolds flock, say)
        self.follower = base if base is not None else FollowerRulesPolicy(follower)
        self.walls = walls or WallRulesConfig()

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        state = snapshot.state
        return self.away_from_walls(
            snapshot.world,
            snapshot.maze,
            state.positions[birds],
            state.headings[birds],
            state.speeds[birds],
            self.follower.act(snapshot, birds, rng),
        )

    def away_from_walls(
        self,
        world: WorldConfig,
        maze: Maze | None,
        positions: NDArray[np.float64],
        headings: NDArray[np.float64],
        speeds: NDArray[np.float64],
        base: Controls,
    ) -> Controls:
        """The controls of K birds (positions (K, 2), headings, speeds (K,)) that the
        follower's controls ``base`` (K,) become with the wall urge (none without a maze):
        :meth:`act` from arrays, for birds of many worlds in one call."""
        # The follower's own desired velocity, before its turn and speed limits.
        heading = headings + base.turns
        speed = speeds + base.speed_changes
        desired = speed[:, None] * heading_vectors(heading)
        if maze is not None:
            d, nearest = maze.nearest_wall(positions, WALL_REACH)
            close = d < self.walls.wall_distance
            gap = np.maximum(np.where(close, d, 1.0), MIN_DISTANCE)
            away = (positions - nearest) / gap[:, None]
            push = np.where(
                close, self.walls.wall_weight * (self.walls.wall_distance / gap - 1), 0.0
            )
            desired = desired + push[:, None] * away
        target_speed = np.minimum(np.linalg.norm(desired, axis=1), world.max_speed)
        return limited_controls(headings, speeds, vector_headings(desired), target_speed)

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """One rule-based follower with one wall urge in every world: the follower's
        controls and the wall urge, each one array call for all."""
        first = policies[0]

        def same(p: Policy) -> bool:
            return (
                type(p) is WallAwareFollowerPolicy
                and type(p.follower) is FollowerRulesPolicy
                and p.follower.config == first.follower.config  # type: ignore[attr-defined]
                and p.walls == first.walls  # type: ignore[attr-defined]
            )

        if all(same(p) for p in policies):
            return WallAwareTeam(birds, first.follower, first, maze)  # type: ignore[attr-defined,arg-type]
        return super().batched(policies, birds, roles, maze)


@dataclass
class WallAwareTeam(FollowerRulesTeam):
    """Wall-aware followers in every world of a batch: the follower's controls in one
    call, then the wall urge in one (:meth:`WallAwareFollowerPolicy.away_from_walls`)."""

    walled: WallAwareFollowerPolicy | None = None
    maze: Maze | None = None

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        assert self.walled is not None
        pos, head, speed, *leader = self.followers(batch, predicted)
        base = self.policy.controls(world, pos, head, speed, *leader)
        c = self.walled.away_from_walls(world, self.maze, pos, head, speed, base)
        shape = batch.shape[0], self.birds.shape[0]
        return c.turns.reshape(shape), c.speed_changes.reshape(shape)
