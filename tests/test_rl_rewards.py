"""The rewards standard RL cannot game: the follow band reward and the cohesive flock
reward (docs/envs.md)."""

import numpy as np
import pytest

from boidlab.core.batch import FlockBatch
from boidlab.core.errors import ConfigError
from boidlab.core.overrides import apply_overrides
from boidlab.core.world import Role, make_state
from boidlab.metrics.follow import FollowMetricsConfig
from boidlab.rewards import FlockReward, FollowReward
from boidlab.tasks.flock import FlockConfig, FlockTask
from boidlab.tasks.follow import FollowConfig, FollowTask

BAND = FollowMetricsConfig()
BANDED = FollowReward(kind="band")


def _loop(reward, path):
    d = np.asarray(path, dtype=np.float64)
    return reward(d[:-1], d[1:], 30.0, BAND)


def test_band_reward_makes_oscillation_worthless():
    # In small steps, out in large ones, back where it began: the paper's reward pays it.
    path = [60.0, 59.0, 58.0, 57.0, 56.0, 60.0] * 10
    assert FollowReward()(np.array(path[:-1]), np.array(path[1:]), 30.0).sum() > 0
    assert _loop(BANDED, path).sum() == pytest.approx(0.0, abs=1e-9)
    # Sitting in the band earns its pay every step; approaching it is paid by shaping.
    assert _loop(BANDED, [35.0] * 11).sum() == pytest.approx(10.0)
    assert _loop(BANDED, [100.0, 41.0]).sum() == pytest.approx(0.05 * 59)


def test_band_reward_charges_the_metrics_crash_distance():
    r = _loop(BANDED, [35.0, 28.0, 27.9, 30.0, 29.0])
    # 28.0 is in the band (the paper's 'within 28 and 40'); 27.9 is a crash; 30 the
    # paper reward's crash radius, but not the metrics'.
    np.testing.assert_allclose(r, [1.0, -2.0 - 0.05 * 0.1, 1.0 + 0.05 * 0.1, 1.0])
    authors = FollowMetricsConfig(ideal_min_inside=False)
    assert BANDED(np.array([35.0]), np.array([28.0]), 30.0, authors)[0] == 0.0


def test_band_reward_follows_the_configured_metrics_and_its_checks():
    config = apply_overrides(FollowConfig(), ["reward.kind=band", "metrics.ideal_max=60"], "x")
    task = FollowTask(config)
    state = make_state([[0.0, 0.0], [50.0, 0.0]], [0.0, 0.0], [2.0, 2.0], [Role.LEADER, 2])
    assert task.reward(state, state, np.array([1]))[0] == 1.0  # 50 is in [28, 60]
    with pytest.raises(ConfigError, match="kind"):
        FollowReward(kind="bands")
    with pytest.raises(ConfigError, match="discount"):
        FollowReward(kind="band", discount=0.0)
    with pytest.raises(ConfigError, match="band"):
        BANDED(np.array([1.0]), np.array([1.0]), 30.0)
    assert FollowConfig().reward.kind == "paper"  # reproduce keeps the paper's


COHESIVE = FlockReward(kind="cohesive")


def test_cohesive_reward_pays_staying_not_scattering_or_jittering():
    none = np.zeros(1, dtype=np.intp)

    def r(crashes, c0, c1, l0, l1):
        return COHESIVE(np.array([crashes]), *(np.array([x]) for x in (c0, c1, l0, l1)))[0]

    assert r(0, 50.0, 50.0, 100.0, 100.0) == 1.0  # in the flock, near the leader
    assert r(1, 50.0, 50.0, 100.0, 100.0) == -2.0  # crowded
    assert r(0, 200.0, 260.0, 300.0, 360.0) == pytest.approx(-0.05 * 120)  # scattering
    loop = [r(0, 200.0, 190.0, 300.0, 290.0), r(0, 190.0, 200.0, 290.0, 300.0)]
    assert sum(loop) == pytest.approx(0.0)
    # The paper's reward pays the same loop +7 - 1 and nothing for staying put.
    paper = FlockReward()
    there = paper(none, *(np.array([x]) for x in (200.0, 190.0, 300.0, 290.0)))
    back = paper(none, *(np.array([x]) for x in (190.0, 200.0, 290.0, 300.0)))
    assert there[0] + back[0] > 0
    with pytest.raises(ConfigError, match="together_radius"):
        FlockReward(kind="cohesive", together_radius=0.0)


def test_cohesive_reward_batched_equals_alone():
    rng = np.random.default_rng(3)
    n, b = 7, 4
    task = FlockTask(apply_overrides(FlockConfig(), ["reward.kind=cohesive"], "x"))
    roles = np.array([Role.LEADER] + [Role.LEARNER] * (n - 1), dtype=np.int8)

    def worlds(spread):
        states = [
            make_state(
                rng.normal(0, spread, (n, 2)), rng.uniform(0, 360, n), rng.uniform(0, 3, n), roles
            )
            for _ in range(b)
        ]
        return states, FlockBatch.stack(states, leader=0)

    before, bb = worlds(60.0)
    after, ab = worlds(60.0)
    birds = np.arange(1, n)
    batched = task.reward_batch(bb, ab, birds, None, roles)
    for w in range(b):
        np.testing.assert_array_equal(batched[w], task.reward(before[w], after[w], birds))
    assert np.unique(batched).size > 2
