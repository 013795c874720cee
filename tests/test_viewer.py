"""The viewer, headless: frames, recordings, keys, and the install hint."""

import os
import sys

import numpy as np
import pytest

os.environ["SDL_VIDEODRIVER"] = "dummy"
pygame = pytest.importorskip("pygame")

from boidlab.apps.live import LiveSpec  # noqa: E402
from boidlab.apps.viewer import Viewer  # noqa: E402
from boidlab.cli.main import main  # noqa: E402
from boidlab.core.world import Role  # noqa: E402
from boidlab.mazes import builtin_maze  # noqa: E402
from boidlab.tasks.flock import FlockConfig  # noqa: E402
from boidlab.tasks.maze import MazeConfig  # noqa: E402
from boidlab.tasks.registry import TASKS  # noqa: E402
from boidlab.viz.render import BACKGROUND, ROLE_COLOURS, WALL  # noqa: E402


def flock_viewer(size=(600, 400), **kw):
    spec = LiveSpec("flock", FlockConfig(), "rules", options={"size": 8})
    return Viewer([spec], render_mode="rgb_array", size=size, **kw)


def test_frame_shows_the_leader_in_its_colour_and_background_elsewhere():
    v = flock_viewer()
    v.show_trails = False
    frame = v.frame()
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8
    camera = v.cameras()[0]
    lx, ly = camera.to_screen(v.panes[0].sim.state.positions[0]).round().astype(int)
    assert tuple(frame[ly, lx]) == ROLE_COLOURS[Role.LEADER]
    assert tuple(frame[395, 595]) == BACKGROUND  # the bottom-right corner is empty
    v.close()


def test_maze_frame_has_wall_colour_on_wall_cells():
    maze = builtin_maze("test")
    spec = LiveSpec("maze", MazeConfig(), "rules-walls", options={"maze": maze})
    v = Viewer([spec], render_mode="rgb_array", size=(700, 420))
    frame = v.frame()
    camera = v.cameras()[0]
    rows, cols = np.nonzero(maze.walls)
    centres = np.stack([(cols + 0.5) * 20, (rows + 0.5) * 20], axis=1)
    px = camera.to_screen(centres).astype(int)
    clear = px[:, 0] > 350  # right of the metrics panel and the legend
    assert clear.sum() > 100
    colours = {tuple(int(v) for v in frame[y, x]) for x, y in px[clear]}
    assert colours == {WALL}
    free = np.stack(np.nonzero(~maze.walls), axis=1)[::97]
    fx = camera.to_screen(np.stack([(free[:, 1] + 0.5) * 20, (free[:, 0] + 0.5) * 20], axis=1))
    assert WALL not in {tuple(int(v) for v in frame[int(y), int(x)]) for x, y in fx}
    v.close()


def test_frames_of_different_steps_differ_and_are_independent_copies():
    v = flock_viewer()
    first = v.frame()
    kept = first.copy()
    first[:] = 0  # scribbling on a frame changes nothing else
    v.step(5)
    second = v.frame()
    assert not np.array_equal(kept, second)
    assert np.array_equal(v.frame(), second)  # same step, same picture
    assert not np.shares_memory(second, v.frame())
    v.close()


def key(v, k, char=""):
    v.handle_event(pygame.event.Event(pygame.KEYDOWN, key=k, unicode=char))


def test_keys_pause_step_speed_reset_epsilon_trails_and_quit():
    v = flock_viewer(seed=3)
    v.update()
    assert v.panes[0].sim.t == 1
    key(v, pygame.K_SPACE)
    assert v.paused
    v.update()
    assert v.panes[0].sim.t == 1  # paused: nothing moves
    key(v, pygame.K_RIGHT)
    assert v.panes[0].sim.t == 2  # one step
    key(v, pygame.K_PLUS, "+")
    assert v.steps_per_frame == 2
    key(v, pygame.K_MINUS, "-")
    assert v.steps_per_frame == 1
    key(v, pygame.K_e)
    assert v.epsilon == 0.2
    key(v, pygame.K_t)
    assert not v.show_trails
    key(v, pygame.K_h)
    assert v.show_help
    key(v, pygame.K_r)
    assert v.seed == 4 and v.panes[0].sim.t == 0
    key(v, pygame.K_q)
    assert not v.running
    v.close()


def test_click_selects_the_nearest_bird_and_reset_keeps_the_same_seed_on_both_sides():
    specs = [LiveSpec("flock", FlockConfig(), p, options={"size": 6}) for p in ("rules", "random")]
    v = Viewer(specs, render_mode="rgb_array", size=(800, 400), seed=2)
    left = v.panes[0].sim.state.positions
    right = v.panes[1].sim.state.positions
    np.testing.assert_array_equal(left[0], right[0])  # the same leader start
    camera = v.cameras()[0]
    px = camera.to_screen(left[3])
    v.handle_event(
        pygame.event.Event(pygame.MOUSEBUTTONDOWN, button=1, pos=(int(px[0]), int(px[1])))
    )
    assert v.selected == 3
    v.close()


def test_screenshot_and_recording(tmp_path, capsys):
    v = flock_viewer(screenshot_dir=str(tmp_path))
    path = v.screenshot()
    assert os.path.getsize(path) > 1000
    assert f"screenshot: {os.path.abspath(path)}" in capsys.readouterr().out  # says where
    v.close()
    gif = tmp_path / "f.gif"
    argv = ["view", "flock", "--policy", "rules", "--size", "5", "--headless", "--frames", "7"]
    assert main([*argv, "--window", "320x200", "--record", str(gif)]) == 0
    import imageio.v3 as iio

    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 7 and frames.shape[1:3] == (200, 320)


def test_view_bad_input(capsys):
    assert main(["view", "nest"]) == 2
    assert "view.experiment must be one of " + ", ".join(sorted(TASKS)) in capsys.readouterr().err
    assert main(["view", "flock", "--headless"]) == 2
    assert "--headless needs --record" in capsys.readouterr().err
    assert main(["view", "flock", "--headless", "--record", "x.avi"]) == 2
    assert "--record must name a .gif, .mp4 or .png file" in capsys.readouterr().err


def test_the_readme_image_is_made_by_a_command(tmp_path):
    """docs/compare.png: ``boidlab view flock --compare --headless --frames 400 --record
    docs/compare.png`` (here fewer frames): a still of the last frame."""
    from PIL import Image

    png = tmp_path / "compare.png"
    argv = ["view", "flock", "--compare", "--headless", "--frames", "5", "--window", "400x250"]
    assert main([*argv, "--record", str(png)]) == 0
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size == (400, 250)


def test_without_pygame_view_says_what_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` fail
    assert main(["view", "flock"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'boidlab[viewer]'" in err and "Traceback" not in err
