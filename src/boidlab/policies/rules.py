"""A Reynolds-style follower: the hand-coded baseline of Section 5.2.1.

Its desired velocity is a weighted sum of three of Reynolds' steering urges,
aimed at the leader: *alignment* (the leader's velocity), *seek* (towards
where the leader will be, in proportion to the gap beyond the following
distance, and away from it when closer; Reynolds' "arrival") and *separation*
(away from the leader inside the crash radius). It turns towards the desired
velocity and changes speed towards its length. Its turn and speed change are
limited exactly as the learner's actions are (45 degrees and 0.3 units per
step, speed in [0, max_speed]), and it senses what the learner senses: the
leader's (predicted) position, heading and speed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.actions import MAX_SPEED_CHANGE, MAX_TURN
from boidlab.core.batch import FlockBatch
from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.geometry import heading_vectors, signed_turn, vector_headings
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.features.base import MIN_DISTANCE, Snapshot
from boidlab.policies.base import BatchTeam, Controls, Policy, Unlearning


@dataclass(frozen=True)
class FollowerRulesConfig:
    """Parameters of the rule-based follower."""

    follow_distance: float = doc(
        "Distance to the leader the follower tries to hold, world units: the middle of "
        "the paper's ideal band of 28 to 40.",
        34.0,
    )
    seek_gain: float = doc(
        "Seek (and, inside the following distance, back off): velocity towards the "
        "leader per world unit of gap beyond the following distance.",
        0.1,
    )
    align_weight: float = doc(
        "Alignment: weight of the leader's velocity in the desired velocity (1 matches it).",
        1.0,
    )
    separation_weight: float = doc(
        "Separation: speed away from the leader at zero distance, falling linearly to 0 "
        "at the crash radius, world units per step.",
        3.0,
    )

    def __post_init__(self) -> None:
        check_fields(self, "rules")
        require_positive(
            "rules",
            follow_distance=self.follow_distance,
            seek_gain=self.seek_gain,
            align_weight=self.align_weight,
            separation_weight=self.separation_weight,
        )


def limited_controls(
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    desired_headings: NDArray[np.float64],
    desired_speeds: NDArray[np.float64],
) -> Controls:
    """Turn and speed change towards the desired ones, within the learner's limits."""
    turns = np.clip(signed_turn(headings, desired_headings), -MAX_TURN, MAX_TURN)
    speed_changes = np.clip(desired_speeds - speeds, -MAX_SPEED_CHANGE, MAX_SPEED_CHANGE)
    return Controls(turns, speed_changes)


class FollowerRulesPolicy(Policy):
    """Reynolds-style leader following with the learner's action limits."""

    name = "rules"

    def __init__(self, config: FollowerRulesConfig | None = None) -> None:
        self.config = config or FollowerRulesConfig()

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        state, leader = snapshot.state, snapshot.leader
        return self.controls(
            snapshot.world,
            state.positions[birds],
            state.headings[birds],
            state.speeds[birds],
            snapshot.predicted[leader],
            state.headings[leader],
            state.speeds[leader],
        )

    def controls(
        self,
        world: WorldConfig,
        positions: NDArray[np.float64],
        headings: NDArray[np.float64],
        speeds: NDArray[np.float64],
        leader_at: NDArray[np.float64],
        leader_heading: ArrayLike,
        leader_speed: ArrayLike,
    ) -> Controls:
        """:meth:`act` from arrays: K birds (positions (K, 2), headings, speeds (K,)) and
        the leader each follows (its predicted position, heading and speed: one for all,
        (2,) and scalars, or one each, (K, 2) and (K,)), so that birds of many worlds
        decide in one call, each as in its world alone."""
        cfg = self.config
        to_leader = leader_at - positions  # (K, 2)
        gap = np.maximum(np.linalg.norm(to_leader, axis=1), MIN_DISTANCE)
        towards = to_leader / gap[:, None]
        depth = np.clip((world.crash_radius - gap) / world.crash_radius, 0.0, 1.0)
        leader_velocity = np.asarray(leader_speed)[..., None] * heading_vectors(leader_heading)
        desired = (
            cfg.align_weight * leader_velocity
            + (cfg.seek_gain * (gap - cfg.follow_distance))[:, None] * towards
            - (cfg.separation_weight * depth)[:, None] * towards
        )
        desired_speed = np.minimum(np.linalg.norm(desired, axis=1), world.max_speed)
        return limited_controls(headings, speeds, vector_headings(desired), desired_speed)

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """One follower rule in every world, decided in one array call (:meth:`controls`)."""
        first = policies[0]
        if all(type(p) is FollowerRulesPolicy and p.config == first.config for p in policies):  # type: ignore[attr-defined]
            return FollowerRulesTeam(birds, first)  # type: ignore[arg-type]
        return super().batched(policies, birds, roles, maze)


@dataclass
class FollowerRulesTeam(Unlearning):
    """Rule-based followers in every world of a batch, one :meth:`controls` call for all
    (each bird with its own world's leader)."""

    birds: NDArray[np.intp]
    policy: FollowerRulesPolicy

    def followers(
        self, batch: FlockBatch, predicted: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], ...]:
        """The team's birds of every world, one after another (B M rows): positions,
        headings, speeds, and each one's leader (predicted place, heading, speed)."""
        b, m, lead = batch.shape[0], self.birds.shape[0], batch.leader
        return (
            batch.positions[:, self.birds].reshape(b * m, 2),
            batch.headings[:, self.birds].reshape(b * m),
            batch.speeds[:, self.birds].reshape(b * m),
            np.repeat(predicted[:, lead], m, axis=0),
            np.repeat(batch.headings[:, lead], m),
            np.repeat(batch.speeds[:, lead], m),
        )

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        c = self.policy.controls(world, *self.followers(batch, predicted))
        shape = batch.shape[0], self.birds.shape[0]
        return c.turns.reshape(shape), c.speed_changes.reshape(shape)
