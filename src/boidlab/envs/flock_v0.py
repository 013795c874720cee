"""PettingZoo flock environment: ``boidlab.envs.flock_v0.parallel_env(n_birds=16)``."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from boidlab.core.actions import N_ACTIONS
from boidlab.core.neighbours import nearest_others
from boidlab.core.overrides import apply_overrides
from boidlab.envs._common import (
    RENDER_FPS,
    RENDER_MODES,
    EpisodeSeeds,
    ExternalPolicy,
    Renderer,
    check_actions,
    check_render_mode,
    local,
)
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.features.flock import centroids_of_others
from boidlab.sim.loop import Simulation

N_OBSERVATIONS = 11


class FlockParallelEnv(ParallelEnv):
    """## Description

    A leader flies a smooth random path; every other bird is an agent
    (``bird_1`` ... ``bird_{n-1}``) and all act at once, synchronously, as in
    the paper's flock (Sections 4.2 and 5.2.2). The leader's path is part of
    the environment.

    ## Action Space

    ``Discrete(91)`` per agent: 13 heading changes times 7 speed changes, as
    ``boidlab/FollowLeader-v0``.

    ## Observation Space

    ``Box(-inf, inf, (11,), float32)`` per agent, in the bird's own frame
    (ahead, to its right), distances in units of the crash radius: the leader's
    relative position (2) and velocity (2), the centroid of the other birds (2),
    the two nearest other birds (4; zeros where the flock has fewer), and the
    bird's speed (1). ``infos[agent]["features"]``: the ``flock-v1`` features
    (91, F) of every action.

    ## Rewards

    The flock reward of Section 4.2.3 with boidlab's defaults: -20 for one
    bird inside the too-close radius, -40 for two or more (which then replace
    the other terms); otherwise +2 for a step toward the others' centroid and
    +5 for a step closer to the leader, else -1.

    ## Starting State

    The leader at a random place and heading; the agents in a disc behind it,
    about 40 units of room each, headings within 30 degrees of the leader's.

    ## Episode End

    No terminal state; every agent is truncated after ``max_steps`` steps.

    ## Arguments

    ``parallel_env(n_birds=16, render_mode=None, max_steps=400, settings=())``:
    ``n_birds`` counts the leader; ``settings`` are ``NAME=VALUE`` strings for
    any field of ``FlockConfig``.

    ## Version History

    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "boidlab_flock_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        n_birds: int = 16,
        render_mode: str | None = None,
        max_steps: int = 400,
        settings: Sequence[str] = (),
    ) -> None:
        from boidlab.tasks.flock import FlockConfig, check_size

        check_size(n_birds)
        if int(max_steps) <= 0:
            raise ValueError(f"max_steps must be a whole number above 0, got {max_steps!r}")
        self.config = apply_overrides(FlockConfig(), settings, "settings")
        self.n_birds = n_birds
        self.max_steps = int(max_steps)
        self.render_mode = check_render_mode(render_mode)
        self.possible_agents = [f"bird_{i}" for i in range(1, n_birds)]
        self.agents: list[str] = []
        self.feature_set = get_feature_set(self.config.features)
        self._birds = np.arange(1, n_birds)
        self._seeds = EpisodeSeeds()
        self._pilot = ExternalPolicy()
        self._sim: Simulation | None = None
        self._renderer: Renderer | None = None
        self.np_random = np.random.default_rng()

    @functools.cache  # noqa: B019 - one space per agent, kept for seeding
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(N_OBSERVATIONS,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(N_ACTIONS)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        from boidlab.tasks.flock import flock_setup

        streams = self._seeds.next(seed)
        self.np_random = streams.policy
        self._sim = Simulation(flock_setup(self.config, self._pilot, self.n_birds, streams))
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        return self._observations(), self._infos()

    def step(
        self, actions: dict[str, int]
    ) -> tuple[
        dict[str, NDArray[np.float32]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if self._sim is None or not self.agents:
            raise RuntimeError("call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        self._pilot.actions = check_actions([actions[a] for a in self.agents])
        self._sim.step(metrics=False)
        rewards = {a: float(r) for a, r in zip(self.agents, self._pilot.rewards, strict=True)}
        done = self._sim.t >= self.max_steps
        observations, infos = self._observations(), self._infos()
        terminations = {a: False for a in self.agents}
        truncations = {a: done for a in self.agents}
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None or self._sim is None:
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(self._sim, f"flock_v0, {self.n_birds} birds")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _observations(self) -> dict[str, NDArray[np.float32]]:
        assert self._sim is not None
        state = self._sim.state
        birds = self._birds
        r = self._sim.setup.world.crash_radius
        pos, head = state.positions[birds], state.headings[birds]
        vel = state.velocities
        leader = local(state.positions[0] - pos, head) / r
        dv = local(vel[0] - vel[birds], head)
        centre = local(centroids_of_others(state.positions, birds) - pos, head) / r
        _, idx = nearest_others(pos, state.positions, birds, k=2)
        near = []
        for k in range(2):
            j = idx[:, k]
            has = j >= 0
            rel = local(state.positions[np.where(has, j, birds)] - pos, head) / r
            near.append(np.where(has[:, None], rel, 0.0))
        obs = np.concatenate([leader, dv, centre, *near, state.speeds[birds, None]], axis=1)
        obs = obs.astype(np.float32)
        return {f"bird_{b}": obs[k] for k, b in enumerate(birds)}

    def _infos(self) -> dict[str, dict[str, Any]]:
        assert self._sim is not None
        sim = self._sim
        snapshot = Snapshot.of(sim.state, sim.setup.world, sim.setup.maze)
        phi = self.feature_set(snapshot, self._birds)
        return {f"bird_{b}": {"features": phi[k], "step": sim.t} for k, b in enumerate(self._birds)}


def parallel_env(**kwargs: Any) -> FlockParallelEnv:
    """The flock as a PettingZoo ``ParallelEnv`` (see :class:`FlockParallelEnv`)."""
    return FlockParallelEnv(**kwargs)


def env(**kwargs: Any) -> Any:
    """The flock as a PettingZoo AEC environment (``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))
