"""A leader that flies a maze along its planned waypoints at constant speed."""

from __future__ import annotations

from collections.abc import Sequence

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


def one_flight(paths: Sequence[object]) -> bool:
    """Whether the leaders of ``paths`` (one a world) fly one flight from the same state:
    every path a :class:`WaypointPath` on the same plan and limits, at the same waypoint.
    In a batch of runs through one maze the leader flies its plan whatever the followers
    do, so while the leaders' states agree, :func:`fly_as_one` gives every world its
    control."""
    first = paths[0]
    return isinstance(first, WaypointPath) and all(
        isinstance(p, WaypointPath)
        and p._next == first._next
        and p.turn_limit == first.turn_limit
        and p.config == first.config
        and p.maze.cell_size == first.maze.cell_size
        and (p.waypoints is first.waypoints or np.array_equal(p.waypoints, first.waypoints))
        for p in paths[1:]
    )


def fly_as_one(
    paths: Sequence[WaypointPath],
    position: NDArray[np.float64],
    heading: float,
    speed: float,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """The control of every path of :func:`one_flight` whose leaders all stand at
    ``position``, ``heading``, ``speed``: the first one's, the others advancing along
    the plan with it."""
    first = paths[0]
    control = first.control(position, heading, speed, rng)
    for p in paths[1:]:
        p._next = first._next
    return control
