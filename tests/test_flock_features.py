"""Flock features and reward for constructed states, worked out by hand."""

import numpy as np
import pytest

from boidlab.core.actions import action_index
from boidlab.core.world import WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.rewards import FlockReward

# Leader at (100, 100) east at 2; follower at (100, 120), at rest; learner at (80, 100)
# flying east at speed 2. Others taken where they are (predict_others=current).
STATE = make_state([[100, 100], [100, 120], [80, 100]], [90, 90, 90], [2, 0, 2], [0, 2, 1])
# The too-close radius is the paper's here: the crash radius of 30 (too_close_factor 1).
PAPER_WORLD = WorldConfig(predict_others="current", too_close_factor=1.0)


def test_two_birds_inside_the_crash_radius():
    snap = Snapshot.of(STATE, PAPER_WORLD)
    phi = get_feature_set("flock-v1")(snap, np.array([2]))[0]
    # Straight on at 2: the learner ends at (82, 100). Leader 18 away, follower
    # hypot(18, 20) = 26.907 away: both inside 30, in units of R = 30.
    d_f = np.hypot(18, 20)
    # Others' centroid (100, 110): before hypot(20, 10), after hypot(18, 10).
    expected = [30 / 18, 30 / d_f, 18 - 20, np.hypot(18, 10) - np.hypot(20, 10)]
    np.testing.assert_allclose(phi[action_index(0, 0)], expected)
    # Slowing to 1.7: ends at (81.7, 100); the follower is still the second bird.
    phi2 = phi[action_index(0, -0.3)]
    np.testing.assert_allclose(phi2[:2], [30 / 18.3, 30 / np.hypot(18.3, 20)])


def test_no_bird_inside_gives_zero_crash_features():
    far = make_state([[100, 100], [300, 300], [0, 100]], [90, 90, 90], [2, 0, 2], [0, 2, 1])
    snap = Snapshot.of(far, PAPER_WORLD)
    phi = get_feature_set("flock-v1")(snap, np.array([2]))[0]
    np.testing.assert_allclose(phi[:, :2], 0.0)


def test_only_one_bird_inside():
    one = make_state([[100, 100], [100, 300], [80, 100]], [90, 90, 90], [2, 0, 2], [0, 2, 1])
    snap = Snapshot.of(one, PAPER_WORLD)
    phi = get_feature_set("flock-v1")(snap, np.array([2]))[0, action_index(0, 0)]
    assert phi[0] == pytest.approx(30 / 18) and phi[1] == 0.0


def test_the_too_close_radius_widens_the_crash_features():
    # The learner at (58, 100) slows to 1.7 and ends 40.3 from the leader (the
    # follower is 200 away): outside R = 30, inside R = 1.5 * 30 = 45.
    fs = get_feature_set("flock-v1")
    stay = action_index(0, -0.3)
    wide = WorldConfig(predict_others="current", too_close_factor=1.5)
    state = make_state([[100, 100], [100, 300], [58, 100]], [90, 90, 90], [2, 0, 2], [0, 2, 1])
    phi = fs(Snapshot.of(state, wide), np.array([2]))[0, stay]
    assert phi[0] == pytest.approx(45 / 40.3) and phi[1] == 0.0
    assert fs(Snapshot.of(state, PAPER_WORLD), np.array([2]))[0, stay, 0] == 0.0


def test_a_too_close_factor_below_one_is_refused():
    from boidlab.core.errors import ConfigError

    with pytest.raises(ConfigError, match="too_close_factor"):
        WorldConfig(too_close_factor=0.5)


def test_the_penalty_factor_moves_the_crash_penalty_and_leaves_the_features():
    from boidlab.core.batch import FlockBatch
    from boidlab.core.errors import ConfigError
    from boidlab.core.overrides import apply_overrides
    from boidlab.tasks.flock import FlockConfig, FlockTask

    # Two learners 34 apart: inside the too-close radius (37.5), outside the crash radius.
    roles = np.array([0, 1, 1], dtype=np.int8)
    state = make_state([[0, 0], [200, 0], [234, 0]], [90, 90, 90], [2, 2, 2], roles)
    birds = np.array([1, 2])
    default = FlockConfig()
    narrow = apply_overrides(default, ["world.penalty_factor=1.0"], "test")
    assert default.world.penalty_radius == default.world.too_close_radius == 37.5
    assert narrow.world.penalty_radius == 30.0 and narrow.world.too_close_radius == 37.5
    for config, crashed in ((default, True), (narrow, False)):
        task = FlockTask(config)
        alone = task.reward(state, state, birds)
        batch = FlockBatch.stack([state])
        np.testing.assert_array_equal(task.reward_batch(batch, batch, birds, None, roles)[0], alone)
        assert bool((alone == config.reward.crash_one).all()) is crashed
    fs = get_feature_set("flock-v5")
    phi = fs(Snapshot.of(state, narrow.world), birds)
    np.testing.assert_array_equal(phi, fs(Snapshot.of(state, default.world), birds))
    assert (phi[:, :, 0] > 0).any()
    with pytest.raises(ConfigError, match="penalty_factor"):
        WorldConfig(penalty_factor=0.5)


def reward_of(reward, crashes, centroid, leader):
    """One bird's reward from its crash count and its (before, after) distances."""
    return reward(
        np.array([crashes]),
        np.array([centroid[0]], float),
        np.array([centroid[1]], float),
        np.array([leader[0]], float),
        np.array([leader[1]], float),
    )[0]


@pytest.mark.parametrize(
    "crashes, centroid, leader, expected",
    [
        (0, (50, 49), (40, 39), 2 + 5),  # closer to both
        (0, (50, 51), (40, 41), -1),  # farther from both
        (1, (50, 49), (40, 41), -20 + 2 - 1),  # one crash
        (2, (50, 51), (40, 39), -40 + 5),  # two crashes
        (5, (50, 50), (40, 40), -40 - 1),  # many crashes, same distances
    ],
)
def test_flock_reward_cases_summed_as_the_paper_writes(crashes, centroid, leader, expected):
    assert reward_of(FlockReward(combine="sum"), crashes, centroid, leader) == pytest.approx(
        expected
    )


@pytest.mark.parametrize(
    "crashes, centroid, leader, expected",
    [
        (0, (50, 49), (40, 39), 2 + 5),
        (0, (50, 51), (40, 41), -1),
        (1, (50, 49), (40, 39), -20),  # a crash replaces the other terms
        (2, (50, 51), (40, 41), -40),
    ],
)
def test_flock_reward_cases_exclusive(crashes, centroid, leader, expected):
    assert reward_of(FlockReward(), crashes, centroid, leader) == pytest.approx(expected)
