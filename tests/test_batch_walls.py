"""Worlds with walls as one batch (maze runs, the obstacle course): the same episodes, bit
for bit, as one world at a time."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from boidlab.core.batch import FlockBatch, collide_batch
from boidlab.core.errors import BoidlabError
from boidlab.core.leaders import one_flight
from boidlab.core.maze import collide
from boidlab.core.world import make_state
from boidlab.features.base import Snapshot
from boidlab.mazes import resolve_maze
from boidlab.policies.base import Controls, Policy
from boidlab.policies.rules import FollowerRulesPolicy
from boidlab.sim import loop as sim_batch
from boidlab.sim.loop import fly_batch, run_episode
from boidlab.sim.seeding import Purpose, episode_stream
from boidlab.tasks.flock import StraightPath
from boidlab.tasks.follow import FollowConfig, evaluate_follow_seeds, follow_setup
from boidlab.tasks.maze import (
    MAZE_POLICIES,
    MazeConfig,
    evaluate_maze,
    evaluate_maze_runs,
    make_maze_policy,
    maze_setup,
    summarize_maze_run,
    train_maze,
)
from boidlab.tasks.split import SplitConfig, split_course, train_split
from boidlab.training import batch as batch_training
from boidlab.training.batch import (
    batchable,
    batchable_maze,
    train_flock_seeds,
    train_maze_seeds,
)
from conftest import assert_same_learning

SMALL = MazeConfig.small()


@pytest.fixture(scope="module")
def trained():
    return train_maze(SMALL, 0).weights_file(SMALL, 0)


def test_maze_learners_trained_as_one_batch_learn_what_each_learns_alone():
    seeds = [0, 2, 5]
    assert batchable_maze(SMALL)
    for seed, result in zip(seeds, train_maze_seeds(SMALL, seeds), strict=True):
        assert_same_learning(result, train_maze(SMALL, seed))
        assert result.experiment == "maze" and result.policy.learning is False


def test_without_the_follow_kernel_maze_learners_train_seed_by_seed(monkeypatch, reference_path):
    reference_path()
    assert not batchable_maze(SMALL)
    calls = []
    monkeypatch.setattr(batch_training, "_maze_batch", lambda *a: calls.append(a))
    config = MazeConfig(episodes=1, steps=20)
    results = train_maze_seeds(config, [0, 1])
    assert calls == [] and len(results) == 2
    assert not batchable_maze(MazeConfig(features="maze-v1", episodes=1))  # no kernel here


@pytest.mark.parametrize("maze_name", ["train", "test"])
@pytest.mark.parametrize("name", MAZE_POLICIES)
def test_maze_runs_as_one_batch_are_the_runs_alone(trained, maze_name, name):
    maze = resolve_maze(maze_name)
    runs = [(0, 0), (0, 1), (3, 0), (3, 2)]
    policies = [make_maze_policy(name, SMALL, weights=trained) for _ in runs]
    batched = evaluate_maze_runs(SMALL, maze, policies, runs, record=True)
    for k, (seed, run) in enumerate(runs):
        policy = make_maze_policy(name, SMALL, weights=trained)
        alone = evaluate_maze(SMALL, maze, policy, seed, run, record=True)
        assert batched[k].total_reward == alone.total_reward
        for metric, values in alone.metrics.items():
            np.testing.assert_array_equal(batched[k].metrics[metric], values)
        np.testing.assert_array_equal(batched[k].rewards, alone.rewards)
        np.testing.assert_array_equal(batched[k].final.positions, alone.final.positions)
        assert summarize_maze_run(SMALL, batched[k]) == summarize_maze_run(SMALL, alone)
        np.testing.assert_array_equal(batched[k].positions, alone.positions)
        np.testing.assert_array_equal(batched[k].headings, alone.headings)
        np.testing.assert_array_equal(batched[k].start.positions, alone.start.positions)


class _Hesitant(Policy):
    """A policy no batch team knows: half the rule-based follower's controls."""

    name = "hesitant"

    def __init__(self) -> None:
        self.inner = FollowerRulesPolicy()
        self.seen: list[float] = []

    def act(self, snapshot: Snapshot, birds, rng) -> Controls:
        c = self.inner.act(snapshot, birds, rng)
        return Controls(c.turns / 2, c.speed_changes / 2)

    def observe(self, rewards) -> None:
        self.seen.append(float(rewards.sum()))


def test_any_other_policy_flies_world_by_world_and_sees_its_rewards():
    maze = resolve_maze("test")
    flown = [_Hesitant(), _Hesitant()]
    setups = [
        maze_setup(SMALL, maze, p, episode_stream(s, Purpose.EVAL, 0))
        for p, s in zip(flown, [1, 4], strict=True)
    ]
    batch = fly_batch(setups, 60, metrics=True)
    for w, s in enumerate([1, 4]):
        alone = _Hesitant()
        episode = run_episode(
            maze_setup(SMALL, maze, alone, episode_stream(s, Purpose.EVAL, 0)), 60
        )
        np.testing.assert_array_equal(batch.rewards[w], episode.rewards)
        np.testing.assert_array_equal(
            batch.metrics["leader_distance"][w], episode.metrics["leader_distance"]
        )
        assert flown[w].seen == alone.seen


