"""Drawing the world with pygame: an adapter that reads the state and never changes it.

``draw_scene`` paints one simulation into a rectangle of a surface: walls,
plan, fading trails, birds as oriented triangles (a shape and colour per
role), the rings of a selected bird, a legend and a metrics panel.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from boidlab.core.geometry import heading_vectors
from boidlab.core.world import Role

BACKGROUND = (246, 246, 241)
WALL = (64, 66, 78)
PLAN = (60, 160, 90)
TEXT = (30, 30, 36)
PANEL = (255, 255, 255)
ROLE_COLOURS: dict[int, tuple[int, int, int]] = {
    Role.LEADER: (214, 39, 40),
    Role.LEARNER: (31, 119, 180),
    Role.FOLLOWER: (255, 127, 14),
    Role.RULES: (44, 160, 44),
    Role.RANDOM: (127, 127, 127),
}
ROLE_NAMES = {
    Role.LEADER: "leader",
    Role.LEARNER: "learned",
    Role.FOLLOWER: "trained follower",
    Role.RULES: "rules",
    Role.RANDOM: "random",
}
ROLE_SIZES = {Role.LEADER: 11.0}
BIRD_SIZE = 7.0
TRAIL_SHADES = 4


@dataclass
class Camera:
    """Maps world units to pixels of a rectangle (x0, y0, w, h), keeping the aspect."""

    bounds: tuple[float, float, float, float]  # world xmin, ymin, xmax, ymax
    rect: tuple[int, int, int, int]

    @property
    def scale(self) -> float:
        """Pixels per world unit."""
        xmin, ymin, xmax, ymax = self.bounds
        return min(self.rect[2] / (xmax - xmin), self.rect[3] / (ymax - ymin))

    def to_screen(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel coordinates (..., 2) of world points (..., 2)."""
        xmin, ymin, xmax, ymax = self.bounds
        s = self.scale
        ox = self.rect[0] + (self.rect[2] - s * (xmax - xmin)) / 2
        oy = self.rect[1] + (self.rect[3] - s * (ymax - ymin)) / 2
        p = np.asarray(points, dtype=np.float64)
        return np.stack([ox + s * (p[..., 0] - xmin), oy + s * (p[..., 1] - ymin)], axis=-1)


@dataclass
class Trails:
    """The last ``length`` positions of every bird, for fading trails."""

    length: int = 60
    history: deque[NDArray[np.float64]] = field(default_factory=deque)

    def push(self, positions: NDArray[np.float64]) -> None:
        """Remember the birds' positions (N, 2) after a step."""
        self.history.append(positions.copy())
        while len(self.history) > self.length:
            self.history.popleft()

    def clear(self) -> None:
        """Forget every position."""
        self.history.clear()


def _mix(colour: tuple[int, int, int], amount: float) -> tuple[int, int, int]:
    """``colour`` faded towards the background by ``1 - amount``."""
    return tuple(int(b + (c - b) * amount) for c, b in zip(colour, BACKGROUND, strict=True))


