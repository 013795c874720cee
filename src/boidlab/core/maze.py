"""Mazes: a grid of wall cells read from a plain-text file, and the wall physics.

File format (one character per cell, one row per line)::

    cell_size: 20        <- optional header line(s) "key: value"
    ##########
    #S.......#
    #..###...#
    #......G.#
    ##########

``#`` a wall, ``.`` free, ``S`` the start, ``G`` the goal. Cell (row r,
column c) covers x in [c s, (c + 1) s) and y in [r s, (r + 1) s) in world
units (y grows downwards, as the rows do). Everything outside the grid is
wall.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from boidlab.core.errors import BoidlabError
from boidlab.core.world import FlockState

WALL, FREE, START, GOAL = "#", ".", "S", "G"
DEFAULT_CELL_SIZE = 20.0
HEADER_KEYS = ("cell_size",)
CELL_SIZE_RANGE = (0.01, 1e6)
"""The smallest and largest cell_size a maze file may give, world units."""
MAX_CELLS = 1_000_000
"""Most cells a maze may have (1000 x 1000): the leader's planning stays within seconds."""


@dataclass(frozen=True)
class Maze:
    """walls: (rows, cols) bool; start, goal: (row, col); cell_size: world units."""

    walls: NDArray[np.bool_]
    start: tuple[int, int]
    goal: tuple[int, int]
    cell_size: float = DEFAULT_CELL_SIZE
    name: str = "maze"
    source: str = "<maze>"
    header_lines: int = 0

    def where(self, cell: tuple[int, int]) -> str:
        """'maze file F, line L, column C' for a cell, for messages."""
        r, c = cell
        return f"maze file {self.source!r}, line {self.header_lines + r + 1}, column {c + 1}"

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (int(self.walls.shape[0]), int(self.walls.shape[1]))

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) in world units."""
        rows, cols = self.shape
        return cols * self.cell_size, rows * self.cell_size

    def centre(self, cell: tuple[int, int]) -> NDArray[np.float64]:
        """World position (2,) of the centre of a cell (row, col)."""
        r, c = cell
        return np.array([(c + 0.5) * self.cell_size, (r + 0.5) * self.cell_size])

    def cells_of(self, points: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Row and column indices of points (..., 2); may fall outside the grid."""
        idx = np.floor(np.asarray(points) / self.cell_size).astype(np.intp)
        return idx[..., 1], idx[..., 0]

    def is_wall(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(...) True where a point lies in a wall cell or outside the grid."""
        rows, cols = self.cells_of(points)
        h, w = self.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        out = np.ones(rows.shape, dtype=bool)
        out[inside] = self.walls[rows[inside], cols[inside]]
        return out

    def wall_distance(self, points: NDArray[np.float64], reach: float) -> NDArray[np.float64]:
        """Distance (...) from each point to the nearest wall cell within ``reach``, else inf.

        A point inside a wall is at distance 0. Only the cells within
        ``reach`` of the point's own cell are looked at: local sensing.
        """
        return self.nearest_wall(points, reach)[0]

    def nearest_wall(
        self, points: NDArray[np.float64], reach: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Distance (...) to the nearest wall point within ``reach`` and that point (..., 2).

        Where no wall is within reach the distance is inf and the point is the
        query point itself. Compiled (:mod:`boidlab.core.walls`) unless numba is
        unusable or the fast path is off; :meth:`nearest_wall_reference` is NumPy.
        """
        from boidlab.core import backend, walls

        if backend.fast_path() and walls.usable():
            return walls.nearest_wall(self.walls, self.cell_size, points, reach)
        return self.nearest_wall_reference(points, reach)

    def _cells_around(
        self, p: NDArray[np.float64], reach: float
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """The rows, columns (..., K, K) of the cells within ``reach`` cells' worth of each
        point's own cell, and whether each is wall (cells outside the grid are)."""
        k = int(np.ceil(reach / self.cell_size))
        offsets = np.arange(-k, k + 1)
        rows, cols = self.cells_of(p)
        rr = rows[..., None, None] + offsets[:, None]  # (..., K, 1)
        cc = cols[..., None, None] + offsets[None, :]  # (..., 1, K)
        rr, cc = np.broadcast_arrays(rr, cc)
        h, w = self.shape
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        wall = np.ones(rr.shape, dtype=bool)
        wall[inside] = self.walls[rr[inside], cc[inside]]
        return rr, cc, wall

    def wall_centroid(
        self, points: NDArray[np.float64], reach: float
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The centroid (..., 2) of the wall cells whose centres lie within ``reach`` of
        each point (cells outside the grid count as wall), and whether any does (...);
        where none does the centroid is the point itself. Local sensing: where the mass
        of the walls nearby lies, not the map."""
        p = np.asarray(points, dtype=np.float64)
        s = self.cell_size
        rr, cc, wall = self._cells_around(p, reach)
        cx, cy = (cc + 0.5) * s, (rr + 0.5) * s
        wall &= np.hypot(cx - p[..., 0, None, None], cy - p[..., 1, None, None]) <= reach
        count = wall.sum(axis=(-2, -1))
        seen = count > 0
        mean = np.stack([np.where(wall, c, 0.0).sum(axis=(-2, -1)) for c in (cx, cy)], axis=-1)
        centroid = np.where(seen[..., None], mean / np.maximum(count, 1)[..., None], p)
        return centroid, seen

    def nearest_wall_reference(
        self, points: NDArray[np.float64], reach: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`nearest_wall` in NumPy: every cell within reach of every point at once."""
        p = np.asarray(points, dtype=np.float64)
        s = self.cell_size
        rr, cc, wall = self._cells_around(p, reach)
        px = p[..., 0][..., None, None]
        py = p[..., 1][..., None, None]
        nx = np.clip(px, cc * s, (cc + 1) * s)  # nearest point of each cell's square
        ny = np.clip(py, rr * s, (rr + 1) * s)
        d = np.where(wall, np.hypot(nx - px, ny - py), np.inf)
        flat = d.reshape(*d.shape[:-2], -1)
        best = np.argmin(flat, axis=-1)
        dist = np.take_along_axis(flat, best[..., None], axis=-1)[..., 0]
        near_x = np.take_along_axis(nx.reshape(flat.shape), best[..., None], axis=-1)[..., 0]
        near_y = np.take_along_axis(ny.reshape(flat.shape), best[..., None], axis=-1)[..., 0]
        dist = np.where(dist <= reach, dist, np.inf)
        near = np.stack([near_x, near_y], axis=-1)
        near = np.where(np.isfinite(dist)[..., None], near, p)
        return dist, near


def collide(
    before: FlockState,
    after: FlockState,
    maze: Maze,
    samples: int = 8,
    exempt: tuple[int, ...] = (),
) -> FlockState:
    """Stop every bird whose move from ``before`` to ``after`` runs into a wall.

    Each move is checked as a segment, sampled at ``samples`` points (finer
    than a cell for any speed up to a cell per step): a bird that would enter
    a wall stays at the last free sample, its speed drops to 0 and it is
    marked ``touched``. Birds already inside a wall (never, unless placed
    there) are left where they are. Birds in ``exempt`` fly over the walls.
    """
    start = before.positions
    move = after.positions - start
    t = np.arange(1, samples + 1) / samples  # (S,)
    points = start[:, None, :] + t[None, :, None] * move[:, None, :]  # (N, S, 2)
    blocked = maze.is_wall(points)  # (N, S)
    blocked[list(exempt)] = False
    touched = blocked.any(axis=1)
    first = np.where(touched, np.argmax(blocked, axis=1), samples)
    keep = (first / samples)[:, None]  # fraction of the move that stays free
    positions = start + keep * move
    speeds = np.where(touched, 0.0, after.speeds)
    return replace(after, positions=positions, speeds=speeds, touched=touched)


def load_maze(path: str | os.PathLike[str]) -> Maze:
    """Read and validate a maze file; every problem is a BoidlabError naming file, line, column."""
    p = Path(path)
    name = str(p)
    if not p.is_file():
        raise BoidlabError(f"maze file {name!r} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BoidlabError(f"cannot read maze file {name!r}: {exc}") from None
    return parse_maze(text, name)


def parse_maze(text: str, name: str = "<maze>") -> Maze:
    """A Maze from the text of a maze file (see the module docstring)."""
    lines = text.splitlines()
    cell_size = DEFAULT_CELL_SIZE
    first = 0
    while first < len(lines) and ":" in lines[first]:
        key, _, value = lines[first].partition(":")
        key = key.strip()
        where = f"maze file {name!r}, line {first + 1}"
        if key not in HEADER_KEYS:
            raise BoidlabError(
                f"{where}: unknown setting {key!r}; expected one of {', '.join(HEADER_KEYS)}"
            )
        try:
            cell_size = float(value)
        except ValueError:
            cell_size = float("nan")
        lo, hi = CELL_SIZE_RANGE
        if not (np.isfinite(cell_size) and lo <= cell_size <= hi):
            raise BoidlabError(
                f"{where}: cell_size must be a number from {lo:g} to {hi:g}, got {value.strip()!r}"
            )
        first += 1
    rows = lines[first:]
    while rows and not rows[-1].strip():
        rows.pop()
    if not rows:
        raise BoidlabError(f"maze file {name!r} has no grid rows (it is empty)")
    width = len(rows[0])
    if len(rows) * width > MAX_CELLS:
        raise BoidlabError(
            f"maze file {name!r} has {len(rows):,} rows of {width:,} cells; a maze may have "
            f"at most {MAX_CELLS:,} cells"
        )
    starts: list[tuple[int, int]] = []
    goals: list[tuple[int, int]] = []
    for r, row in enumerate(rows):
        line_no = first + r + 1
        if len(row) != width:
            raise BoidlabError(
                f"maze file {name!r}, line {line_no}: row has {len(row)} cells, "
                f"the first row has {width}"
            )
        for c, ch in enumerate(row):
            if ch not in (WALL, FREE, START, GOAL):
                raise BoidlabError(
                    f"maze file {name!r}, line {line_no}, column {c + 1}: unknown character "
                    f"{ch!r}; expected # (wall), . (free), S (start) or G (goal)"
                )
            if ch == START:
                starts.append((r, c))
            elif ch == GOAL:
                goals.append((r, c))
    for label, found in (("start (S)", starts), ("goal (G)", goals)):
        if not found:
            raise BoidlabError(f"maze file {name!r} has no {label}")
        if len(found) > 1:
            (r1, c1), (r2, c2) = found[0], found[1]
            raise BoidlabError(
                f"maze file {name!r}, line {first + r2 + 1}, column {c2 + 1}: a second "
                f"{label}; the first is at line {first + r1 + 1}, column {c1 + 1}"
            )
    walls = np.array([[ch == WALL for ch in row] for row in rows], dtype=bool)
    for label, (r, c) in (("start", starts[0]), ("goal", goals[0])):
        around = np.pad(walls, 1, constant_values=True)[r : r + 3, c : c + 3]
        if around.sum() == 8:
            raise BoidlabError(
                f"maze file {name!r}, line {first + r + 1}, column {c + 1}: the {label} is "
                "inside a wall (every cell around it is a wall)"
            )
    stem = Path(name).stem if name != "<maze>" else "maze"
    return Maze(walls, starts[0], goals[0], cell_size, stem, name, first)
