"""Determinism, leader paths, rewards and the rule-based follower."""

from dataclasses import replace

import numpy as np
import pytest

from boidlab.core.errors import ConfigError
from boidlab.core.leaders import LEADER_PATHS, LeaderConfig
from boidlab.rewards import FollowReward
from boidlab.tasks.follow import FollowConfig, evaluate_follow, make_policy

CONFIG = FollowConfig()


def run(policy_name, seed, path="random", steps=300, epsilon=0.0):
    config = replace(CONFIG, leader=replace(CONFIG.leader, path=path))
    policy = make_policy(policy_name, config)
    return evaluate_follow(config, policy, seed, steps, record=True)


@pytest.mark.parametrize("policy", ["rules", "random"])
def test_same_seed_same_trajectory_bit_for_bit(policy):
    a, b = run(policy, 7), run(policy, 7)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.headings, b.headings)
    assert np.array_equal(a.speeds, b.speeds)


def test_different_seeds_differ():
    assert not np.array_equal(run("random", 1).positions, run("random", 2).positions)


def test_the_leader_flight_depends_on_the_seed_only():
    a, b = run("rules", 3), run("random", 3)
    np.testing.assert_array_equal(a.positions[:, 0], b.positions[:, 0])


@pytest.mark.parametrize("path", sorted(LEADER_PATHS))
def test_leader_paths_keep_speed_and_stay_near_the_area(path):
    ep = run("rules", 0, path=path, steps=3000)
    leader = ep.positions[:, 0]
    np.testing.assert_allclose(ep.speeds[:, 0], 2.0)
    assert leader[:, 0].min() > -20 and leader[:, 0].max() < 1020
    assert leader[:, 1].min() > -20 and leader[:, 1].max() < 620
    turns = np.abs((np.diff(ep.headings[:, 0]) + 180) % 360 - 180)
    assert turns.max() <= 3.0 + 1e-9  # smooth: never more than max_turn a step


def test_unknown_leader_path_lists_the_valid_names():
    with pytest.raises(ConfigError, match="circle, line, random"):
        LeaderConfig(path="zigzag")


def test_follow_reward_cases():
    reward = FollowReward()
    before = np.array([40.0, 40.0, 31.0, 31.0])
    after = np.array([39.0, 41.0, 29.0, 40.0])
    np.testing.assert_allclose(reward(before, after, 30.0), [5, -1, -20, -1])
    summed = FollowReward(combine="sum")
    np.testing.assert_allclose(summed(before, after, 30.0), [5, -1, -15, -1])


def test_rules_follower_respects_the_learners_limits_and_follows():
    ep = run("rules", 0, steps=2000)
    follower_turns = np.abs((np.diff(ep.headings[:, 1]) + 180) % 360 - 180)
    assert follower_turns.max() <= 45 + 1e-9
    assert np.abs(np.diff(ep.speeds[:, 1])).max() <= 0.3 + 1e-9
    assert ep.speeds[:, 1].max() <= 3.0
    assert ep.metrics["ideal_distance"].mean() > 0.8


def test_bad_world_values_are_config_errors():
    from boidlab.core.world import WorldConfig

    for kwargs in ({"crash_radius": 0}, {"crash_radius": -3}, {"max_speed": 0}, {"width": -1}):
        with pytest.raises(ConfigError, match=next(iter(kwargs))):
            WorldConfig(**kwargs)
    with pytest.raises(ConfigError, match="predict_others"):
        WorldConfig(predict_others="psychic")
