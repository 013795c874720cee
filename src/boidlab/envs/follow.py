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

    def __init__(self, config: Any, render_mode: str | None, max_steps: int | None) -> None:
        self.config = config
        self.render_mode = check_render_mode(render_mode)
        self.max_steps = int(max_steps if max_steps is not None else config.steps)
        if self.max_steps <= 0:
            raise ValueError(f"max_steps must be a whole number above 0, got {max_steps!r}")
        self.feature_set = get_feature_set(config.features)
        self.action_space = spaces.Discrete(N_ACTIONS)
        n = self._n_observations()
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self._seeds = EpisodeSeeds()
        self._pilot = ExternalPolicy()
        self._sim: Simulation | None = None
        self._renderer: Renderer | None = None

    # What subclasses provide.
    def _n_observations(self) -> int:
        return 5

    def _setup(self, streams: Streams) -> Setup:
        raise NotImplementedError

    def _extra(self, sim: Simulation) -> list[float]:
        return []

    # The Gymnasium API.
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        streams = self._seeds.next(seed)
        # The learner's own draws (exploration) share the episode's policy stream,
        # as in boidlab's training loop: env.unwrapped.np_random.
        self._np_random = streams.policy
        self._sim = Simulation(self._setup(streams))
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        self._pilot.actions = check_actions([action])
        self._sim.step(metrics=False)
        reward = float(self._pilot.rewards[0])
        truncated = self._sim.t >= self.max_steps
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, False, truncated, self._info()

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
        rel = local(state.positions[LEADER] - state.positions[LEARNER], heading) / r
        vel = state.velocities
        dv = local(vel[LEADER] - vel[LEARNER], heading)
        obs = [*rel, *dv, state.speeds[LEARNER], *self._extra(self._sim)]
        return np.asarray(obs, dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        assert self._sim is not None
        sim = self._sim
        snapshot = Snapshot.of(sim.state, sim.setup.world, sim.setup.maze)
        phi = self.feature_set(snapshot, np.array([LEARNER]))[0]
        return {"features": phi, "step": sim.t}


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

    ``Box(-inf, inf, (5,), float32)``, local sensing in the bird's own frame
    (ahead, to its right): the leader's position relative to the bird in units
    of the crash radius (2), the leader's velocity relative to the bird's (2),
    and the bird's speed (1). ``info["features"]`` holds the learner's feature
    vectors (91, F) of every action (``follow-v2`` by default), which is what
    boidlab's linear Q-learner acts on (:func:`boidlab.envs.q_learn_env`).

    ## Rewards

    The follow reward (docs/paper.md): -20 inside the crash radius of 30; otherwise
    +5 for a step closer to the leader and -1 for one that is not.

    ## Starting State

    The leader at a random place and heading; the bird behind it between 30
    and 100 units away, heading within 45 degrees of the leader's.

    ## Episode End

    No terminal state; truncated after ``max_steps`` steps (default 400, the
    training episode length).

    ## Arguments

    ``gymnasium.make("boidlab/FollowLeader-v0", render_mode=None,
    max_steps=None, settings=())``. ``settings``: ``NAME=VALUE`` strings for any
    field of ``FollowConfig``, as ``--set`` on the command line (e.g.
    ``"leader.path=circle"``).

    ## Version History

    * v0: initial version.
    """

    title = "FollowLeader-v0"

    def __init__(
        self,
        render_mode: str | None = None,
        max_steps: int | None = None,
        settings: Sequence[str] = (),
    ) -> None:
        from boidlab.tasks.follow import FollowConfig

        config = apply_overrides(FollowConfig(), settings, "settings")
        super().__init__(config, render_mode, max_steps)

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

    ``Box(-inf, inf, (8,), float32)``: the five values of FollowLeader-v0, then
    the nearest wall point within 60 units in the bird's frame, in units of 60
    (2; zeros when none is in reach), and 1 if a wall is in reach, else 0.
    ``info["features"]``: the ``maze-v1+bias`` features (91, F).

    ## Rewards

    The maze reward of Section 4.2.3: -1000 for touching a wall; -2 / dist
    inside the crash radius of the leader; -dist / 2 for a step away from it;
    +dist / 8 for a step closer or at the same distance.

    ## Starting State

    The leader at the maze's start cell ``S``; the bird 40 units behind it on
    free ground.

    ## Episode End

    Truncated after ``max_steps`` steps (default 1200, the paper's trial).

    ## Arguments

    ``gymnasium.make("boidlab/MazeFollow-v0", maze="train", render_mode=None,
    max_steps=None, settings=())``. ``maze``: ``train``, ``test`` or a maze
    file's path; ``settings``: ``NAME=VALUE`` strings for ``MazeConfig``.

    ## Version History

    * v0: initial version.
    """

    title = "MazeFollow-v0"

    def __init__(
        self,
        maze: str = "train",
        render_mode: str | None = None,
        max_steps: int | None = None,
        settings: Sequence[str] = (),
    ) -> None:
        from boidlab.mazes import resolve_maze
        from boidlab.tasks.maze import MazeConfig

        self.maze = resolve_maze(maze)
        config = apply_overrides(MazeConfig(), settings, "settings")
        super().__init__(config, render_mode, max_steps)

    def _n_observations(self) -> int:
        return 8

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
