"""The obstacle course: walls, the overflying leader, split and merge metrics, the report."""

from dataclasses import replace

import numpy as np
import pytest

from boidlab.core.errors import ConfigError
from boidlab.core.world import Role, make_state
from boidlab.metrics.flock import flock_step_metrics
from boidlab.policies import RandomPolicy
from boidlab.reports import split as split_reproduce
from boidlab.tasks.split import (
    CourseConfig,
    SplitConfig,
    evaluate_split,
    make_split_policy,
    merge_time,
    obstacle_course,
    passage,
    split_course,
    stranded,
    summarize_split,
)
from conftest import assert_readable

CONFIG = SplitConfig()
OX, OY, R = CONFIG.course.obstacles[0]


def test_the_course_walls_the_border_and_fills_each_obstacle():
    maze = obstacle_course(CONFIG.course)
    assert maze.is_wall(np.array([[OX, OY], [OX + R - 15, OY], [5.0, 400.0]])).all()
    assert not maze.is_wall(np.array([[OX + R + 15, OY], [OX, OY - R - 15]])).any()


def test_two_clusters_on_either_side_of_the_obstacle_are_two_groups():
    rng = np.random.default_rng(0)
    above = np.array([OX, OY - R - 40]) + rng.uniform(-15, 15, (8, 2))
    below = np.array([OX, OY + R + 40]) + rng.uniform(-15, 15, (8, 2))
    positions = np.vstack([above, below])
    values = flock_step_metrics(positions, np.zeros(16), np.arange(16) == 0, 30.0, 60.0)
    assert values["groups"] == 2
    assert not obstacle_course(CONFIG.course).is_wall(positions).any()


def test_no_bird_passes_through_the_obstacle_but_the_leader_flies_over_it():
    short = replace(CONFIG, steps=400)
    course = split_course(short)
    episode = evaluate_split(short, RandomPolicy(), 16, seed=1, course=course)
    others = episode.positions[:, 1:]
    assert not course.maze.is_wall(others).any()
    leader_x = episode.positions[:, 0, 0]
    assert leader_x[0] < OX - R and leader_x[-1] > OX + R  # straight over it
    leader_y = episode.positions[:, 0, 1]
    assert np.allclose(leader_y, leader_y[0]) and abs(leader_y[0] - OY) <= 10  # a cell centre


def test_a_bird_flying_at_the_obstacle_is_stopped_at_its_edge():
    from boidlab.core.maze import collide

    maze = obstacle_course(CONFIG.course)
    before = make_state([[OX - R - 2.0, OY]], [0.0], [3.0], [Role.RULES])
    after = make_state([[OX - R + 1.0, OY]], [0.0], [3.0], [Role.RULES])
    stopped = collide(before, after, maze)
    assert stopped.touched[0] and stopped.speeds[0] == 0.0
    assert not maze.is_wall(stopped.positions).any()


def test_merge_time_and_passage():
    groups = np.array([1, 1, 2, 3, 2, 1, 2, 1, 1, 1, 1])
    assert merge_time(groups, clear=4, settle=3) == 3.0  # one group from step 7 on
    assert merge_time(groups, clear=0, settle=2) == 0.0
    assert np.isnan(merge_time(groups, clear=2, settle=5))
    x = np.array([[0.0, OX - 3 * R], [0.0, OX - R], [0.0, OX + R + 1]])
    positions = np.stack([x, np.zeros_like(x)], axis=-1)  # (T, 2 birds, 2)
    assert passage(positions, np.array([True, False]), CONFIG.course) == (1, 2)
    assert stranded(positions, np.array([True, False]), CONFIG.course) == 0
    assert stranded(positions[:2], np.array([True, False]), CONFIG.course) == 1
    assert stranded(positions[:2], np.array([False, True]), CONFIG.course) == 1  # leader aside


def test_a_run_some_bird_never_passes_has_no_passage_time_and_counts_the_stranded():
    """Birds held at the obstacle's face for the whole run: the passage never ends
    (nan, reported as 'never', not the run's remaining length) and both are stranded."""
    from boidlab.sim.episode import Episode

    t = 30
    x = np.zeros((t, 3, 2))
    x[:, 0] = [OX, OY]  # the leader, over the obstacle
    x[:, 1] = [OX - R - 5.0, OY - 10.0]
    x[:, 2] = [OX - R - 5.0, OY + 10.0]
    final = make_state(x[-1], [0.0] * 3, [0.0] * 3, [Role.LEADER, Role.RULES, Role.RULES])
    names = ("cohesion", "separation", "alignment", "groups", "wall_touches")
    metrics = {name: np.ones(t) for name in names}
    episode = Episode(0.0, metrics, final, positions=x)
    leader = final.roles == Role.LEADER
    values = summarize_split(CONFIG, episode, leader, obstacle_course(CONFIG.course))
    assert np.isnan(values["passage_steps"]) and np.isnan(values["merge_time"])
    assert values["stranded"] == 2.0


