"""The interface every policy shares: act on all the birds it controls at once, in one
world (:meth:`Policy.act`) or in every world of a batch (:meth:`Policy.batched`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.features.base import Snapshot


@dataclass(frozen=True)
class Controls:
    """What a policy decided for its M birds.

    turns: (M,) degrees; speed_changes: (M,) units per step; actions: (M,)
    indices into the 91 actions, or None for a policy with continuous controls.
    """

    turns: NDArray[np.float64]
    speed_changes: NDArray[np.float64]
    actions: NDArray[np.intp] | None = None


class BatchTeam(Protocol):
    """One team of every world of a batch (the same birds in each world, each world's
    own policy), as the batch loop (:func:`boidlab.sim.loop.fly_batch`) drives it:
    :meth:`controls` each step, :meth:`observe` with the rewards where it learns,
    :meth:`finish` after the last step. Each world's answers are its policy's alone."""

    birds: NDArray[np.intp]
    learning: bool

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Turns and speed changes (B, M); ``rngs``: each world's policy stream."""
        ...

    def observe(self, rewards: NDArray[np.float64]) -> None:
        """The rewards (B, M) of the last controls."""
        ...

    def finish(self, batch: FlockBatch, predicted: NDArray[np.float64], world: WorldConfig) -> None:
        """Close every world's episode from the final batch."""
        ...


class Policy(ABC):
    """Decides turns and speed changes for a set of birds from one snapshot.

    The runner calls :meth:`act` once per step with every bird the policy
    controls, then :meth:`observe` with those birds' rewards, and
    :meth:`end_episode` after the last step. Only learners use the last two.
    """

    name: str = "policy"

    @abstractmethod
    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        """Controls for ``birds`` (M,) given the snapshot at the start of the step."""

    def observe(self, rewards: NDArray[np.float64]) -> None:  # noqa: B027 - optional hook
        """Receive the rewards (M,) of the last controls (learners only)."""

    def end_episode(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> None:  # noqa: B027
        """Finish the episode from its final snapshot (learners only)."""

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """``policies`` (one a world of a batch; the first is of this class) acting for
        ``birds`` as one :class:`BatchTeam`. By default world by world; a policy whose
        arithmetic runs on arrays of worlds overrides this (with the same operations,
        so that each world acts as alone: the tests hold them to it)."""
        return WorldByWorld(birds, list(policies), roles, maze)


@dataclass
class WorldByWorld:
    """Any policies, each world's acting on its own snapshot, as in the world alone.

    ``views``: where the snapshots come from (``views(batch, world)``: one a world), for
    a loop that makes each step's once for all its teams; by default each is made here.
    """

    birds: NDArray[np.intp]
    policies: list[Policy]
    roles: NDArray[np.int8]
    maze: Maze | None
    learning: bool = True  # its policies observe every reward, as the runner gives them
    views: Callable[[FlockBatch, WorldConfig], Sequence[Snapshot]] | None = None

    def _snapshots(self, batch: FlockBatch, world: WorldConfig) -> Sequence[Snapshot]:
        if self.views is not None:
            return self.views(batch, world)
        return [Snapshot.of(s, world, self.maze) for s in batch.states(self.roles)]

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        b, m = batch.shape[0], self.birds.shape[0]
        turns, speed_changes = np.empty((b, m)), np.empty((b, m))
        snapshots = self._snapshots(batch, world)
        for w, (p, rng) in enumerate(zip(self.policies, rngs, strict=True)):
            c = p.act(snapshots[w], self.birds, rng)
            turns[w], speed_changes[w] = c.turns, c.speed_changes
        return turns, speed_changes

    def observe(self, rewards: NDArray[np.float64]) -> None:
        for p, r in zip(self.policies, rewards, strict=True):
            p.observe(r)

    def finish(self, batch: FlockBatch, predicted: NDArray[np.float64], world: WorldConfig) -> None:
        snapshots = self._snapshots(batch, world)
        for w, p in enumerate(self.policies):
            p.end_episode(snapshots[w], self.birds)


class Unlearning:
    """A batch team whose policies learn nothing: no rewards to take, nothing to close."""

    learning = False

    def observe(self, rewards: NDArray[np.float64]) -> None:
        """Nothing learns."""

    def finish(self, *args: Any) -> None:
        """Nothing to close."""
