"""Uniform cost search over the free cells of a maze (8-connected, no corner cutting)."""

from __future__ import annotations

import heapq
import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from boidlab.core.errors import BoidlabError
from boidlab.core.maze import Maze

Cell = tuple[int, int]
STEPS: tuple[tuple[int, int, float], ...] = tuple(
    (dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)
)


def blocked_cells(walls: NDArray[np.bool_], clearance: int) -> NDArray[np.bool_]:
    """Walls grown by ``clearance`` cells in every direction (8-neighbourhood)."""
    if clearance <= 0:
        return walls.copy()
    grown = binary_dilation(walls, structure=np.ones((3, 3), bool), iterations=clearance)
    return grown | walls


def uniform_cost_search(
    blocked: NDArray[np.bool_], start: Cell, goal: Cell
) -> tuple[list[Cell], float] | None:
    """Cheapest path from ``start`` to ``goal`` through cells not ``blocked``.

    Moves go to the 8 neighbours, costing 1 straight and sqrt(2) diagonally; a
    diagonal move needs both cells beside it free, so paths never cut a wall's
    corner. Returns (cells from start to goal, cost), or None if unreachable.
    """
    rows, cols = blocked.shape
    best = {start: 0.0}
    parent: dict[Cell, Cell] = {}
    frontier: list[tuple[float, Cell]] = [(0.0, start)]
    done: set[Cell] = set()
    while frontier:
        cost, cell = heapq.heappop(frontier)
        if cell in done:
            continue
        if cell == goal:
            path = [cell]
            while path[-1] != start:
                path.append(parent[path[-1]])
            return path[::-1], cost
        done.add(cell)
        r, c = cell
        for dr, dc, step in STEPS:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
                continue
            if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                continue  # no corner cutting
            new = cost + step
            if new < best.get((nr, nc), math.inf):
                best[(nr, nc)] = new
                parent[(nr, nc)] = cell
                heapq.heappush(frontier, (new, (nr, nc)))
    return None


def plan(maze: Maze, clearance: int = 1) -> tuple[list[Cell], float, int]:
    """The leader's plan: cells, cost in cells, and the clearance it kept.

    Tries to keep ``clearance`` cells from every wall, then less where the
    maze is too narrow; an unreachable goal is a BoidlabError.
    """
    for keep in range(clearance, -1, -1):
        blocked = blocked_cells(maze.walls, keep)
        blocked[maze.start] = blocked[maze.goal] = False
        found = uniform_cost_search(blocked, maze.start, maze.goal)
        if found is not None:
            return found[0], found[1], keep
    raise BoidlabError(f"{maze.where(maze.goal)}: the goal cannot be reached from the start")


def smooth(maze: Maze, cells: list[Cell], clearance: int) -> NDArray[np.float64]:
    """Waypoints (K, 2), world units: the path's cell centres with every corner the
    line of sight allows cut away (string pulling against the grown walls)."""
    blocked = blocked_cells(maze.walls, clearance)
    blocked[maze.start] = blocked[maze.goal] = False
    centres = np.array([maze.centre(c) for c in cells])
    step = maze.cell_size / 4

    def clear(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        rows, cols = maze.cells_of(pts)
        return not blocked[rows, cols].any()

    out = [centres[0]]
    i = 0
    while i < len(centres) - 1:
        j = len(centres) - 1
        while j > i + 1 and not clear(centres[i], centres[j]):
            j -= 1
        out.append(centres[j])
        i = j
    return np.array(out)
