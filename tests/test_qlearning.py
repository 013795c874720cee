"""The TD update of equation (7), worked by hand, and epsilon-greedy choice."""

import numpy as np
import pytest

from boidlab.core.world import WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.policies import LinearQPolicy, QConfig
from boidlab.policies.qlearning import epsilon_greedy, td_update


def test_td_update_by_hand():
    # Q = 1*0.5 + 2*(-1) = -1.5; target = 5 + 0.75*3 = 7.25; delta = -8.75;
    # w <- w - 0.1 * (-8.75) * phi = [1.4375, 1.125].
    w, td = td_update(
        np.array([1.0, 2.0]),
        np.array([[0.5, -1.0]]),
        np.array([5.0]),
        np.array([3.0]),
        gamma=0.75,
        step_sizes=np.array([0.1]),
    )
    np.testing.assert_allclose(w, [1.4375, 1.125])
    np.testing.assert_allclose(td, [-8.75])


def test_policy_applies_equation_7_with_a_decaying_step():
    fs = get_feature_set("follow-v1")
    world = WorldConfig(predict_others="current")
    s0 = make_state([[100, 100], [60, 100]], [90, 90], [2, 2], [0, 1])
    s1 = make_state([[102, 100], [62, 100]], [90, 90], [2, 2], [0, 1])
    birds = np.array([1])
    w0 = np.array([-1.0, -10.0])
    policy = LinearQPolicy(fs, w0, epsilon=0.0, config=QConfig(gamma=0.75, eta0=0.1), learning=True)
    rng = np.random.default_rng(0)
    snap0, snap1 = Snapshot.of(s0, world), Snapshot.of(s1, world)
    a0 = policy.act(snap0, birds, rng).actions[0]
    phi0 = fs(snap0, birds)[0, a0]
    policy.observe(np.array([5.0]))
    policy.act(snap1, birds, rng)  # completes the first transition
    v1 = (fs(snap1, birds)[0] @ w0).max()
    expected = w0 - 0.1 / np.sqrt(1) * (phi0 @ w0 - (5.0 + 0.75 * v1)) * phi0
    np.testing.assert_allclose(policy.weights_, expected)
    assert policy.n_updates_ == 1


def test_greedy_picks_the_best_action_and_epsilon_one_is_uniform():
    q = np.zeros((1000, 91))
    q[:, 17] = 1.0
    rng = np.random.default_rng(1)
    assert np.all(epsilon_greedy(q, 0.0, rng) == 17)
    chosen = epsilon_greedy(q, 1.0, rng)
    assert len(np.unique(chosen)) > 80
    frac = np.mean(epsilon_greedy(q, 0.2, np.random.default_rng(2)) != 17)
    assert frac == pytest.approx(0.2 * 90 / 91, abs=0.04)


def test_weights_of_the_wrong_length_are_refused():
    with pytest.raises(ValueError, match="3 features"):
        LinearQPolicy(get_feature_set("follow-v2"), [1.0, 2.0])
