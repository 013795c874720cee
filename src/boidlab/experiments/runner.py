"""The episode loop shared by every experiment: snapshot, decide, move, score, record."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from boidlab.core.leaders import LeaderPath
from boidlab.core.maze import Maze, collide
from boidlab.core.world import FlockState, WorldConfig, integrate
from boidlab.experiments.seeding import Streams
from boidlab.features.base import Snapshot
from boidlab.policies.base import Policy


class Task(Protocol):
    """What an experiment scores: rewards for learners and metrics for the record."""

    metric_names: tuple[str, ...]

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Rewards (M,) of ``birds`` for the step from ``before`` to ``after``."""
        ...

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        """One value per metric name for this step (entry t describes the world after t)."""
        ...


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
    world after each step, present when recorded. final: the last state.
    """

    total_reward: float
    metrics: dict[str, NDArray[np.float64]]
    final: FlockState
    positions: NDArray[np.float64] | None = None
    headings: NDArray[np.float64] | None = None
    speeds: NDArray[np.float64] | None = None
    rewards: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    team_rewards: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))


def run_episode(
    state: FlockState,
    leader_path: LeaderPath,
    leader: int,
    teams: list[Team],
    task: Task,
    world: WorldConfig,
    steps: int,
    streams: Streams,
    *,
    record: bool = False,
    metrics: bool = True,
    maze: Maze | None = None,
) -> Episode:
    """Fly ``steps`` synchronous steps from ``state``.

    ``metrics=False`` skips the task's metrics (training needs only rewards).
    In a ``maze``, every move is checked against the walls (:func:`collide`).

    Each step: every team acts on the same snapshot (the leader's path too),
    all birds move at once, each team observes its birds' rewards. Learners
    update inside their policy. The loop is over steps and teams, never birds.
    """
    n = state.n
    per_step = {name: np.empty(steps) for name in task.metric_names} if metrics else {}
    team_rewards = np.empty((steps, len(teams)))
    if record:
        positions = np.empty((steps, n, 2))
        headings = np.empty((steps, n))
        speeds = np.empty((steps, n))
    for t in range(steps):
        snapshot = Snapshot.of(state, world, maze)
        turns = np.zeros(n)
        speed_changes = np.zeros(n)
        turns[leader], speed_changes[leader] = leader_path.control(
            state.positions[leader], state.headings[leader], state.speeds[leader], streams.leader
        )
        for team in teams:
            controls = team.policy.act(snapshot, team.birds, streams.policy)
            turns[team.birds] = controls.turns
            speed_changes[team.birds] = controls.speed_changes
        after = integrate(state, turns, speed_changes, world.max_speed)
        if maze is not None:
            after = collide(state, after, maze)
        for k, team in enumerate(teams):
            rewards = task.reward(state, after, team.birds)
            team.policy.observe(rewards)
            team_rewards[t, k] = rewards.sum()
        if metrics:
            for name, value in task.step_metrics(state, after).items():
                per_step[name][t] = value
        if record:
            positions[t] = after.positions
            headings[t] = after.headings
            speeds[t] = after.speeds
        state = after
    final_snapshot = Snapshot.of(state, world, maze)
    for team in teams:
        team.policy.end_episode(final_snapshot, team.birds)
    step_rewards = team_rewards.sum(axis=1)
    episode = Episode(
        float(step_rewards.sum()),
        per_step,
        state,
        rewards=step_rewards,
        team_rewards=team_rewards,
    )
    if record:
        episode.positions, episode.headings, episode.speeds = positions, headings, speeds
    return episode
