"""Uniform choice over the 91 actions: the floor every learned result is compared with."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS, N_ACTIONS, decode
from boidlab.core.batch import FlockBatch
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.features.base import Snapshot
from boidlab.policies.base import BatchTeam, Controls, Policy, Unlearning


class RandomPolicy(Policy):
    """Each bird takes one of the 91 actions uniformly at random, every step."""

    name = "random"

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        actions = rng.integers(0, N_ACTIONS, size=birds.shape[0])
        turns, speed_changes = decode(actions)
        return Controls(turns, speed_changes, actions)

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """Random birds in every world, each world's draws from its own stream."""
        if all(type(p) is RandomPolicy for p in policies):
            return RandomTeam(birds)
        return super().batched(policies, birds, roles, maze)


@dataclass
class RandomTeam(Unlearning):
    """:class:`RandomPolicy`'s birds in every world of a batch: :meth:`RandomPolicy.act`'s
    draws, world by world from each world's stream."""

    birds: NDArray[np.intp]

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = self.birds.shape[0]
        actions = np.empty((len(rngs), m), np.intp)
        for w, rng in enumerate(rngs):
            actions[w] = rng.integers(0, N_ACTIONS, size=m)
        return ACTION_TURNS[actions], ACTION_SPEED_CHANGES[actions]