def test_leaders_fly_as_one_only_while_they_are_one_flight():
    maze = resolve_maze("train")
    policy = FollowerRulesPolicy()
    setups = [maze_setup(SMALL, maze, policy, episode_stream(s, Purpose.EVAL, 0)) for s in (0, 1)]
    paths = [su.leader_path for su in setups]
    assert one_flight(paths)
    paths[1].control(paths[1].waypoints[1], 0.0, 0.0, np.random.default_rng(0))  # one moves on
    assert not one_flight(paths)
    leaders = sim_batch._Leaders(setups)
    assert not leaders.shared
    follow = FollowConfig(steps=10)
    assert not one_flight(
        [
            follow_setup(follow, policy, episode_stream(s, Purpose.EVAL, 0)).leader_path
            for s in (0, 1)
        ]
    )


def test_a_leader_that_leaves_the_shared_flight_is_flown_alone_from_then_on():
    """If the worlds' leaders stop agreeing, each world's path flies its own."""
    maze = resolve_maze("train")
    policy = FollowerRulesPolicy()
    setups = [maze_setup(SMALL, maze, policy, episode_stream(s, Purpose.EVAL, 0)) for s in (0, 1)]
    leaders = sim_batch._Leaders(setups)
    batch = FlockBatch.stack([su.state for su in setups])
    turns, _ = leaders.controls(batch)
    assert leaders.shared and turns[0] == turns[1]
    moved = FlockBatch(batch.positions.copy(), batch.headings.copy(), batch.speeds.copy())
    moved.headings[1, 0] += 30.0
    turns, _ = leaders.controls(moved)
    assert not leaders.shared and turns[0] != turns[1]


def test_walls_stop_every_world_as_they_stop_a_world_alone():
    maze = resolve_maze("test")
    rng = np.random.default_rng(3)
    width, height = maze.size
    states = [
        make_state(
            rng.uniform([0, 0], [width, height], (5, 2)),
            rng.uniform(0, 360, 5),
            rng.uniform(0, 20, 5),
            [0, 1, 1, 1, 1],
        )
        for _ in range(4)
    ]
    before = FlockBatch.stack(states)
    after = FlockBatch(
        before.positions + rng.normal(0, 15, before.positions.shape), before.headings, before.speeds
    )
    moved, touched = collide_batch(before, after, maze, exempt=(0,))
    assert touched.any() and not touched[:, 0].any()
    for w in range(4):
        alone = collide(before.world(w), after.world(w), maze, exempt=(0,))
        np.testing.assert_array_equal(moved.positions[w], alone.positions)
        np.testing.assert_array_equal(moved.speeds[w], alone.speeds)
        np.testing.assert_array_equal(touched[w], alone.touched)


@pytest.mark.parametrize("over", [True, False], ids=["leader over the walls", "planned leader"])
def test_flocks_trained_on_the_course_as_one_batch_learn_what_each_learns_alone(over):
    config = SplitConfig.small()
    config = replace(config, flock=replace(config.flock, steps=80))
    course = replace(split_course(config), leader_over_walls=over)
    assert batchable(config.flock)
    seeds = [0, 4]
    batched = train_flock_seeds(config.flock, seeds, course=course)
    for seed, result in zip(seeds, batched, strict=True):
        alone = train_split(config, seed, course=course)
        np.testing.assert_array_equal(result.policy.weights_, alone.policy.weights_)
        np.testing.assert_array_equal(result.episode_rewards, alone.episode_rewards)
        np.testing.assert_array_equal(result.episode_td_errors, alone.episode_td_errors)


def test_straight_leaders_fly_as_one():
    config = SplitConfig()
    course = split_course(config)
    flock = config.flock
    a, b = (StraightPath(flock.leader, flock.world, course.maze) for _ in range(2))
    assert one_flight([a, b]) and not one_flight([a])
    other = replace(course.maze, goal=(course.maze.goal[0] - 2, course.maze.goal[1]))
    assert not one_flight([a, StraightPath(flock.leader, flock.world, other)])


def test_maze_runs_need_a_policy_each_that_does_not_learn(trained):
    maze = resolve_maze("test")
    with pytest.raises(BoidlabError, match="2 runs need as many policies"):
        evaluate_maze_runs(SMALL, maze, [FollowerRulesPolicy()], [(0, 0), (0, 1)])
    learner = make_maze_policy("q", SMALL, weights=trained)
    learner.learning = True
    with pytest.raises(BoidlabError, match="do not learn"):
        evaluate_maze_runs(SMALL, maze, [learner], [(0, 0)])
    assert evaluate_maze_runs(SMALL, maze, [], []) == []


def test_a_batch_takes_worlds_of_one_kind_and_follow_runs_need_a_policy_each():
    maze = resolve_maze("test")
    policy = FollowerRulesPolicy()
    setups = [maze_setup(SMALL, maze, policy, episode_stream(s, Purpose.EVAL, 0)) for s in (0, 1)]
    follow = FollowConfig(steps=10)
    other = follow_setup(follow, policy, episode_stream(0, Purpose.EVAL, 0))
    other.teams.append(other.teams[0])
    with pytest.raises(BoidlabError, match="same flock size, leader and teams"):
        fly_batch([setups[0], other], 5)
    with pytest.raises(BoidlabError, match="at least one setup"):
        fly_batch([], 5)
    with pytest.raises(BoidlabError, match="2 seeds need as many policies"):
        evaluate_follow_seeds(follow, [policy], [0, 1], 5)
    assert evaluate_follow_seeds(follow, [], [], 5) == []
