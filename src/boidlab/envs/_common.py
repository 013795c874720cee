"""What the Gymnasium and PettingZoo environments share: external control of
some birds of a :class:`~boidlab.sim.episode.Simulation`, local sensing,
seeding and rendering."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import N_ACTIONS, decode
from boidlab.core.errors import BoidlabError
from boidlab.core.geometry import heading_vectors
from boidlab.features.base import Snapshot
from boidlab.policies.base import Controls, Policy
from boidlab.sim.loop import Simulation
from boidlab.sim.seeding import Purpose, Streams, episode_stream

RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 30
FRAME_SIZE = (640, 480)


class ExternalPolicy(Policy):
    """The birds an environment's caller flies: the actions come from ``step``."""

    name = "q"

    def __init__(self) -> None:
        self.actions = np.zeros(0, dtype=np.intp)
        self.rewards = np.zeros(0)

    def act(self, snapshot: Snapshot, birds: np.ndarray, rng: np.random.Generator) -> Controls:
        turns, speed_changes = decode(self.actions)
        return Controls(turns, speed_changes, self.actions)

    def observe(self, rewards: NDArray[np.float64]) -> None:
        self.rewards = np.asarray(rewards, dtype=np.float64)


def check_actions(actions: Sequence[Any]) -> NDArray[np.intp]:
    """Actions as indices into the 91, or one clear error."""
    out = np.empty(len(actions), dtype=np.intp)
    for k, a in enumerate(actions):
        try:
            value = int(a)
        except (TypeError, ValueError):
            value = -1
        if value != a or not 0 <= value < N_ACTIONS:
            raise BoidlabError(f"an action must be a whole number in [0, {N_ACTIONS}), got {a!r}")
        out[k] = value
    return out


class EpisodeSeeds:
    """Streams per episode: ``reset(seed=s)`` starts episode 0 of root ``s``, and
    each ``reset()`` after it the next episode, exactly as boidlab's own training
    loop numbers them (``episode_streams(s, TRAIN, n)``)."""

    def __init__(self, purpose: Purpose = Purpose.TRAIN) -> None:
        self.purpose = purpose
        self.root: int | None = None
        self.episode = -1

    def next(self, seed: int | None) -> Streams:
        if seed is not None:
            self.root, self.episode = int(seed), 0
        else:
            if self.root is None:
                self.root = int(np.random.SeedSequence().entropy % (2**63))
            self.episode += 1
        return episode_stream(self.root, self.purpose, self.episode)


def local(vectors: NDArray[np.float64], headings: NDArray[np.float64]) -> NDArray[np.float64]:
    """World vectors (..., 2) in each bird's frame: (ahead, to its right)."""
    fwd = heading_vectors(headings)
    right = heading_vectors(np.asarray(headings) + 90.0)
    return np.stack([(vectors * fwd).sum(-1), (vectors * right).sum(-1)], axis=-1)


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise BoidlabError(
            f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}"
        )
    return render_mode


class Renderer:
    """Draws a simulation with the viewer's scene painter: an RGB array or a window."""

    def __init__(self, mode: str, fps: int = RENDER_FPS) -> None:
        try:
            import pygame
        except ImportError:
            raise BoidlabError("rendering needs pygame-ce: pip install 'boidlab[viewer]'") from None
        self.pygame = pygame
        self.mode = mode
        self.fps = fps
        pygame.display.init()
        pygame.font.init()
        if mode == "human":
            self.surface = pygame.display.set_mode(FRAME_SIZE)
            pygame.display.set_caption("boidlab")
            self.clock = pygame.time.Clock()
        else:
            self.surface = pygame.Surface(FRAME_SIZE)

    def draw(self, sim: Simulation, title: str) -> NDArray[np.uint8] | None:
        from boidlab.viz.render import Camera, draw_scene, flock_bounds

        maze = sim.setup.maze
        if maze is not None:
            width, height = maze.size
            bounds = (0.0, 0.0, float(width), float(height))
        else:
            bounds = flock_bounds(sim.state.positions)
        camera = Camera(bounds, (0, 0, *FRAME_SIZE))
        draw_scene(
            self.surface,
            camera,
            sim.state,
            maze=maze,
            plan=getattr(sim.setup.leader_path, "waypoints", None),
            crash_radius=sim.setup.world.crash_radius,
            title=f"{title}   step {sim.t}",
        )
        if self.mode == "human":
            self.pygame.event.pump()
            self.pygame.display.flip()
            self.clock.tick(self.fps)
            return None
        frame = self.pygame.surfarray.array3d(self.surface)
        return np.ascontiguousarray(frame.transpose(1, 0, 2))

    def close(self) -> None:
        if self.mode == "human":
            self.pygame.display.quit()
