"""``rules-walls``: the rule-based follower that also steers away from walls.

It senses walls exactly as the learner does (the nearest wall point within
``WALL_REACH``) and adds a separation urge from that point, growing as
(D / d - 1) inside a wall distance D, to the follower's desired velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import doc, require_positive
from boidlab.core.geometry import heading_vectors, vector_headings
from boidlab.features.base import MIN_DISTANCE, Snapshot
from boidlab.features.maze import WALL_REACH
from boidlab.policies.base import Controls, Policy
from boidlab.policies.rules import FollowerRulesConfig, FollowerRulesPolicy, limited_controls


@dataclass(frozen=True)
class WallRulesConfig:
    """How strongly the rule-based follower keeps off walls."""

    wall_distance: float = doc("Distance to a wall inside which it steers away, world units.", 30.0)
    wall_weight: float = doc("Speed away from the wall, times (D / d - 1).", 3.0)

    def __post_init__(self) -> None:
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
        state, world = snapshot.state, snapshot.world
        base = self.follower.act(snapshot, birds, rng)
        # The follower's own desired velocity, before its turn and speed limits.
        heading = state.headings[birds] + base.turns
        speed = state.speeds[birds] + base.speed_changes
        desired = speed[:, None] * heading_vectors(heading)
        if snapshot.maze is not None:
            pos = state.positions[birds]
            d, nearest = snapshot.maze.nearest_wall(pos, WALL_REACH)
            close = d < self.walls.wall_distance
            gap = np.maximum(np.where(close, d, 1.0), MIN_DISTANCE)
            away = (pos - nearest) / gap[:, None]
            push = np.where(
                close, self.walls.wall_weight * (self.walls.wall_distance / gap - 1), 0.0
            )
            desired = desired + push[:, None] * away
        target_speed = np.minimum(np.linalg.norm(desired, axis=1), world.max_speed)
        return limited_controls(
            state.headings[birds], state.speeds[birds], vector_headings(desired), target_speed
        )
