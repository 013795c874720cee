"""Leader flight paths, chosen by name: ``circle``, ``random`` and ``line``.

A path is a small stateful controller: :meth:`LeaderPath.start` places the
leader, :meth:`LeaderPath.control` returns its turn and speed change for one
step. A path draws randomness only from the generator it is given, so a seed
fixes the leader's whole flight whatever the other birds do.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_choice, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import signed_turn, vector_headings
from boidlab.core.world import WorldConfig


@dataclass(frozen=True)
class LeaderConfig:
    """How the leader flies."""

    path: str = doc("Leader flight path: circle, random or line.", "random")
    speed: float = doc("Leader's constant speed, world units per step (the authors used 2).", 2.0)
    circle_radius: float = doc("Radius of the circle path, world units.", 150.0)
    max_turn: float = doc(
        "Largest turn of the random and line paths, degrees per step; 3 keeps the "
        "tightest turn (radius speed / max_turn) wider than the crash radius.",
        3.0,
    )
    turn_noise: float = doc("Random path: noise on the turn rate, degrees per step.", 0.25)
    turn_persistence: float = doc(
        "Random path: how much of the turn rate carries over to the next step (0..1); "
        "near 1 gives long smooth arcs.",
        0.9,
    )
    margin: float = doc("Distance from an edge at which the leader turns back, world units.", 100.0)

    def __post_init__(self) -> None:
        check_fields(self, "leader")
        require_choice("leader", "path", self.path, LEADER_PATHS)
        require_positive(
            "leader",
            speed=self.speed,
            circle_radius=self.circle_radius,
            max_turn=self.max_turn,
            margin=self.margin,
        )
        if not 0.0 <= self.turn_persistence < 1.0:
            raise ConfigError(
                f"leader.turn_persistence must be in [0, 1), got {self.turn_persistence!r}"
            )
        if self.turn_noise < 0:
            raise ConfigError(f"leader.turn_noise must be 0 or more, got {self.turn_noise!r}")


class LeaderPath(ABC):
    """A leader's controller; one instance flies one leader through one run."""

    def __init__(self, config: LeaderConfig, world: WorldConfig) -> None:
        self.config = config
        self.world = world

    @abstractmethod
    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """Reset the path; return the leader's start position (2,) and heading (degrees)."""

    @abstractmethod
    def control(
        self, position: np.ndarray, heading: float, speed: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """Turn (degrees) and speed change for the next step."""

    def flies_as(self, other: LeaderPath) -> bool:
        """Whether this path gives the controls ``other`` gives from the same leader
        state, drawing nothing, whatever the other birds do: then the leaders of many
        worlds that stand alike share one control (:func:`fly_as_one`). False unless a
        path knows it."""
        return False

    def catch_up(self, other: LeaderPath) -> None:  # noqa: B027 - optional hook
        """Take ``other``'s progress along the flight they share (after its control)."""

    def _hold_speed(self, speed: float) -> float:
        return self.config.speed - speed


def one_flight(paths: Sequence[LeaderPath]) -> bool:
    """Whether the leaders of ``paths`` (one a world) fly one flight: each path
    :meth:`LeaderPath.flies_as` the first. In a batch of runs of one maze or course the
    leader flies its plan whatever the followers do, so while the leaders' states agree,
    :func:`fly_as_one` gives every world its control."""
    return len(paths) > 1 and all(p.flies_as(paths[0]) for p in paths)


def fly_as_one(
    paths: Sequence[LeaderPath],
    position: NDArray[np.float64],
    heading: float,
    speed: float,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """The control of every path of :func:`one_flight` whose leaders all stand at
    ``position``, ``heading``, ``speed``: the first one's, the others catching up."""
    first = paths[0]
    control = first.control(position, heading, speed, rng)
    for p in paths[1:]:
        p.catch_up(first)
    return control


class CirclePath(LeaderPath):
    """A circle of ``circle_radius`` around the centre of the area, either way round."""

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        self._direction = 1.0 if rng.random() < 0.5 else -1.0
        phase = rng.uniform(0.0, 360.0)
        centre = np.array([self.world.width / 2, self.world.height / 2])
        # The radius vector from the centre at `phase`; the tangent is 90 degrees on.
        radial = np.array([np.sin(np.deg2rad(phase)), -np.cos(np.deg2rad(phase))])
        position = centre + self.config.circle_radius * radial
        heading = (phase + 90.0 * self._direction) % 360.0
        return position, float(heading)

    def control(
        self, position: np.ndarray, heading: float, speed: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        turn = np.rad2deg(self.config.speed / self.config.circle_radius) * self._direction
        return float(turn), self._hold_speed(speed)


class _EdgeAvoidingPath(LeaderPath):
    """A path that turns back towards the centre when it nears an edge."""

    turn_noise_scale = 1.0

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        m = self.config.margin
        w, h = self.world.width, self.world.height
        x = rng.uniform(min(m, w / 2), max(w - m, w / 2))
        y = rng.uniform(min(m, h / 2), max(h - m, h / 2))
        self._turn_rate = 0.0
        return np.array([x, y]), float(rng.uniform(0.0, 360.0))

    def _near_edge(self, position: np.ndarray) -> bool:
        m = self.config.margin
        x, y = float(position[0]), float(position[1])
        return x < m or y < m or x > self.world.width - m or y > self.world.height - m

    def control(
        self, position: np.ndarray, heading: float, speed: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        cfg = self.config
        noise = cfg.turn_noise * self.turn_noise_scale
        self._turn_rate = cfg.turn_persistence * self._turn_rate + noise * rng.standard_normal()
        # np.clip's answer, without its cost on one number
        self._turn_rate = float(min(max(self._turn_rate, -cfg.max_turn), cfg.max_turn))
        if self._near_edge(position):
            centre = np.array([self.world.width / 2, self.world.height / 2])
            to_centre = float(signed_turn(heading, vector_headings(centre - position)))
            if abs(to_centre) > 60.0:  # still heading out: turn back as hard as allowed
                self._turn_rate = float(np.copysign(cfg.max_turn, to_centre))
        return self._turn_rate, self._hold_speed(speed)


class RandomPath(_EdgeAvoidingPath):
    """A smooth random flight: the turn rate wanders (persistent noise) at constant speed."""


class LinePath(_EdgeAvoidingPath):
    """Straight lines across the area, turning back before each edge."""

    turn_noise_scale = 0.0


LEADER_PATHS: dict[str, type[LeaderPath]] = {
    "circle": CirclePath,
    "random": RandomPath,
    "line": LinePath,
}


def make_leader_path(config: LeaderConfig, world: WorldConfig) -> LeaderPath:
    """The path named by ``config.path`` (validated by LeaderConfig)."""
    return LEADER_PATHS[config.path](config, world)
