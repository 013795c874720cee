"""A follower trained with the default settings beats a random one."""

import numpy as np
import pytest

from boidlab.tasks.follow import FollowConfig, evaluate_follow, make_policy, train_follow


@pytest.fixture(scope="module")
def trained():
    config = FollowConfig()
    return config, train_follow(config, seed=0)


@pytest.mark.slow  # the full default training
def test_learned_follower_keeps_the_ideal_distance_and_crashes_less_than_random(trained):
    config, result = trained
    learned = evaluate_follow(config, result.policy, seed=0, steps=2000)
    rand = evaluate_follow(config, make_policy("random", config), seed=0, steps=2000)
    ideal_q, ideal_r = learned.metrics["ideal_distance"].sum(), rand.metrics["ideal_distance"].sum()
    crash_q, crash_r = learned.metrics["crashes"].sum(), rand.metrics["crashes"].sum()
    assert ideal_q > 0.9 * 2000
    assert ideal_q > 10 * ideal_r
    assert crash_q < crash_r


@pytest.mark.slow  # the full default training
def test_learned_weights_have_the_expected_signs(trained):
    _, result = trained
    w = dict(zip(result.policy.feature_set.feature_names, result.policy.weights_, strict=True))
    assert w["leader_delta"] < 0  # closer is better
    assert w["too_close_inverse"] < 0  # too close is worse
    assert result.policy.n_updates_ == 40 * 400


def test_training_is_deterministic():
    config = FollowConfig(episodes=2, steps=100)
    a, b = train_follow(config, 5), train_follow(config, 5)
    assert np.array_equal(a.policy.weights_, b.policy.weights_)
    assert np.array_equal(a.episode_rewards, b.episode_rewards)
