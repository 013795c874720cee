"""Simulations built from a few choices, for the viewer and recordings (no learning)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from boidlab.core.maze import Maze
from boidlab.io.weights import WeightsFile
from boidlab.policies import LinearQPolicy, Policy
from boidlab.sim.loop import Simulation
from boidlab.sim.seeding import Purpose, episode_streams

EXPERIMENTS = ("follow", "flock", "maze")


@dataclass(frozen=True)
class LiveSpec:
    """What to fly: the experiment, its configuration, the policy and its weights."""

    experiment: str
    config: Any
    policy: str
    weights: WeightsFile | None = None
    epsilon: float = 0.0
    size: int = 16
    maze: Maze | None = None
    follower: Policy | None = None

    @property
    def label(self) -> str:
        """A short name for titles: the policy, with its features for q."""
        if self.policy == "q" and self.weights is not None:
            return f"q ({self.weights.feature_set.name})"
        return self.policy


def make_simulation(spec: LiveSpec, seed: int) -> Simulation:
    """A fresh simulation of ``spec`` whose start and leader come from ``seed``."""
    (streams,) = episode_streams(seed, Purpose.EVAL, 1)
    if spec.experiment == "follow":
        from boidlab.tasks.follow import follow_setup, make_policy

        policy = make_policy(spec.policy, spec.config, weights=spec.weights, epsilon=spec.epsilon)
        return Simulation(follow_setup(spec.config, policy, streams))
    if spec.experiment == "flock":
        from boidlab.tasks.flock import flock_setup, make_flock_policy

        policy = make_flock_policy(
            spec.policy, spec.config, weights=spec.weights, epsilon=spec.epsilon
        )
        follower = spec.follower if spec.size == 3 else None
        return Simulation(flock_setup(spec.config, policy, spec.size, streams, follower))
    from boidlab.tasks.maze import make_maze_policy, maze_setup

    assert spec.maze is not None
    policy = make_maze_policy(spec.policy, spec.config, weights=spec.weights, epsilon=spec.epsilon)
    return Simulation(maze_setup(spec.config, spec.maze, policy, streams))


def set_epsilon(sim: Simulation, epsilon: float) -> None:
    """Change the exploration rate of every learned policy in ``sim``."""
    for team in sim.setup.teams:
        if isinstance(team.policy, LinearQPolicy):
            team.policy.epsilon = epsilon


def waypoints(sim: Simulation) -> np.ndarray | None:
    """The leader's planned waypoints (K, 2) in a maze, else None."""
    return getattr(sim.setup.leader_path, "waypoints", None)
