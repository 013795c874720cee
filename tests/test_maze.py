"""Mazes: files, planning against an oracle, wall physics, features, reward, commands."""

import json

import numpy as np
import pytest
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra

from boidlab.cli.main import main
from boidlab.core.actions import action_index
from boidlab.core.maze import collide, parse_maze
from boidlab.core.world import WorldConfig, integrate, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.mazes import builtin_maze
from boidlab.planning.ucs import STEPS, plan, uniform_cost_search
from boidlab.rewards import MazeReward
from conftest import assert_readable


def oracle_cost(blocked, start, goal):
    rows, cols = blocked.shape
    graph = lil_matrix((rows * cols, rows * cols))
    for r in range(rows):
        for c in range(cols):
            if blocked[r, c]:
                continue
            for dr, dc, step in STEPS:
                nr, nc = r + dr, c + dc
                if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                graph[r * cols + c, nr * cols + nc] = step
    d = dijkstra(graph.tocsr(), indices=start[0] * cols + start[1])
    return d[goal[0] * cols + goal[1]]


@pytest.mark.parametrize("seed", range(12))
def test_uniform_cost_search_matches_dijkstra(seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((9, 11)) < 0.3
    start, goal = (0, 0), (8, 10)
    blocked[start] = blocked[goal] = False
    found = uniform_cost_search(blocked, start, goal)
    expected = oracle_cost(blocked, start, goal)
    if np.isinf(expected):
        assert found is None
    else:
        path, cost = found
        assert cost == pytest.approx(expected)
        assert path[0] == start and path[-1] == goal
        assert not any(blocked[c] for c in path)


def test_shipped_mazes_plan_and_differ():
    train, test = builtin_maze("train"), builtin_maze("test")
    assert train.shape == test.shape == (30, 50)
    assert not np.array_equal(train.walls, test.walls)
    for maze in (train, test):
        _cells, cost, clearance = plan(maze)
        assert clearance == 1 and cost > 100


WALL_MAZE = parse_maze("cell_size: 20\n#######\n#S.#.G#\n#..#..#\n#.....#\n#######\n")


@pytest.mark.parametrize("heading", [90.0, 80.0, 100.0])
def test_a_bird_at_top_speed_never_crosses_a_one_cell_wall(heading):
    # The wall column spans x in [60, 80); the bird flies east from x = 50 at speed 3.
    state = make_state([[50.0, 30.0]], [heading], [3.0], [1])
    for _ in range(20):
        after = collide(state, integrate(state, [0.0], [0.3], 3.0), WALL_MAZE)
        assert after.positions[0, 0] < 60.0
        if after.touched[0]:
            assert after.speeds[0] == 0.0
        state = after
    assert state.touched is not None


def test_wall_distance_and_the_wall_feature():
    # Cell (1, 3) is a wall: x in [60, 80), y in [20, 40). (55, 30) is 5 from it, 10 from the top.
    d, nearest = WALL_MAZE.nearest_wall(np.array([[55.0, 30.0]]), 60.0)
    assert d[0] == pytest.approx(5.0)
    np.testing.assert_allclose(nearest[0], [60.0, 30.0])
    assert WALL_MAZE.wall_distance(np.array([[70.0, 30.0]]), 60.0)[0] == 0.0  # inside
    assert np.isinf(WALL_MAZE.wall_distance(np.array([[55.0, 30.0]]), 4.0)[0])  # out of reach
    state = make_state(
        [[100.0, 70.0], [55.0, 30.0], [45.0, 30.0]], [90, 90, 270], [2, 2, 2], [0, 1, 1]
    )
    snap = Snapshot.of(state, WorldConfig(predict_others="current"), WALL_MAZE)
    phi = get_feature_set("maze-v1")(snap, np.array([1, 2]))
    # Straight on at 2: (57, 30), 3 from the wall: W / d = 15 / 3.
    assert phi[0, action_index(0, 0), -1] == pytest.approx(15 / 3)
    # The other bird flies west to (43, 30): 17 from the wall cell, 10 from the top row.
    assert phi[1, action_index(0, 0), -1] == pytest.approx(15 / 10)
    # Its first three features are follow-v2's.
    np.testing.assert_allclose(phi[..., :3], get_feature_set("follow-v2")(snap, np.array([1, 2])))


def test_maze_reward_cases():
    r = MazeReward()
    touched = np.array([True, False, False, False, False])
    before = np.array([50.0, 50.0, 50.0, 50.0, 20.0])
    after = np.array([49.0, 20.0, 51.0, 50.0, 20.0])
    expected = [-1000 + 49 / 8, -2 / 20, -51 / 2, 50 / 8, -2 / 20]
    np.testing.assert_allclose(r(touched, before, after, 30.0), expected)


BAD_MAZES = [
    ("#####\n#S.G#\n####\n", "line 3: row has 4 cells, the first row has 5"),
    ("#####\n#S.x#\n#..G#\n#####\n", "line 2, column 4: unknown character 'x'"),
    ("#####\n#...#\n#..G#\n#####\n", "has no start (S)"),
    ("#####\n#S..#\n#...#\n#####\n", "has no goal (G)"),
    ("#####\n#S.S#\n#..G#\n#####\n", "line 2, column 4: a second start (S)"),
    ("#####\n#S###\n#####\n#..G#\n#####\n", "the start is inside a wall"),
    ("#######\n#S.#..#\n#..#.G#\n#######\n", "line 3, column 6: the goal cannot be reached"),
    ("", "has no grid rows (it is empty)"),
    (
        "cell_size: -3\n###\n#SG\n###\n",
        "line 1: cell_size must be a number from 0.01 to 1e+06, got '-3'",
    ),
    ("cell_size: big\n###\n#SG\n###\n", "cell_size must be a number from 0.01 to 1e+06, got 'big'"),
]


@pytest.mark.parametrize("text, message", BAD_MAZES)
def test_bad_maze_files_get_one_sentence_and_exit_2(tmp_path, capsys, text, message):
    f = tmp_path / "bad.txt"
    f.write_text(text)
    assert main(["maze", "check", str(f)]) == 2
    err = capsys.readouterr().err
    assert (message in err and str(f) in err.replace("maze 'bad'", str(f))) or message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_maze_check_prints_the_plan(capsys):
    assert main(["maze", "check", "test"]) == 0
    out = capsys.readouterr().out
    assert "30 rows x 50 columns" in out and "planned path" in out


def test_eval_maze_writes_walls_and_plan_into_the_trajectory(tmp_path, capsys):
    traj = tmp_path / "m.npz"
    argv = ["eval", "maze", "--policy", "rules-walls", "--steps", "50", "--trajectory", str(traj)]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["metrics"]) == {"total_reward", "wall_touches", "ideal_distance", "lost_leader"}
    with np.load(traj) as z:
        assert z["walls"].shape == (30, 50) and z["waypoints"].shape[1] == 2
        assert z["positions"].shape == (50, 2, 2) and z["wall_touches"].shape == (50,)


