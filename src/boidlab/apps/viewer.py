"""The real-time viewer: one or two simulations, stepped by the viewer's clock, drawn live.

The simulation never depends on the viewer: the viewer asks it for a step
and draws the state it reads. ``render_mode="human"`` opens a window;
``"rgb_array"`` draws off screen and :meth:`Viewer.frame` returns the picture
as an (H, W, 3) uint8 array (a copy).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from boidlab.apps.live import LiveSpec, make_simulation, set_epsilon, waypoints
from boidlab.core.errors import BoidlabError
from boidlab.sim.loop import Simulation
from boidlab.viz.render import Camera, Trails, draw_scene, flock_bounds

INSTALL_HINT = "the viewer needs pygame-ce: pip install 'boidlab[viewer]'"
SPEEDS = (1, 2, 4, 8, 16, 32)
HELP = [
    "space  pause / run        right  one step",
    "+ / -  faster / slower    e      epsilon 0 <-> 0.2",
    "t      trails on / off    r      reset with a new seed",
    "s      screenshot         h      this help",
    "click  select a bird      q, Esc quit",
]


def require_pygame():
    """Import pygame, or raise a BoidlabError that says what to install."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise BoidlabError(INSTALL_HINT) from None
    return pygame


@dataclass
class Pane:
    """One simulation on screen, with what the viewer remembers about it."""

    spec: LiveSpec
    sim: Simulation
    trails: Trails = field(default_factory=Trails)
    history: dict[str, list[float]] = field(default_factory=dict)

    def step(self) -> None:
        """Advance the simulation one step and remember its metrics and positions."""
        _, values = self.sim.step()
        for name, value in values.items():
            self.history.setdefault(name, []).append(value)
        self.trails.push(self.sim.state.positions)

    def panel(self, epsilon: float, window: int = 200) -> list[str]:
        """Lines of the metrics panel: the step and each metric over the last steps."""
        shown = min(window, self.sim.t)
        lines = [f"step {self.sim.t}   epsilon {epsilon:g}   last {shown} steps:"]
        for name, values in self.history.items():
            recent = values[-window:]
            if name in COUNTED:
                lines.append(f"  {name}  {np.sum(recent):.0f} of {len(recent)}")
            else:
                lines.append(f"  {name}  {np.mean(recent):.2f}")
        return lines


COUNTED = ("good_follows", "ideal_distance", "crashes", "wall_touches")


