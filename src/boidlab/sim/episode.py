"""What an episode is made of: its setup (the flock, the leader's path, the teams, the
task, the world, the streams), the task it is scored by, and what it produced. The loop
that flies it is :mod:`boidlab.sim.loop`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.leaders import LeaderPath
from boidlab.core.maze import Maze
from boidlab.core.world import FlockState, WorldConfig
from boidlab.policies.base import Policy
from boidlab.sim.seeding import Streams


class Task(Protocol):
    """What an experiment scores: rewards for learners and metrics for the record, for
    one world (:meth:`reward`, :meth:`step_metrics`) and for a batch of worlds
    (:meth:`reward_batch`, :meth:`metrics_batch`: :class:`TaskBase` gives them world by
    world)."""

    metric_names: tuple[str, ...]

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Rewards (M,) of ``birds`` for the step from ``before`` to ``after``."""
        ...

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        """One value per metric name for this step (entry t describes the world after t)."""
        ...

    def reward_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        birds: NDArray[np.intp],
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`reward` (B, M) in every world of a batch."""
        ...

    def metrics_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`step_metrics` in every world (B, metrics), in ``metric_names``' order."""
        ...


class TaskBase:
    """A task's batched forms, world by world: a task whose arithmetic runs on arrays
    of worlds overrides them with the same operations (the tests hold the two equal).

    ``touched``: (B, N) who a wall stopped, in a maze, else None; ``roles``: the
    birds' roles (the worlds' states carry them)."""

    metric_names: tuple[str, ...] = ()

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        raise NotImplementedError

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        raise NotImplementedError

    def reward_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        birds: NDArray[np.intp],
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`reward` (B, M) in every world, world by world."""
        return rewards_world_by_world(
            self, before.states(roles), after.states(roles, touched), birds
        )

    def metrics_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`step_metrics` in every world (B, metrics), world by world."""
        return metrics_world_by_world(self, before.states(roles), after.states(roles, touched))


def rewards_world_by_world(
    task: Task,
    before: Sequence[FlockState],
    after: Sequence[FlockState],
    birds: NDArray[np.intp],
) -> NDArray[np.float64]:
    """The task's one-world :meth:`Task.reward` (B, M) of ``birds`` in each world (its
    states before and after the step, one a world)."""
    out = np.empty((len(before), birds.shape[0]))
    for w, (b, a) in enumerate(zip(before, after, strict=True)):
        out[w] = task.reward(b, a, birds)
    return out


def metrics_world_by_world(
    task: Task, before: Sequence[FlockState], after: Sequence[FlockState]
) -> NDArray[np.float64]:
    """The task's one-world :meth:`Task.step_metrics` (B, metrics) in each world, in
    ``metric_names``' order."""
    rows = []
    for b, a in zip(before, after, strict=True):
        values = task.step_metrics(b, a)
        rows.append([values[name] for name in task.metric_names])
    return np.array(rows, dtype=np.float64).reshape(len(before), len(task.metric_names))


@dataclass
class Team:
    """Birds (indices into the flock) that one policy controls."""

    birds: NDArray[np.intp]
    policy: Policy


@dataclass
class Episode:
    """What one episode produced.

    total_reward: summed over the steps and the scored birds. rewards: (T,)
    per step, summed over teams; team_rewards: (T, teams) per team. metrics:
    name -> (T,) per step. positions (T, N, 2), headings (T, N), speeds (T, N): the
    world after each step, present when recorded. start: the world before the first
    step; final: the last state.
    """

    total_reward: float
    metrics: dict[str, NDArray[np.float64]]
    final: FlockState
    positions: NDArray[np.float64] | None = None
    headings: NDArray[np.float64] | None = None
    speeds: NDArray[np.float64] | None = None
    rewards: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    team_rewards: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    start: FlockState | None = None


@dataclass
class Setup:
    """Everything an episode starts from: the flock, the leader's path, who controls whom,
    what is scored, the world, the generators and, in a maze, its walls."""

    state: FlockState
    leader_path: LeaderPath
    leader: int
    teams: list[Team]
    task: Task
    world: WorldConfig
    streams: Streams
    maze: Maze | None = None
    wall_exempt: tuple[int, ...] = ()
    """Birds the walls do not stop (a leader that flies over them)."""