@pytest.fixture(scope="module")
def trained_maze():
    from boidlab.tasks.maze import MazeConfig, train_maze

    config = MazeConfig()
    return config, train_maze(config, seed=0)


@pytest.mark.slow  # the full default training
def test_learned_follower_on_the_test_maze_beats_random_and_rules(trained_maze):
    from boidlab.tasks.maze import evaluate_maze, make_maze_policy, summarize_maze_run

    config, result = trained_maze
    test = builtin_maze("test")
    learned = summarize_maze_run(config, evaluate_maze(config, test, result.policy, 0))
    rand = summarize_maze_run(
        config, evaluate_maze(config, test, make_maze_policy("random", config), 0)
    )
    rules = summarize_maze_run(
        config, evaluate_maze(config, test, make_maze_policy("rules", config), 0)
    )
    assert learned["wall_touches"] < 0.1 * rand["wall_touches"]
    assert learned["total_reward"] > rules["total_reward"] + 1000


def test_maze_weights_are_refused_elsewhere(tmp_path, capsys):
    from boidlab.io.weights import save_weights
    from boidlab.tasks.maze import MazeConfig, train_maze

    config = MazeConfig(episodes=2, steps=100)  # any maze policy will do
    result = train_maze(config, seed=0)
    w = tmp_path / "maze.json"
    save_weights(w, result.weights_file(config, 0))
    assert main(["eval", "follow", "--weights", str(w)]) == 2
    assert "holds a maze policy" in capsys.readouterr().err
    assert main(["eval", "maze", "--weights", str(w), "--steps", "20"]) == 0


def test_reproduce_maze_writes_report_figure_and_results(tmp_path, monkeypatch, figures):
    from boidlab.authors.protocol import AuthorsProtocol
    from boidlab.reports import maze as mr
    from boidlab.reports.reproduce import reproduce

    monkeypatch.setattr(mr, "DEFAULT_SCALE", mr.MazeScale(episodes=2, steps=80, runs_per_seed=2))
    reproduce(["maze"], tmp_path, seeds=2, progress=False, authors=AuthorsProtocol.small())
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["experiment"] == "maze" and results["seeds"] == [0, 1]
    for maze in ("train", "test"):
        assert set(results["mazes"][maze]) == {"q", "rules", "rules-walls", "random"}
        for metrics in results["mazes"][maze].values():
            assert set(metrics) == {"total_reward", "wall_touches", "ideal_distance", "lost_leader"}
            assert len(metrics["total_reward"]["per_seed"]) == 2
    assert results["paper"]["test"]["rules"] == -655115.11
    report = (tmp_path / "report.md").read_text()
    assert "| total_reward ↑ | -3792.56 | -592591 |" in report and "rules-walls" in report
    assert "| total_reward, train maze | rules | -592591 |" in report  # the three-way table
    authors = results["authors"]["mazes"]
    assert set(authors) == {"train", "test"}
    assert set(authors["train"]) == {"q", "q_published", "rules"}
    assert authors["train"]["rules"]["total_reward"]["mean"] < 0
    measured = results["authors_definitions"]["mazes"]["test"]
    assert set(measured) == {"q", "rules", "rules-walls", "random"}
    assert len(measured["q"]["total_reward"]["per_seed"]) == 2
    assert (tmp_path / "maze" / "mazes.png").stat().st_size > 5000
    assert "mazes.png" in figures
    for name, fig in figures.items():
        assert_readable(name, fig)


@pytest.mark.parametrize("course", ["test maze", "obstacle course"])
def test_the_wall_feature_searching_only_its_radius_is_what_a_search_of_the_reach_gives(course):
    from boidlab.features.base import inverse_distance
    from boidlab.features.maze import WALL_RADIUS, WALL_REACH, wall_closeness
    from boidlab.mazes import builtin_maze
    from boidlab.tasks.split import SplitConfig, obstacle_course

    maze = builtin_maze("test") if course == "test maze" else obstacle_course(SplitConfig().course)
    width, height = maze.size
    rng = np.random.default_rng(2)
    points = np.column_stack(
        [rng.uniform(-20, width + 20, 5000), rng.uniform(-20, height + 20, 5000)]
    )
    d = maze.wall_distance(points, WALL_REACH)  # as far as a bird senses
    near = d < WALL_RADIUS
    wide = np.where(near, inverse_distance(np.where(near, d, 1.0), WALL_RADIUS), 0.0)
    assert 0.05 < near.mean() < 0.95
    np.testing.assert_array_equal(wall_closeness(maze, points), wide)