class Viewer:
    """Runs and draws simulations side by side; keys and clicks drive it."""

    def __init__(
        self,
        specs: list[LiveSpec],
        *,
        seed: int = 0,
        render_mode: str = "human",
        size: tuple[int, int] = (1100, 700),
        screenshot_dir: str = ".",
    ) -> None:
        if render_mode not in ("human", "rgb_array"):
            raise BoidlabError(f"render_mode must be 'human' or 'rgb_array', got {render_mode!r}")
        self.pygame = require_pygame()
        if render_mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        # Only what is drawn: initialising audio would only print complaints on a server.
        self.pygame.display.init()
        self.pygame.font.init()
        self.render_mode = render_mode
        self.specs = specs
        self.seed = seed
        self.epsilon = specs[0].epsilon
        self.paused = False
        self.speed_index = 0
        self.show_trails = True
        self.show_help = False
        self.selected: int | None = None
        self.running = True
        self.screenshot_dir = screenshot_dir
        self.screenshots: list[str] = []
        if render_mode == "human":
            flags = self.pygame.RESIZABLE
            self.surface = self.pygame.display.set_mode(size, flags)
            self.pygame.display.set_caption("boidlab")
        else:
            self.surface = self.pygame.Surface(size)
        self.clock = self.pygame.time.Clock()
        self.reset(seed)

    # state -------------------------------------------------------------
    def reset(self, seed: int) -> None:
        """Start every pane afresh from ``seed`` (the same seed for all: a fair comparison)."""
        self.seed = seed
        self.panes = [Pane(spec, make_simulation(spec, seed)) for spec in self.specs]
        for pane in self.panes:
            set_epsilon(pane.sim, self.epsilon)
        self.selected = None

    @property
    def steps_per_frame(self) -> int:
        """Simulation steps taken per drawn frame."""
        return SPEEDS[self.speed_index]

    def step(self, n: int = 1) -> None:
        """Advance every pane ``n`` steps."""
        for _ in range(n):
            for pane in self.panes:
                pane.step()

    def update(self) -> None:
        """One frame's worth of simulation (nothing while paused)."""
        if not self.paused:
            self.step(self.steps_per_frame)

    # input -------------------------------------------------------------
    def handle_event(self, event: object) -> None:
        """React to one pygame event (keys, clicks, resizing, closing the window)."""
        pg = self.pygame
        if event.type == pg.QUIT:
            self.running = False
        elif event.type == pg.VIDEORESIZE and self.render_mode == "human":
            self.surface = pg.display.set_mode(event.size, pg.RESIZABLE)
        elif event.type == pg.MOUSEBUTTONDOWN and event.button == 1:
            self.select_at(event.pos)
        elif event.type == pg.KEYDOWN:
            self.handle_key(event.key, getattr(event, "unicode", ""))

    def handle_key(self, key: int, char: str = "") -> None:
        """The keys of the help text."""
        pg = self.pygame
        if key in (pg.K_q, pg.K_ESCAPE):
            self.running = False
        elif key == pg.K_SPACE:
            self.paused = not self.paused
        elif key == pg.K_RIGHT:
            self.paused = True
            self.step(1)
        elif key in (pg.K_PLUS, pg.K_EQUALS, pg.K_KP_PLUS) or char == "+":
            self.speed_index = min(self.speed_index + 1, len(SPEEDS) - 1)
        elif key in (pg.K_MINUS, pg.K_KP_MINUS) or char == "-":
            self.speed_index = max(self.speed_index - 1, 0)
        elif key == pg.K_e:
            self.epsilon = 0.2 if self.epsilon == 0.0 else 0.0
            for pane in self.panes:
                set_epsilon(pane.sim, self.epsilon)
        elif key == pg.K_t:
            self.show_trails = not self.show_trails
        elif key == pg.K_r:
            self.reset(self.seed + 1)
        elif key == pg.K_s:
            self.screenshot()
        elif key == pg.K_h:
            self.show_help = not self.show_help

    def select_at(self, pixel: tuple[int, int]) -> None:
        """Select the bird nearest a click (within 20 pixels), or nothing."""
        for pane, camera in zip(self.panes, self.cameras(), strict=True):
            x0, y0, w, h = camera.rect
            if not (x0 <= pixel[0] < x0 + w and y0 <= pixel[1] < y0 + h):
                continue
            pixels = camera.to_screen(pane.sim.state.positions)
            d = np.hypot(*(pixels - np.asarray(pixel, float)).T)
            self.selected = int(np.argmin(d)) if d.min() < 20 else None

    def screenshot(self) -> str:
        """Save the current picture as a PNG; return its path."""
        self.draw()
        path = os.path.join(
            self.screenshot_dir, f"boidlab-seed{self.seed}-step{self.panes[0].sim.t}.png"
        )
        from boidlab.io.atomic import atomic_path

        with atomic_path(path) as tmp:  # named .NAME.XXXXXXXX.tmp.png: pygame sees a PNG
            self.pygame.image.save(self.surface, str(tmp))
        self.screenshots.append(path)
        print(f"screenshot: {os.path.abspath(path)}")
        return path

    # drawing -----------------------------------------------------------
    def cameras(self) -> list[Camera]:
        """One camera per pane, side by side across the window."""
        width, height = self.surface.get_size()
        k = len(self.panes)
        out = []
        for i, pane in enumerate(self.panes):
            maze = pane.sim.setup.maze
            if maze is not None:
                bounds = (0.0, 0.0, *maze.size)
            else:
                bounds = flock_bounds(pane.sim.state.positions)
            out.append(Camera(bounds, (i * width // k, 0, width // k, height)))
        return out

    def draw(self) -> None:
        """Paint every pane (and the help) onto the surface."""
        pg = self.pygame
        for pane, camera in zip(self.panes, self.cameras(), strict=True):
            draw_scene(
                self.surface,
                camera,
                pane.sim.state,
                maze=pane.sim.setup.maze,
                plan=waypoints(pane.sim),
                trails=pane.trails if self.show_trails else None,
                selected=self.selected,
                crash_radius=pane.sim.setup.world.crash_radius,
                panel=pane.panel(self.epsilon),
                title=f"{pane.spec.experiment}: {pane.spec.label}"
                + ("   (paused)" if self.paused else f"   x{self.steps_per_frame}"),
            )
        if len(self.panes) > 1:
            width, height = self.surface.get_size()
            for i in range(1, len(self.panes)):
                x = i * width // len(self.panes)
                pg.draw.line(self.surface, (120, 120, 120), (x, 0), (x, height), 2)
        if self.show_help:
            font = pg.font.Font(None, 22)
            box = pg.Surface((430, 24 * len(HELP) + 16), pg.SRCALPHA)
            box.fill((255, 255, 255, 235))
            for i, line in enumerate(HELP):
                box.blit(font.render(line, True, (20, 20, 20)), (10, 8 + 24 * i))
            width, height = self.surface.get_size()
            self.surface.blit(box, ((width - 430) // 2, (height - box.get_height()) // 2))

    def frame(self) -> NDArray[np.uint8]:
        """The current picture, (H, W, 3) uint8, a copy independent of the surface."""
        self.draw()
        pixels = self.pygame.surfarray.array3d(self.surface)  # (W, H, 3), a copy
        return np.ascontiguousarray(pixels.swapaxes(0, 1))

    def run(self, fps: int = 60) -> None:
        """The window's loop: events, a frame of simulation, drawing, until quit."""
        while self.running:
            for event in self.pygame.event.get():
                self.handle_event(event)
            self.update()
            self.draw()
            self.pygame.display.flip()
            self.clock.tick(fps)
        self.pygame.quit()

    def close(self) -> None:
        """Shut pygame down."""
        self.pygame.quit()


def record(
    viewer: Viewer,
    frames: int,
    path: str,
    *,
    fps: int = 20,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Write ``frames`` frames (one per ``viewer.steps_per_frame`` steps) to a GIF or MP4,
    or the last of them to a PNG (a still: docs/compare.png is made so).

    The file is written whole or not at all. Returns the number of frames.
    """
    from PIL import Image

    from boidlab.io.atomic import atomic_path
    from boidlab.viz.plots import require_video, write_frames

    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".gif", ".mp4", ".png"):
        raise BoidlabError(f"--record must name a .gif, .mp4 or .png file, got {path!r}")
    if suffix == ".mp4":
        require_video()
    images = []
    for i in range(frames):
        if i:
            viewer.update()
        images.append(viewer.frame())
        if progress is not None:
            progress(i)
    if suffix == ".png":
        with atomic_path(path) as tmp:
            Image.fromarray(images[-1]).save(tmp, format="PNG")
    else:
        write_frames(path, images, fps)
    return len(images)
