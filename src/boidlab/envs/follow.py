"""Gymnasium environments with one learning bird: ``boidlab/FollowLeader-v0`` and
``boidlab/MazeFollow-v0``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from boidlab.core.actions import N_ACTIONS
from boidlab.core.errors import BoidlabError
from boidlab.core.overrides import apply_overrides
from boidlab.envs._common import (
    RENDER_FPS,
    RENDER_MODES,
    Episodes,
    ExternalPolicy,
    Renderer,
    box,
    capped,
    check_actions,
    check_length,
    check_render_mode,
    in_box,
    local,
    relative_bounds,
    top_speed,
)
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.features.maze import WALL_REACH
from boidlab.sim.episode import Setup
from boidlab.sim.loop import Simulation
from boidlab.sim.seeding import Streams

LEADER, LEARNER = 0, 1


class _OneBirdEnv(gym.Env[NDArray[np.float32], int]):
    """A leader and one bird flown by the caller; subclasses build the episode."""

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
    }
    title = "boidlab"
    task = ""

    def __init__(
        self,
        config: Any,
        render_mode: str | None,
        max_steps: int | None,
        purpose: str,
        info_features: bool,
        options: dict[str, Any],
    ) -> None:
        from boidlab.tasks.registry import TASKS

        self.config = config
        self.render_mode = check_render_mode(render_mode)
        self.info_features = bool(info_features)
        self._episodes = Episodes(
            TASKS[self.task], config, options, purpose, check_length("max_steps", max_steps)
        )
        self.feature_set = get_feature_set(config.features)
        self.action_space = spaces.Discrete(N_ACTIONS)
        low, high = self._bounds()
        self.observation_space = box(low, high)
        self._pilot = ExternalPolicy()
        self._sim: Simulation | None = None
        self._renderer: Renderer | None = None

    @property
    def max_steps(self) -> int | None:
        """The episode length asked for (None: the purpose's own)."""
        return self._episodes.length

    @property
    def purpose(self) -> str:
        """'train' or 'eval': which of boidlab's episode streams reset draws from."""
        return self._episodes.purpose

    @property
    def episode_steps(self) -> int:
        """The length of an episode now: ``max_steps``, else the training episode's length
        or, in evaluation, ``boidlab eval``'s."""
        return self._episodes.steps

    # What subclasses provide.
    def _bounds(self) -> tuple[list[float], list[float]]:
        low, high = relative_bounds(top_speed(self.config))
        return [*low, 0.0], [*high, self.config.world.max_speed]

    def _setup(self, streams: Streams) -> Setup:
        raise NotImplementedError

    def _extra(self, sim: Simulation) -> list[float]:
        return []

    # The Gymnasium API.
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        streams = self._episodes.start(seed, options)
        super().reset(seed=seed)
        # The learner's own draws (exploration) share the episode's policy stream,
        # as in boidlab's training loop: env.unwrapped.np_random.
        self._np_random = streams.policy
        self._sim = Simulation(self._setup(streams), batched=True)
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info({})

    def step(self, action: int) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._sim is None:
            raise BoidlabError("call reset() before step()")
        self._pilot.actions = check_actions([action])
        _, metrics = self._sim.step(metrics=True)
        reward = float(self._pilot.rewards[0])
        summary = self._episodes.add(self._sim, metrics, reward)
        truncated = summary is not None
        if self.render_mode == "human":
            self.render()
        info = self._info(metrics)
        if summary is not None:
            info["episode_metrics"] = summary
            info.update(summary)  # where SB3's Monitor(info_keywords=...) reads them
        return self._observation(), reward, False, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None or self._sim is None:
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(self._sim, self.title)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # Sensing.
    def _observation(self) -> NDArray[np.float32]:
        assert self._sim is not None
        state = self._sim.state
        r = self._sim.setup.world.crash_radius
        heading = state.headings[LEARNER]
        rel = capped(local(state.positions[LEADER] - state.positions[LEARNER], heading) / r)
        vel = state.velocities
        dv = local(vel[LEADER] - vel[LEARNER], heading)
        obs = [*rel, *dv, state.speeds[LEARNER], *self._extra(self._sim)]
        return in_box(np.asarray(obs), self.observation_space)

    def _info(self, metrics: dict[str, float]) -> dict[str, Any]:
        assert self._sim is not None
        sim = self._sim
        state = sim.state
        distance = float(np.hypot(*(state.positions[LEARNER] - state.positions[LEADER])))
        band = self.config.metrics
        info: dict[str, Any] = {
            "step": sim.t,
            "distance": distance,
            "in_band": bool(band.in_band(np.array(distance))),
            "crash": distance < band.crash_distance,
            "metrics": metrics,
        }
        if self.info_features:
            snapshot = Snapshot.of(state, sim.setup.world, sim.setup.maze)
            info["features"] = self.feature_set(snapshot, np.array([LEARNER]))[0]
        return info


_COMMON_INFO = """``info`` after every step: ``step``; ``distance`` to the leader; ``in_band``
    and ``crash`` by the follow metrics' distances; ``metrics``, the step's values of
    every metric ``boidlab eval`` counts. When an episode is truncated ``info`` also
    holds the episode's summary, as ``boidlab eval`` prints it, under
    ``episode_metrics`` and as top-level keys (``Monitor(env,
    info_keywords=("ideal_distance", "crashes"))`` logs them). ``info["features"]`` (the
    learner's features of all 91 actions, what boidlab's linear Q-learner acts on) only
    with ``info_features=True``: computing them costs more than the rest of the step."""


class FollowLeaderEnv(_OneBirdEnv):
    """## Description

    One bird learns to follow a leader that flies a smooth random path at a
    constant speed (the follow experiment of the paper, Section 5.2.1). The
    leader's flight is part of the environment.

    ## Action Space

    ``Discrete(91)``: 13 heading changes [-45, -35, -20, -10, -5, -2, 0, 2, 5,
    10, 20, 35, 45] degrees times 7 speed changes [-0.3 ... 0.3]; action
    ``a = 7 * turn_index + speed_index``. Speed stays within [0, 3].

    ## Observation Space

    ``Box((5,), float32)``, bounded, in the bird's own frame (ahead, to its right): the
    leader's position relative to the bird in crash radii (2; within 20 of them, a
    leader farther away is reported at 20 in its direction), the leader's velocity
    relative to the bird's (2; within twice the top speed) and the bird's speed (1).

    ## Rewards

    ``reward.kind=paper`` (default, the paper's): -20 inside the crash radius of 30;
    otherwise +5 for a step closer to the leader and -1 for one that is not. Standard RL
    games it (docs/envs.md). ``reward.kind=band``: +1 for a step ending in the ideal band
    [28, 40], -2 for one closer than 28, and potential-based shaping toward the band.

    ## Info

    INFO

    ## Starting State

    The leader at a random place and heading; the bird behind it between 30
    and 100 units away, heading within 45 degrees of the leader's.

    ## Episode End

    No terminal state; truncated after ``max_steps`` steps (default: 400, the training
    episode; 5000, ``boidlab eval``'s run, in evaluation). ``gymnasium.make`` adds a
    ``TimeLimit`` at the registered 400: pass ``max_episode_steps`` for longer episodes.

    ## Arguments

    ``gymnasium.make("boidlab/FollowLeader-v0", render_mode=None, max_steps=None,
    settings=(), purpose="train", info_features=False)``. ``settings``: ``NAME=VALUE``
    strings for any field of ``FollowConfig``, as ``--set`` on the command line (e.g.
    ``"reward.kind=band"``). ``purpose="eval"`` (or ``reset(seed=s,
    options={"purpose": "eval"})``): episode 0 of seed ``s`` is the run of ``boidlab
    eval follow --seed s``.

    ## Version History

    * v0: initial version.
    """

    title = "FollowLeader-v0"
    task = "follow"

    def __init__(
        self,
        render_mode: str | None = None,
        max_steps: int | None = None,
        settings: Sequence[str] = (),
        purpose: str = "train",
        info_features: bool = False,
    ) -> None:
        from boidlab.tasks.follow import FollowConfig

        config = apply_overrides(FollowConfig(), settings, "settings")
        super().__init__(config, render_mode, max_steps, purpose, info_features, {})

    def _setup(self, streams: Streams) -> Setup:
        from boidlab.tasks.follow import follow_setup

        return follow_setup(self.config, self._pilot, streams)


class MazeFollowEnv(_OneBirdEnv):
    """## Description

    One bird follows a leader that plans its way through a maze with uniform
    cost search (Section 5.2.3), and must keep off the walls: a move into a
    wall stops the bird there.

    ## Action Space

    ``Discrete(91)``, as ``boidlab/FollowLeader-v0``.

    ## Observation Space

    ``Box((8,), float32)``, bounded: the five values of FollowLeader-v0, then the
    nearest wall point within 60 units in the bird's frame, in units of 60 (2; zeros
    when none is in reach), and 1 if a wall is in reach, else 0.

    ## Rewards

    The maze reward of Section 4.2.3: -1000 for touching a wall; -2 / dist
    inside the crash radius of the leader; -dist / 2 for a step away from it;
    +dist / 8 for a step closer or at the same distance.

    ## Info

    INFO ``wall_touch``: whether the bird's move was stopped by a wall.

    ## Starting State

    The leader at the maze's start cell ``S``; the bird 40 units behind it on
    free ground, in a direction the seed draws.

    ## Episode End

    Truncated after ``max_steps`` steps (default 1200, the paper's trial, in training
    and in evaluation).

    ## Arguments

    ``gymnasium.make("boidlab/MazeFollow-v0", maze="train", render_mode=None,
    max_steps=None, settings=(), purpose="train", info_features=False)``. ``maze``:
    ``train``, ``test`` or a maze file's path; ``settings``: ``NAME=VALUE`` strings for
    ``MazeConfig``; ``purpose``, as FollowLeader-v0 (``boidlab eval maze``).

    ## Version History

    * v0: initial version.
    """

    title = "MazeFollow-v0"
    task = "maze"

    def __init__(
        self,
        maze: str = "train",
        render_mode: str | None = None,
        max_steps: int | None = None,
        settings: Sequence[str] = (),
        purpose: str = "train",
        info_features: bool = False,
    ) -> None:
        from boidlab.mazes import resolve_maze
        from boidlab.tasks.maze import MazeConfig

        self.maze = resolve_maze(maze)
        config = apply_overrides(MazeConfig(), settings, "settings")
        options = {"maze": self.maze}
        super().__init__(config, render_mode, max_steps, purpose, info_features, options)

    def _bounds(self) -> tuple[list[float], list[float]]:
        low, high = super()._bounds()
        return [*low, -1.0, -1.0, 0.0], [*high, 1.0, 1.0, 1.0]

    def _setup(self, streams: Streams) -> Setup:
        from boidlab.tasks.maze import maze_setup

        return maze_setup(self.config, self.maze, self._pilot, streams)

    def _extra(self, sim: Simulation) -> list[float]:
        state = sim.state
        p = state.positions[LEARNER]
        dist, near = self.maze.nearest_wall(p[None, :], WALL_REACH)
        if not np.isfinite(dist[0]):
            return [0.0, 0.0, 0.0]
        rel = local(near[0] - p, state.headings[LEARNER]) / WALL_REACH
        return [*rel, 1.0]

    def _info(self, metrics: dict[str, float]) -> dict[str, Any]:
        info = super()._info(metrics)
        assert self._sim is not None
        touched = self._sim.state.touched
        info["wall_touch"] = bool(touched is not None and touched[LEARNER])
        return info


for _cls in (FollowLeaderEnv, MazeFollowEnv):
    _cls.__doc__ = (_cls.__doc__ or "").replace("INFO", _COMMON_INFO)
