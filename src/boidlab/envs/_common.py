"""What the Gymnasium and PettingZoo environments share: external control of
some birds of a :class:`~boidlab.sim.episode.Simulation`, local sensing in bounded
boxes, seeding (training or evaluation episodes), an episode's metrics and rendering."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import N_ACTIONS, decode
from boidlab.core.batch import FlockBatch
from boidlab.core.errors import BoidlabError
from boidlab.core.geometry import heading_vectors
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.features.base import Snapshot
from boidlab.policies.base import BatchTeam, Controls, Policy
from boidlab.sim.episode import Episode
from boidlab.sim.loop import Simulation
from boidlab.sim.seeding import Purpose, Streams, episode_stream
from boidlab.tasks.spec import TaskSpec

RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 30
FRAME_SIZE = (640, 480)

SENSE_RANGE = 20.0
"""How far, in crash radii, a relative position is reported: a bird farther away is
reported at this distance in its true direction (observations stay in their box)."""

PURPOSES = {"train": Purpose.TRAIN, "eval": Purpose.EVAL}
RESET_OPTIONS = ("purpose",)


def check_purpose(purpose: str) -> Purpose:
    """``'train'`` or ``'eval'`` as a :class:`Purpose`, or one clear error."""
    if purpose not in PURPOSES:
        raise BoidlabError(f"purpose must be 'train' or 'eval', got {purpose!r}")
    return PURPOSES[purpose]


def check_reset_options(
    options: Mapping[str, Any] | None, ignored: tuple[str, ...] = ()
) -> Purpose | None:
    """The purpose a ``reset(options=...)`` asks for (None: as before); an option it does
    not know is one clear error naming the ones it does. ``ignored``: names let through
    (PettingZoo's API tests probe ``reset`` with ``options={"options": 1}``)."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise BoidlabError(f"reset options must be a dict, got {options!r}")
    unknown = [k for k in options if k not in RESET_OPTIONS and k not in ignored]
    if unknown:
        raise BoidlabError(
            f"reset has no option {unknown[0]!r} (its options: {', '.join(RESET_OPTIONS)})"
        )
    return check_purpose(options["purpose"]) if "purpose" in options else None


def check_length(name: str, value: Any) -> int | None:
    """An episode length argument: None or a whole number above 0."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
        raise BoidlabError(f"{name} must be a whole number above 0, got {value!r}")
    return int(value)


def capped(vectors: NDArray[np.float64], reach: float = SENSE_RANGE) -> NDArray[np.float64]:
    """Vectors (..., 2) no longer than ``reach``, each in its own direction."""
    norm = np.sqrt((vectors * vectors).sum(-1, keepdims=True))
    scale = np.where(norm > reach, reach / np.maximum(norm, 1e-300), 1.0)
    return vectors * scale


def box(low: Sequence[float], high: Sequence[float]) -> Any:
    """A float32 Box with these bounds."""
    from gymnasium import spaces

    return spaces.Box(
        np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32), dtype=np.float32
    )


def relative_bounds(speed: float) -> tuple[list[float], list[float]]:
    """Bounds of [relative position (2, crash radii), relative velocity (2)]."""
    return [-SENSE_RANGE] * 2 + [-2 * speed] * 2, [SENSE_RANGE] * 2 + [2 * speed] * 2


def in_box(values: NDArray[np.floating], space: Any) -> NDArray[np.float32]:
    """``values`` as float32 inside ``space``'s bounds (rounding to float32 can step a
    value just past a bound; nothing else does)."""
    return np.clip(values.astype(np.float32), space.low, space.high)


class Episodes:
    """What episode an environment flies, for how long, and its metrics as it goes.

    ``purpose``: 'train' or 'eval' (boidlab's streams; ``reset(options=...)`` may switch
    it); ``length``: the episode's steps if given, else the training episode's
    (``config.steps``) or, in evaluation, ``boidlab eval``'s (``spec.eval_steps``);
    ``ignored``: reset options let through. Each step's metrics (``task.step_metrics``)
    are kept, and the last step of an episode returns its summary as ``boidlab eval``
    prints it (``spec.summarize``).
    """

    def __init__(
        self,
        spec: TaskSpec,
        config: Any,
        options: Mapping[str, Any],
        purpose: str,
        length: int | None,
        ignored: tuple[str, ...] = (),
    ) -> None:
        self.spec, self.config, self.options = spec, config, dict(options)
        self.seeds = EpisodeSeeds(check_purpose(purpose))
        self.length = length
        self.ignored = ignored
        self.values: dict[str, list[float]] = {}
        self.rewards: list[float] = []

    @property
    def purpose(self) -> str:
        """'train' or 'eval'."""
        return "eval" if self.seeds.purpose == Purpose.EVAL else "train"

    @property
    def steps(self) -> int:
        """The length of an episode now."""
        if self.length is not None:
            return self.length
        if self.seeds.purpose == Purpose.TRAIN:
            return int(self.config.steps)
        return int(self.spec.eval_steps)

    def start(self, seed: int | None, options: Mapping[str, Any] | None) -> Streams:
        """The streams of the episode ``reset(seed, options)`` starts."""
        purpose = check_reset_options(options, self.ignored)
        if purpose is not None:
            self.seeds.purpose = purpose
        self.values, self.rewards = {}, []
        return self.seeds.next(seed)

    def add(
        self, sim: Simulation, metrics: Mapping[str, float], reward: float
    ) -> dict[str, float] | None:
        """Keep a step's metrics and reward; at the episode's last step, its summary."""
        for name, value in metrics.items():
            self.values.setdefault(name, []).append(value)
        self.rewards.append(reward)
        if sim.t < self.steps:
            return None
        rewards = np.array(self.rewards)
        episode = Episode(
            float(np.sum(rewards)),
            {k: np.array(v) for k, v in self.values.items()},
            sim.state,
            rewards=rewards,
            team_rewards=rewards[:, None],
        )
        return self.spec.summarize(self.config, episode, self.options)


def top_speed(config: Any) -> float:
    """The fastest any bird of ``config``'s world flies: the world's cap or the leader's."""
    return max(float(config.world.max_speed), float(config.leader.speed))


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

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """The callers' birds of every world: their actions decoded, no snapshot made."""
        return ExternalTeam(birds, list(policies))  # type: ignore[arg-type]