@pytest.mark.parametrize(
    ("course", "message"),
    [
        (dict(start=(OX, OY)), "course.start lies inside an obstacle"),
        (dict(obstacles=()), "at least one"),
        (dict(obstacles=((1.0, 2.0, -3.0),)), "radius > 0"),
        (dict(goal=(5000.0, 10.0)), "course.goal must be a point inside the field"),
    ],
)
def test_a_bad_course_is_refused(course, message):
    with pytest.raises(ConfigError, match=message):
        obstacle_course(CourseConfig(**course))


def test_rules_flock_run_summary_names_every_metric():
    short = replace(CONFIG, steps=300)
    course = split_course(short)
    episode = evaluate_split(short, make_split_policy("rules", short), 16, seed=0, course=course)
    values = summarize_split(short, episode, episode.final.roles == 0, course.maze)
    assert set(values) == set(split_reproduce.SPLIT_METRICS)
    assert values["inside_obstacle"] == 0


def test_reproduce_split_writes_tables_figures_and_a_recording(tmp_path, monkeypatch, figures):
    tiny = replace(
        CONFIG,
        steps=60,
        flock=replace(
            CONFIG.flock,
            episodes=1,
            steps=40,
            crowd_episodes=1,
            follow=replace(CONFIG.flock.follow, episodes=1, steps=40),
        ),
    )
    monkeypatch.setattr(split_reproduce, "SplitConfig", lambda: tiny)
    monkeypatch.setattr(split_reproduce, "SIZES", (16,))
    monkeypatch.setattr(split_reproduce, "GIF_EVERY", 20)  # three frames a GIF
    results, section = split_reproduce.reproduce_split(tmp_path / "split", [0, 1], progress=False)
    by = results["sizes"]["16"]
    assert set(by) == {*split_reproduce.LEARNED, "rules"}
    assert {"q_flock-sight-v9", "q_flock-sight-v10"} <= set(split_reproduce.LEARNED)
    assert len(by["q"]["cohesion"]["per_seed"]) == 2
    assert "merged" in by["rules"] and "### Flock of 16" in section
    assert "learned flock-v4" in section and "learned flock-sight-v4" in section
    assert (
        split_reproduce.DESCRIBED["q_flock-sight-v9"] in section
        and "learned flock-sight-v9" in section
    )
    assert results["settings"]["flock-sight-v4"]["features"] == "flock-sight-v4"
    assert results["settings"]["flock-sight-v7"]["average_last"] == 0.5
    assert results["settings"]["flock-sight-v8"]["world"]["penalty_factor"] == 1.1
    assert results["settings"]["flock-sight-v9"]["features"] == "flock-sight-v9"
    assert results["settings"]["flock-sight-v10"]["world"]["penalty_factor"] == 1.1
    assert split_reproduce.DESCRIBED["q_flock-sight-v10"] in section
    assert results["settings"]["flock-sight-v11"]["world"]["too_close_factor"] == 1.1
    assert split_reproduce.DESCRIBED["q_flock-sight-v11"] in section
    written = ("groups.png", "split16_q.gif", "split16_q_flock-v4.gif", "split16_rules.gif")
    weights = ("split_seed1.json", "split_flock-v4_seed1.json", "split_flock-sight-v7_seed1.json")
    for name in (*written, "split16_q_flock-sight-v4.gif", *(f"weights/{w}" for w in weights)):
        assert (tmp_path / "split" / name).exists()
    assert "groups.png" in figures
    for name, fig in figures.items():
        assert_readable(name, fig)


def test_a_flock_animation_has_a_frame_a_step_that_follows_the_flock(tmp_path):
    from PIL import Image

    from boidlab.viz.plots import animate_flock

    rng = np.random.default_rng(0)
    steps, n = 6, 5
    positions = np.cumsum(rng.normal(3.0, 1.0, (steps, n, 2)), axis=0)
    headings = rng.uniform(0.0, 360.0, (steps, n))
    leader = np.arange(n) == 0
    path = tmp_path / "flock.gif"
    animate_flock(path, positions, headings, leader, "test", fps=10, obstacles=((5, 5, 3),))
    with Image.open(path) as gif:
        assert gif.n_frames == steps and gif.size[0] >= 640
        assert gif.info["duration"] == 100
        first = np.asarray(gif.convert("RGB"))
        gif.seek(steps - 1)
        assert not np.array_equal(first, np.asarray(gif.convert("RGB")))
    assert [p.name for p in tmp_path.iterdir()] == ["flock.gif"]  # nothing half-written left
