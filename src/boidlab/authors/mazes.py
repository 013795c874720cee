"""The authors' two mazes: walls as pixel maps, their wall test and their leader's plan.

Their mazes are maps of whole pixels (x east in [0, 1000), y south in [0, 600)),
walls drawn as rectangles whose thickness is a buffer: the walls a bird is
charged for are 24 pixels thick (buffer 12), the walls the leader plans round 60
(buffer 30). A bird is a 20 x 20 box whose top-left corner is its position: it
touches a wall when one of the box's four corners lies in a wall or off the map.
The leader plans a uniform cost search over pixels (8 neighbours, 1 straight, 1.5
diagonal) and flies 3 pixels of its plan a step. The rectangles are data in
``boidlab/reference/authors.json``.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import NDArray

from boidlab.authors.reference import reference_data
from boidlab.core.errors import BoidlabError

MAZE_NAMES = ("train", "test")


def draw_walls(walls: list[list[int]], buffer: int, width: int, height: int) -> NDArray[np.bool_]:
    """A (width, height) map, True on wall pixels, of rectangles in the reference's form."""
    grid = np.zeros((width, height), dtype=bool)
    for x0, a, x1, c, y0, d, y1, e in walls:
        xs = slice(max(x0 - a * buffer, 0), max(x1 + c * buffer, 0))
        ys = slice(max(y0 - d * buffer, 0), max(y1 + e * buffer, 0))
        grid[xs, ys] = True
    return grid


def box_corners(points: NDArray[np.float64], box: float) -> NDArray[np.float64]:
    """(..., 4, 2): the corners of the box of side ``box`` whose top-left corner is each
    point (..., 2): a bird as the authors drew it."""
    offsets = np.array([[0.0, 0.0], [box, 0.0], [0.0, box], [box, box]])
    return np.asarray(points, dtype=np.float64)[..., None, :] + offsets


def box_clear(walls: NDArray[np.bool_], points: NDArray[np.float64], box: int) -> NDArray[np.bool_]:
    """The authors' wall test for points (..., 2): the four corners of the box at each
    point (truncated to whole pixels, as their int() does) lie on the map and off its
    walls ``walls`` (width, height)."""
    w, h = walls.shape
    corners = np.trunc(box_corners(np.trunc(points), box)).astype(np.int64)
    cx, cy = corners[..., 0], corners[..., 1]
    inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
    wall = np.ones(cx.shape, dtype=bool)
    wall[inside] = walls[cx[inside], cy[inside]]
    return ~wall.any(axis=-1)  # type: ignore[no-any-return]


def clear_boxes(walls: NDArray[np.bool_], box: int) -> NDArray[np.bool_]:
    """(width, height): where :func:`box_clear` holds for every whole-pixel position."""
    w, h = walls.shape
    free = ~walls
    out = np.zeros((w, h), dtype=bool)
    out[: w - box, : h - box] = (
        free[: w - box, : h - box]
        & free[box:, : h - box]
        & free[: w - box, box:]
        & free[box:, box:]
    )
    return out


def plan(
    walls: NDArray[np.bool_], start: tuple[int, int], goal: tuple[int, int], box: int
) -> list[tuple[int, int]]:
    """The leader's plan: the pixels from ``start`` (left out) to ``goal``.

    Uniform cost search as the authors ran it: from pixel (x, y) the successors are,
    for d = -1 then +1, (x + d, y) and (x, y + d) at cost 1 and (x + d, y + d) and
    (x + d, y - d) at cost 1.5, each kept where the bird's box is clear of
    ``walls``; the frontier pops the lowest cost first, then the lowest (x, y), and a
    pixel keeps the first parent that reached it at its lowest cost.
    """
    w, h = walls.shape
    ok = clear_boxes(walls, box).ravel().tolist()  # pixel x * h + y
    moves = []
    for d in (-1, 1):
        moves += [(d, 0, 1.0), (0, d, 1.0), (d, d, 1.5), (d, -d, 1.5)]
    start_key = start[0] * h + start[1]
    goal_key = goal[0] * h + goal[1]
    best = {start_key: 0.0}
    parent: dict[int, int] = {}
    done: set[int] = set()
    frontier: list[tuple[float, int, int]] = [(0.0, start[0], start[1])]
    while frontier:
        cost, x, y = heapq.heappop(frontier)
        key = x * h + y
        if key in done:
            continue
        done.add(key)
        if key == goal_key:
            path = []
            while key != start_key:
                path.append((key // h, key % h))
                key = parent[key]
            return path[::-1]
        for dx, dy, step in moves:
            nx, ny = x + dx, y + dy
            if not (0 <= nx < w and 0 <= ny < h):
                continue
            nkey = nx * h + ny
            if not ok[nkey] or nkey in done:
                continue
            new = cost + step
            old = best.get(nkey)
            if old is None or new < old:
                best[nkey] = new
                parent[nkey] = key
                heapq.heappush(frontier, (new, nx, ny))
    raise BoidlabError(f"the authors' leader finds no way from {start} to {goal}")


@dataclass(frozen=True)
class PixelMaze:
    """One of the authors' mazes: the walls a bird is charged for (width, height), the
    map its wall feature reads, the leader's plan and the box size."""

    name: str
    walls: NDArray[np.bool_]
    sensing: NDArray[np.bool_]
    path: NDArray[np.float64]
    start: tuple[int, int]
    box: int

    def box_clear(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(...) whether birds at points (..., 2) are clear of the walls (:func:`box_clear`)."""
        return box_clear(self.walls, points, self.box)


@cache
def authors_maze(name: str) -> PixelMaze:
    """The authors' ``train`` or ``test`` maze, its plan searched once per process."""
    if name not in MAZE_NAMES:
        raise BoidlabError(f"the authors' mazes are {', '.join(MAZE_NAMES)}; got {name!r}")
    data = reference_data()["mazes"]
    w, h = 1000, 600
    walls = draw_walls(data[name], data["reward_buffer"], w, h)
    plan_walls = draw_walls(data[name], data["plan_buffer"], w, h)
    sensing = np.zeros((w, h), dtype=bool)
    for x0, x1, y0, y1 in data["sensing"]:
        sensing[x0:x1, y0:y1] = True
    start = (int(data["start"][0]), int(data["start"][1]))
    goal = (int(data["goal"][0]), int(data["goal"][1]))
    box = int(data["box"])
    path = np.array(plan(plan_walls, start, goal, box), dtype=np.float64)
    return PixelMaze(name, walls, sensing, path, start, box)
