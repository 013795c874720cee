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
from boidlab.core.errors import BoidlabError
from boidlab.core.neighbours import nearest_others
from boidlab.core.overrides import apply_overrides
from boidlab.envs._common import (
    RENDER_FPS,
    RENDER_MODES,
    SENSE_RANGE,
    Episodes,
    ExternalPolicy,
    Frame,
    Renderer,
    box,
    capped,
    check_actions,
    check_length,
    check_render_mode,
    in_box,
    relative_bounds,
    top_speed,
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

    ``Box((11,), float32)`` per agent, bounded, in the bird's own frame (ahead, to its
    right), distances in crash radii and within 20 of them (a bird farther away is
    reported at 20 in its direction): the leader's relative position (2) and velocity
    (2), the centroid of the other birds (2), the two nearest other birds within 20
    crash radii (4; zeros where there are fewer), and the bird's speed (1).

    ``state()``: the whole flock for a centralized critic, ``state_space`` ``Box((4 n,),
    float32)``: each bird's position relative to the leader in crash radii (within 20)
    and its velocity, in the world's frame, leader first.

    ## Rewards

    ``reward.kind=paper`` (default): the flock reward of Section 4.2.3 with boidlab's
    defaults: -20 for one bird inside the too-close radius, -40 for two or more (which
    then replace the other terms); otherwise +2 for a step toward the others' centroid
    and +5 for a step closer to the leader, else -1: a step back and forth earns +5 - 1
    for no progress (docs/envs.md). ``reward.kind=cohesive``: +1 for a step ending
    uncrowded within 80 of the others' centroid and 150 of the leader, -2 for one too
    close to another bird, and potential-based shaping (0.05 a unit) on the distances to
    the centroid and the leader.

    ## Info

    Each agent's ``info`` after every step: ``step``; its ``distance`` to the leader,
    ``nearest`` other bird's distance (inf when none is within 20 crash radii) and
    ``crash`` (one closer than the crash radius);
    ``metrics``, the flock's per-step metrics (cohesion, separation, alignment, ...),
    one dict shared by all agents. When the episode is truncated every agent's ``info``
    also holds the episode's summary as ``boidlab eval flock`` prints it, under
    ``episode_metrics`` and as top-level keys. ``infos[agent]["features"]`` (the
    ``flock-v1`` features of all 91 actions) only with ``info_features=True``.

    ## Starting State

    The leader at a random place and heading; the agents in a disc behind it,
    about 40 units of room each, headings within 30 degrees of the leader's.

    ## Episode End

    No terminal state; every agent is truncated after ``max_cycles`` steps (default
    400, the training episode; 5000, ``boidlab eval``'s run, in evaluation).

    ## Arguments

    ``parallel_env(n_birds=16, render_mode=None, max_cycles=None, settings=(),
    purpose="train", info_features=False)``: ``n_birds`` counts the leader;
    ``max_steps`` is another name of ``max_cycles``; ``settings`` are ``NAME=VALUE``
    strings for any field of ``FlockConfig``; ``purpose="eval"`` (or ``reset(seed=s,
    options={"purpose": "eval"})``): episode 0 of seed ``s`` is ``boidlab eval flock
    --size n_birds --seed s``'s run.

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
        max_cycles: int | None = None,
        settings: Sequence[str] = (),
        purpose: str = "train",
        info_features: bool = False,
        max_steps: int | None = None,
    ) -> None:
        from boidlab.tasks.flock import SPEC, FlockConfig, check_size

        check_size(n_birds)
        max_cycles = check_length("max_cycles", max_cycles)
        max_steps = check_length("max_steps", max_steps)
        if max_cycles is not None and max_steps is not None and max_cycles != max_steps:
            raise BoidlabError(
                f"max_steps is another name of max_cycles; got {max_steps} and {max_cycles}"
            )
        self.config = apply_overrides(FlockConfig(), settings, "settings")
        self.n_birds = int(n_birds)
        self.render_mode = check_render_mode(render_mode)
        self.info_features = bool(info_features)
        self._episodes = Episodes(
            SPEC,
            self.config,
            {"size": self.n_birds},
            purpose,
            max_cycles if max_cycles is not None else max_steps,
            ignored=("options",),  # PettingZoo's API tests probe reset with it
        )
        self.possible_agents = [f"bird_{i}" for i in range(1, n_birds)]
        self.agents: list[str] = []
        self.feature_set = get_feature_set(self.config.features)
        self._birds = np.arange(1, n_birds)
        self._pilot = ExternalPolicy()
        self._sim: Simulation | None = None
        self._renderer: Renderer | None = None
        self.np_random = np.random.default_rng()
        world = self.config.world
        top = top_speed(self.config)
        low, high = relative_bounds(top)
        near = [-SENSE_RANGE] * 6
        self._observation_space = box(
            [*low, *near, 0.0], [*high, *(-x for x in near), world.max_speed]
        )
        per_bird = [-SENSE_RANGE, -SENSE_RANGE, -top, -top]
        self.state_space = box(per_bird * self.n_birds, [-x for x in per_bird] * self.n_birds)

    @property
    def max_cycles(self) -> int | None:
        """The episode length asked for (None: the purpose's own)."""
        return self._episodes.length

    @max_cycles.setter
    def max_cycles(self, value: int | None) -> None:  # PettingZoo's parallel_api_test sets it
        self._episodes.length = check_length("max_cycles", value)

    @property
    def max_steps(self) -> int:
        """Another name of :attr:`episode_steps`."""
        return self.episode_steps

    @property
    def purpose(self) -> str:
        """'train' or 'eval': which of boidlab's episode streams reset draws from."""
        return self._episodes.purpose

    @property
    def episode_steps(self) -> int:
        """The length of an episode now: ``max_cycles``, else the training episode's
        length or, in evaluation, ``boidlab eval``'s."""
        return self._episodes.steps

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(N_ACTIONS)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        from boidlab.tasks.flock import flock_setup

        streams = self._episodes.start(seed, options)
        self.np_random = streams.policy
        self._sim = Simulation(
            flock_setup(self.config, self._pilot, self.n_birds, streams), batched=True
        )
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        observations, near = self._observations()
        return observations, self._infos({}, near)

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
            raise BoidlabError("call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise BoidlabError(f"no action for {', '.join(missing)}")
        self._pilot.actions = check_actions([actions[a] for a in self.agents])
        _, metrics = self._sim.step(metrics=True)
        rewards = {a: float(r) for a, r in zip(self.agents, self._pilot.rewards, strict=True)}
        summary = self._episodes.add(self._sim, metrics, float(self._pilot.rewards.sum()))
        done = summary is not None
        observations, near = self._observations()
        infos = self._infos(metrics, near)
        if summary is not None:
            for info in infos.values():
                info["episode_metrics"] = summary
                info.update(summary)
        terminations = {a: False for a in self.agents}
        truncations = {a: done for a in self.agents}
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> NDArray[np.float32]:
        """The whole flock now, in :attr:`state_space`."""
        if self._sim is None:
            raise BoidlabError("call reset() before state()")
        state = self._sim.state
        r = self._sim.setup.world.crash_radius
        rel = capped((state.positions - state.positions[0]) / r)
        values = np.concatenate([rel, state.velocities], axis=1).ravel()
        return in_box(values, self.state_space)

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

    def _observations(
        self,
    ) -> tuple[dict[str, NDArray[np.float32]], NDArray[np.float64]]:
        """Every agent's observation, and its nearest other bird's distance (M,)."""
        assert self._sim is not None
        state = self._sim.state
        birds = self._birds
        r = self._sim.setup.world.crash_radius
        everyone = state.positions
        pos = everyone[birds]
        dist, idx = nearest_others(pos, everyone, birds, k=2, radius=SENSE_RANGE * r)
        has = idx >= 0  # (M, 2)
        # The leader, the others' centroid and the two nearest, as seen from each bird.
        seen = np.empty((birds.shape[0], 4, 2))
        seen[:, 0] = everyone[0]
        seen[:, 1] = centroids_of_others(everyone, birds)
        seen[:, 2:] = everyone[np.where(has, idx, birds[:, None])]
        seen -= pos[:, None, :]
        frame = Frame(state.headings[birds])
        rel = capped(frame.local(seen, axis=1) / r)
        rel[:, 2:] *= has[..., None]  # zeros where the flock has fewer birds
        vel = state.velocities
        obs = np.empty((birds.shape[0], N_OBSERVATIONS))
        obs[:, 0:2] = rel[:, 0]
        obs[:, 2:4] = frame.local(vel[0] - vel[birds])
        obs[:, 4:10] = rel[:, 1:].reshape(-1, 6)
        obs[:, 10] = state.speeds[birds]
        obs = in_box(obs, self._observation_space)
        nearest = np.where(idx[:, 0] >= 0, dist[:, 0], np.inf)
        return {f"bird_{b}": obs[k] for k, b in enumerate(birds)}, nearest

    def _infos(
        self, metrics: dict[str, float], nearest: NDArray[np.float64]
    ) -> dict[str, dict[str, Any]]:
        assert self._sim is not None
        sim = self._sim
        state = sim.state
        birds = self._birds
        to_leader = np.hypot(*(state.positions[birds] - state.positions[0]).T)
        crash = nearest < sim.setup.world.crash_radius
        infos = {
            f"bird_{b}": {
                "step": sim.t,
                "distance": float(to_leader[k]),
                "nearest": float(nearest[k]),
                "crash": bool(crash[k]),
                "metrics": metrics,
            }
            for k, b in enumerate(birds)
        }
        if self.info_features:
            snapshot = Snapshot.of(state, sim.setup.world, sim.setup.maze)
            phi = self.feature_set(snapshot, birds)
            for k, b in enumerate(birds):
                infos[f"bird_{b}"]["features"] = phi[k]
        return infos


def parallel_env(**kwargs: Any) -> FlockParallelEnv:
    """The flock as a PettingZoo ``ParallelEnv`` (see :class:`FlockParallelEnv`)."""
    return FlockParallelEnv(**kwargs)


def env(**kwargs: Any) -> Any:
    """The flock as a PettingZoo AEC environment (``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))
