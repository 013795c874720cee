"""The episode loop shared by every experiment: snapshot, decide, move, score, record."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.leaders import LeaderPath
from boidlab.core.maze import Maze, collide
from boidlab.core.world import FlockState, WorldConfig, integrate
from boidlab.features.base import Snapshot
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
        out = np.empty((before.shape[0], birds.shape[0]))
        for w in range(before.shape[0]):
            out[w] = self.reward(*world_states(before, after, touched, w, roles), birds)
        return out

    def metrics_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`step_metrics` in every world (B, metrics), world by world."""
        rows = []
        for w in range(before.shape[0]):
            values = self.step_metrics(*world_states(before, after, touched, w, roles))
            rows.append([values[name] for name in self.metric_names])
        return np.array(rows, dtype=np.float64).reshape(before.shape[0], len(self.metric_names))


def world_states(
    before: FlockBatch,
    after: FlockBatch,
    touched: NDArray[np.bool_] | None,
    w: int,
    roles: NDArray[np.int8] | None = None,
) -> tuple[FlockState, FlockState]:
    """World ``w`` of a batch before and after a step, as the runner hands a world's
    states to its task."""
    state_after = after.world(w, roles)
    if touched is not None:
        state_after = replace(state_after, touched=touched[w].copy())
    return before.world(w, roles), state_after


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


class Simulation:
    """One episode, advanced a step at a time (the viewer drives it; so does run_episode).

    Each step: every team acts on the same snapshot (the leader's path too),
    all birds move at once (in a maze every move is checked against the walls,
    :func:`collide`), and each team observes its birds' rewards; learners
    update inside their policy. The loop is over teams, never birds.
    """

    def __init__(self, setup: Setup) -> None:
        self.setup = setup
        self.state = setup.state
        self.t = 0

    def step(self, metrics: bool = True) -> tuple[NDArray[np.float64], dict[str, float]]:
        """Advance one step; return each team's summed reward (teams,) and the step's metrics."""
        su = self.setup
        state, leader, n = self.state, su.leader, self.state.n
        snapshot = Snapshot.of(state, su.world, su.maze)
        turns = np.zeros(n)
        speed_changes = np.zeros(n)
        turns[leader], speed_changes[leader] = su.leader_path.control(
            state.positions[leader], state.headings[leader], state.speeds[leader], su.streams.leader
        )
        for team in su.teams:
            controls = team.policy.act(snapshot, team.birds, su.streams.policy)
            turns[team.birds] = controls.turns
            speed_changes[team.birds] = controls.speed_changes
        after = integrate(state, turns, speed_changes, su.world.max_speed)
        if su.maze is not None:
            after = collide(state, after, su.maze, exempt=su.wall_exempt)
        rewards = np.empty(len(su.teams))
        for k, team in enumerate(su.teams):
            r = su.task.reward(state, after, team.birds)
            team.policy.observe(r)
            rewards[k] = r.sum()
        values = su.task.step_metrics(state, after) if metrics else {}
        self.state = after
        self.t += 1
        return rewards, values

    def finish(self) -> None:
        """Let the learners close the episode from its final snapshot."""
        snapshot = Snapshot.of(self.state, self.setup.world, self.setup.maze)
        for team in self.setup.teams:
            team.policy.end_episode(snapshot, team.birds)


def run_episode(setup: Setup, steps: int, *, record: bool = False, metrics: bool = True) -> Episode:
    """Fly ``steps`` synchronous steps of a :class:`Simulation` and collect what happened.

    ``metrics=False`` skips the task's metrics (training needs only rewards).
    """
    sim = Simulation(setup)
    n = setup.state.n
    per_step = {name: np.empty(steps) for name in setup.task.metric_names} if metrics else {}
    team_rewards = np.empty((steps, len(setup.teams)))
    if record:
        positions = np.empty((steps, n, 2))
        headings = np.empty((steps, n))
        speeds = np.empty((steps, n))
    for t in range(steps):
        team_rewards[t], values = sim.step(metrics)
        for name, value in values.items():
            per_step[name][t] = value
        if record:
            positions[t] = sim.state.positions
            headings[t] = sim.state.headings
            speeds[t] = sim.state.speeds
    sim.finish()
    step_rewards = team_rewards.sum(axis=1)
    episode = Episode(
        float(step_rewards.sum()),
        per_step,
        sim.state,
        rewards=step_rewards,
        team_rewards=team_rewards,
        start=setup.state,
    )
    if record:
        episode.positions, episode.headings, episode.speeds = positions, headings, speeds
    return episode
