"""Feature values for constructed states, against values worked out by hand."""

import numpy as np
import pytest

from boidlab.core.actions import N_ACTIONS, action_index
from boidlab.core.world import WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot

# Leader at (100, 100) flying east at 2; follower 40 units west of it, also east at 2.
STATE = make_state([[100, 100], [60, 100]], [90, 90], [2, 2], [0, 1])
BIRDS = np.array([1])


def features(name, predict="current", state=STATE):
    snap = Snapshot.of(state, WorldConfig(predict_others=predict))
    phi = get_feature_set(name)(snap, BIRDS)
    assert phi.shape == (1, N_ACTIONS, get_feature_set(name).n_features)
    return phi[0]


def test_follow_v1_straight_on_and_speeding_up():
    phi = features("follow-v1")
    # Straight on at speed 2: 62 -> 38 from the leader; delta -2, not too close.
    np.testing.assert_allclose(phi[action_index(0, 0)], [-2.0, 0.0])
    np.testing.assert_allclose(phi[action_index(0, 0.3)], [-2.3, 0.0])
    np.testing.assert_allclose(phi[action_index(0, -0.3)], [-1.7, 0.0])


def test_follow_v1_turning_45_degrees():
    # Heading 135 at speed 2 moves by (sqrt 2, sqrt 2): distance sqrt(38.5858^2 + 1.4142^2).
    d = np.hypot(40 - np.sqrt(2), np.sqrt(2))
    np.testing.assert_allclose(features("follow-v1")[action_index(45, 0)], [d - 40, 0.0])
    np.testing.assert_allclose(features("follow-v1")[action_index(-45, 0)], [d - 40, 0.0])


def test_extrapolating_the_leader_moves_it_one_step():
    # The leader will be at (102, 100): flying straight on keeps the distance at 40.
    np.testing.assert_allclose(
        features("follow-v1", "extrapolate")[action_index(0, 0)], [0.0, 0.0], atol=1e-12
    )


def test_follow_v2_outside_and_inside_the_crash_radius():
    phi = features("follow-v2")
    np.testing.assert_allclose(phi[action_index(0, 0)], [-2.0, 30 / 38, 0.0])
    close = make_state([[100, 100], [80, 100]], [90, 90], [2, 2], [0, 1])
    phi = features("follow-v2", state=close)
    # 82 -> 18 from the leader: inside the radius of 30; inverse distances in units of R.
    np.testing.assert_allclose(phi[action_index(0, 0)], [-2.0, 30 / 18, 30 / 18])
    np.testing.assert_allclose(features("follow-v1", state=close)[action_index(0, 0)], [-2.0, 1.0])


def test_unknown_feature_set_lists_the_valid_ones():
    with pytest.raises(ValueError, match="follow-v1, follow-v2"):
        get_feature_set("follow-v9")


def test_features_for_many_birds_match_one_at_a_time():
    rng = np.random.default_rng(3)
    n = 50
    state = make_state(
        rng.uniform(0, 300, (n, 2)),
        rng.uniform(0, 360, n),
        rng.uniform(0, 3, n),
        [0] + [1] * (n - 1),
    )
    snap = Snapshot.of(state, WorldConfig())
    fs = get_feature_set("follow-v2")
    birds = np.arange(1, n)
    together = fs(snap, birds)
    for k, b in enumerate(birds[:5]):
        np.testing.assert_allclose(fs(snap, np.array([b]))[0], together[k])
