"""Simulations built from a few choices, for the viewer and recordings (no learning)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from boidlab.io.weights import WeightsFile
from boidlab.policies import LinearQPolicy
from boidlab.policies.noisy import learner_of
from boidlab.sim.loop import Simulation
from boidlab.sim.seeding import Purpose, episode_streams
from boidlab.tasks.registry import get_task


@dataclass(frozen=True)
class LiveSpec:
    """What to fly: the experiment, its configuration, the policy and its weights, the
    exploration rate and the run's options (a flock's ``size``, the ``maze``, a trio's
    ``follower``: see the task's :class:`~boidlab.tasks.spec.TaskSpec`)."""

    experiment: str
    config: Any
    policy: str
    weights: WeightsFile | None = None
    epsilon: float = 0.0
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """A short name for titles: the policy, with its features for q."""
        if self.policy == "q" and self.weights is not None:
            return f"q ({self.weights.feature_set.name})"
        return self.policy


def make_simulation(spec: LiveSpec, seed: int) -> Simulation:
    """A fresh simulation of ``spec`` whose start and leader come from ``seed``."""
    task = get_task(spec.experiment)
    (streams,) = episode_streams(seed, Purpose.EVAL, 1)
    policy = task.make_policy(spec.policy, spec.config, weights=spec.weights, epsilon=spec.epsilon)
    options = task.options_for({**spec.options, "weights": spec.weights})
    sensing = task.sensed(policy, seed, options)
    return Simulation(task.setup(spec.config, sensing, streams, options))


def set_epsilon(sim: Simulation, epsilon: float) -> None:
    """Change the exploration rate of every learned policy in ``sim``."""
    for team in sim.setup.teams:
        policy = learner_of(team.policy)
        if isinstance(policy, LinearQPolicy):
            policy.epsilon = epsilon


def waypoints(sim: Simulation) -> np.ndarray | None:
    """The leader's planned waypoints (K, 2) in a maze, else None."""
    return getattr(sim.setup.leader_path, "waypoints", None)