@dataclass
class ExternalTeam:
    """:class:`ExternalPolicy`'s batched form: each world's actions, as given."""

    birds: NDArray[np.intp]
    policies: list[ExternalPolicy]
    learning: bool = True  # its callers take every reward

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        b, m = batch.shape[0], self.birds.shape[0]
        turns, speed_changes = np.empty((b, m)), np.empty((b, m))
        for w, p in enumerate(self.policies):
            turns[w], speed_changes[w] = decode(p.actions)
        return turns, speed_changes

    def observe(self, rewards: NDArray[np.float64]) -> None:
        for p, r in zip(self.policies, rewards, strict=True):
            p.observe(r)

    def finish(self, batch: FlockBatch, predicted: NDArray[np.float64], world: WorldConfig) -> None:
        """Nothing to close: the caller learns."""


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
    loop numbers them (``episode_streams(s, TRAIN, n)``). With ``Purpose.EVAL`` episode
    0 of root ``s`` is ``boidlab eval --seed s``'s run."""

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
    return Frame(headings).local(vectors)


class Frame:
    """The frames of birds with these headings (M,) (or one), made once for many vectors."""

    def __init__(self, headings: NDArray[np.float64] | float) -> None:
        self.ahead = heading_vectors(headings)
        self.right = heading_vectors(np.asarray(headings) + 90.0)

    def local(self, vectors: NDArray[np.float64], axis: int | None = None) -> NDArray[np.float64]:
        """World vectors (M, 2) (or (M, K, 2) with ``axis=1``: K of each bird's) in each
        bird's frame: (ahead, to its right)."""
        ahead, right = self.ahead, self.right
        if axis is not None:
            ahead, right = np.expand_dims(ahead, axis), np.expand_dims(right, axis)
        out = np.empty(np.broadcast_shapes(vectors.shape, ahead.shape))
        out[..., 0] = vectors[..., 0] * ahead[..., 0] + vectors[..., 1] * ahead[..., 1]
        out[..., 1] = vectors[..., 0] * right[..., 0] + vectors[..., 1] * right[..., 1]
        return out


def check_render_mode(render_mode: str | None) -> str | None:
    """A render mode the environments draw, with pygame-ce there to draw it."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise BoidlabError(
            f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}"
        )
    if render_mode is not None and importlib.util.find_spec("pygame") is None:
        raise BoidlabError(
            f"render_mode {render_mode!r} needs pygame-ce: pip install 'boidlab[viewer]'"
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