def bird_polygons(
    pixels: NDArray[np.float64], headings: NDArray[np.float64], sizes: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(N, 3, 2) triangle corners: a nose along the heading and two tail corners."""
    fwd = heading_vectors(headings)
    side = np.stack([-fwd[:, 1], fwd[:, 0]], axis=1)
    s = sizes[:, None]
    nose = pixels + fwd * s
    left = pixels - fwd * s * 0.6 + side * s * 0.55
    right = pixels - fwd * s * 0.6 - side * s * 0.55
    return np.stack([nose, left, right], axis=1)


def draw_scene(
    surface: object,
    camera: Camera,
    state: object,
    *,
    maze: object | None = None,
    plan: NDArray[np.float64] | None = None,
    trails: Trails | None = None,
    selected: int | None = None,
    crash_radius: float = 30.0,
    ideal: tuple[float, float] = (28.0, 40.0),
    panel: list[str] | None = None,
    title: str = "",
) -> None:
    """Paint one simulation's state into ``camera.rect`` of a pygame ``surface``."""
    import pygame

    x0, y0, w, h = camera.rect
    surface.fill(BACKGROUND, pygame.Rect(x0, y0, w, h))
    old_clip = surface.get_clip()
    surface.set_clip(pygame.Rect(x0, y0, w, h))
    if maze is not None:
        s = maze.cell_size
        rows, cols = np.nonzero(maze.walls)
        corners = camera.to_screen(np.stack([cols * s, rows * s], axis=1))
        size = int(np.ceil(s * camera.scale))
        for cx, cy in corners:
            surface.fill(WALL, pygame.Rect(int(cx), int(cy), size, size))
    if plan is not None and len(plan) > 1:
        pygame.draw.lines(surface, PLAN, False, camera.to_screen(plan).tolist(), 2)
    if maze is not None:
        marker_font = pygame.font.Font(None, 24)
        for cell, mark in ((maze.start, "S"), (maze.goal, "G")):
            centre = camera.to_screen(maze.centre(cell))
            pygame.draw.circle(surface, PLAN, centre, max(6, 0.5 * maze.cell_size * camera.scale))
            label = marker_font.render(mark, True, PANEL)
            surface.blit(label, label.get_rect(center=(int(centre[0]), int(centre[1]))))
    roles = state.roles
    if trails is not None and len(trails.history) > 1:
        hist = camera.to_screen(np.stack(list(trails.history)))  # (L, N, 2)
        # Four chunks from old to new, each a shade less faded: pygame draws one
        # polyline per bird and chunk, so the cost does not grow with the length.
        bounds = np.linspace(0, hist.shape[0] - 1, TRAIL_SHADES + 1).astype(int)
        for k in range(TRAIL_SHADES):
            lo, hi = bounds[k], bounds[k + 1]
            if hi <= lo:
                continue
            for b in range(state.n):
                colour = _mix(ROLE_COLOURS.get(int(roles[b]), TEXT), 0.2 + 0.6 * k / TRAIL_SHADES)
                pygame.draw.lines(surface, colour, False, hist[lo : hi + 1, b].tolist(), 1)
    pixels = camera.to_screen(state.positions)
    if selected is not None and 0 <= selected < state.n:
        centre = pixels[selected]
        for radius, colour in ((crash_radius, (214, 39, 40)), (ideal[1], (44, 160, 44))):
            pygame.draw.circle(surface, colour, centre, max(2, radius * camera.scale), 1)
    sizes = np.array([ROLE_SIZES.get(int(r), BIRD_SIZE) for r in roles])
    polygons = bird_polygons(pixels, state.headings, sizes)
    for b in np.argsort(roles == Role.LEADER, kind="stable"):  # the leader on top
        pygame.draw.polygon(surface, ROLE_COLOURS.get(int(roles[b]), TEXT), polygons[b])
    surface.set_clip(old_clip)
    font = pygame.font.Font(None, 20)
    lines = ([title] if title else []) + (panel or [])
    if lines:
        width = max(font.size(t)[0] for t in lines) + 14
        box = pygame.Surface((width, 18 * len(lines) + 10), pygame.SRCALPHA)
        box.fill((*PANEL, 215))
        for i, text in enumerate(lines):
            box.blit(font.render(text, True, TEXT), (7, 6 + 18 * i))
        surface.blit(box, (x0 + 8, y0 + 8))
    present = [r for r in ROLE_NAMES if np.any(roles == r)]
    if present:
        width = max(font.size(ROLE_NAMES[r])[0] for r in present) + 40
        box = pygame.Surface((width, 18 * len(present) + 8), pygame.SRCALPHA)
        box.fill((*PANEL, 215))
        for i, role in enumerate(present):
            tri = bird_polygons(
                np.array([[14.0, 13.0 + 18 * i]]), np.array([90.0]), np.array([7.0])
            )
            pygame.draw.polygon(box, ROLE_COLOURS[role], tri[0])
            box.blit(font.render(ROLE_NAMES[role], True, TEXT), (28, 6 + 18 * i))
        surface.blit(box, (x0 + 8, y0 + h - box.get_height() - 8))


def flock_bounds(
    positions: NDArray[np.float64], min_span: float = 360.0
) -> tuple[float, float, float, float]:
    """World bounds around the flock: centred on its median, wide enough for most birds.

    A bird that wanders far (a random one) leaves the picture rather than
    shrinking everyone else to dots.
    """
    centre = np.median(positions, axis=0)
    reach = np.quantile(np.abs(positions - centre), 0.9, axis=0).max() if len(positions) > 1 else 0
    half = max(min_span / 2, 1.4 * float(reach) + 60.0)
    return (centre[0] - half, centre[1] - half, centre[0] + half, centre[1] + half)
