"""A leader that flies a maze along its planned waypoints at constant speed."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from boidlab.core.geometry import signed_turn, vector_headings
from boidlab.core.leaders import LeaderConfig, LeaderPath
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.planning.ucs import plan, smooth


class WaypointPath(LeaderPath):
    """Flies from waypoint to waypoint, turning at most ``turn_limit`` a step; stops at the end.

    The waypoints come from uniform cost search over the maze (``plan``) and
    string pulling (``smooth``). A waypoint counts as reached within a third
    of a cell; at the goal the leader lands (its speed falls to 0).
    """

    def __init__(
        self,
        config: LeaderConfig,
        world: WorldConfig,
        maze: Maze,
        *,
        turn_limit: float = 12.0,
        clearance: int = 1,
    ) -> None:
        super().__init__(config, world)
        self.maze = maze
        self.turn_limit = turn_limit
        self.waypoints, self.cost, self.clearance = _planned(maze, clearance)
        self._next = 1

    @property
    def length(self) -> float:
        """Length of the smoothed path, world units."""
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        self._next = 1
        first = self.waypoints[min(1, len(self.waypoints) - 1)]
        return self.waypoints[0].copy(), float(vector_headings(first - self.waypoints[0]))

    def control(
        self, position: np.ndarray, heading: float, speed: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        reach = self.maze.cell_size / 3
        while (
            self._next < len(self.waypoints)
            and np.linalg.norm(self.waypoints[self._next] - position) < reach
        ):
            self._next += 1
        if self._next >= len(self.waypoints):
            return 0.0, -speed  # landed at the goal
        target = self.waypoints[self._next]
        turn = float(
            np.clip(
                signed_turn(heading, vector_headings(target - position)),
                -self.turn_limit,
                self.turn_limit,
            )
        )
        return turn, self.config.speed - speed

    def flies_as(self, other: LeaderPath) -> bool:
        """The same plan and limits, at the same waypoint (the flight draws nothing)."""
        return (
            isinstance(other, WaypointPath)
            and other._next == self._next
            and other.turn_limit == self.turn_limit
            and other.config == self.config
            and other.maze.cell_size == self.maze.cell_size
            and (
                other.waypoints is self.waypoints or np.array_equal(other.waypoints, self.waypoints)
            )
        )

    def catch_up(self, other: LeaderPath) -> None:
        assert isinstance(other, WaypointPath)
        self._next = other._next


_PLANS: dict[tuple[object, ...], tuple[NDArray[np.float64], float, int]] = {}


def _planned(maze: Maze, clearance: int) -> tuple[NDArray[np.float64], float, int]:
    """The smoothed plan through ``maze`` (waypoints, read-only), its cost and the
    clearance kept: searched once per maze and clearance in a process, since every run
    of a maze flies the same plan."""
    key = (maze.walls.tobytes(), maze.shape, maze.start, maze.goal, maze.cell_size, clearance)
    if key not in _PLANS:
        cells, cost, kept = plan(maze, clearance)
        waypoints = smooth(maze, cells, kept)
        waypoints.flags.writeable = False
        if len(_PLANS) >= 16:
            _PLANS.clear()
        _PLANS[key] = (waypoints, cost, kept)
    return _PLANS[key]
