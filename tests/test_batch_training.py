"""Training over seeds as one batch learns, seed by seed, what training alone learns."""

from dataclasses import replace

import numpy as np
import pytest

import boidlab.features.fast as features_fast
from boidlab.core.batch import FlockBatch
from boidlab.core.world import Role, WorldConfig, candidate_moves, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.io.memo import training_cache
from boidlab.metrics.follow import summarize_follow
from boidlab.policies import LinearQPolicy, linear_kernels
from boidlab.policies.noisy import NoiseConfig, NoisyPolicy
from boidlab.policies.qlearning import exploration_draws
from boidlab.rewards import kernels as reward_kernels
from boidlab.tasks.flock import (
    FlockConfig,
    FlockTask,
    flock_v3_config,
    flock_v4_config,
    flock_v5_config,
    flock_v6_config,
    train_flock,
)
from boidlab.tasks.follow import (
    FollowConfig,
    evaluate_follow,
    evaluate_follow_seeds,
    make_policy,
    train_follow,
)
from boidlab.training import batch as batch_training
from boidlab.training.batch import (
    batchable,
    batchable_follow,
    train_flock_seeds,
    train_follow_seeds,
    train_noisy_runs,
    train_noisy_seeds,
)
from conftest import assert_same_learning

SMALL = FlockConfig.small(episodes=3, steps=60, crowd_episodes=2)
WORLD = WorldConfig()


def assert_same_training(batched, alone):
    assert_same_learning(batched, alone)
    np.testing.assert_array_equal(batched.follower.weights, alone.follower.weights)
    np.testing.assert_array_equal(batched.follower_rewards, alone.follower_rewards)
    assert (batched.last_weights is None) == (alone.last_weights is None)
    if alone.last_weights is not None:  # the weights before the average
        np.testing.assert_array_equal(batched.last_weights, alone.last_weights)
    assert batched.policy.learning is False and batched.policy.epsilon == 0.0


@pytest.mark.parametrize(
    "config",
    [
        SMALL,
        replace(SMALL, crowd_episodes=0),
        replace(SMALL, crowd_size=4, crowd_epsilon=0.3),
        replace(SMALL, features="flock-v2"),
        replace(SMALL, features="flock-v2", episodes=1, crowd_size=12),
        flock_v3_config(episodes=3, steps=60, crowd_episodes=2, follow=SMALL.follow),
        flock_v4_config(episodes=2, steps=60, crowd_episodes=2, crowd_size=8, follow=SMALL.follow),
        flock_v5_config(episodes=2, steps=60, crowd_episodes=2, crowd_size=8, follow=SMALL.follow),
        flock_v6_config(episodes=2, steps=60, crowd_episodes=3, crowd_size=8, follow=SMALL.follow),
        replace(SMALL, crowd_size=7, crowd_learners="all"),
    ],
    ids=[
        "trio and crowd",
        "trio alone",
        "small crowd",
        "flock-v2",
        "flock-v2 crowd of 12",
        "flock-v3",
        "flock-v4",
        "flock-v5",
        "flock-v6 (its weights averaged)",
        "every bird learns",
    ],
)
def test_seeds_trained_as_one_batch_learn_what_each_learns_alone(config):
    seeds = [0, 3, 8]
    assert batchable(config)
    batched = train_flock_seeds(config, seeds)
    for seed, result in zip(seeds, batched, strict=True):
        assert_same_training(result, train_flock(config, seed))


@pytest.mark.parametrize(
    "config",
    [
        FollowConfig(episodes=3, steps=80),
        FollowConfig(episodes=2, steps=40, start_spread=30.0),
        FollowConfig(features="follow-v1", episodes=3, steps=80),
    ],
    ids=["follow-v2", "follow-v2 spread", "follow-v1"],
)
def test_followers_trained_as_one_batch_learn_what_each_learns_alone(config):
    seeds = [1, 2, 6]
    assert batchable_follow(config)
    for seed, result in zip(seeds, train_follow_seeds(config, seeds), strict=True):
        assert_same_learning(result, train_follow(config, seed))
    v1 = FollowConfig(features="follow-v1+bias", episodes=1, steps=30)
    assert batchable_follow(v1)  # every set with a batched form, its bias variant too
    for seed, result in zip((3, 4), train_follow_seeds(v1, [3, 4]), strict=True):
        assert_same_learning(result, train_follow(v1, seed))


@pytest.mark.parametrize("name", ["q", "q_v1", "rules", "random"])
def test_follow_runs_as_one_batch_are_the_runs_alone(name):
    config = FollowConfig(episodes=2, steps=60)
    features = "follow-v1" if name == "q_v1" else "follow-v2"
    trained = train_follow(replace(config, features=features), 0)
    weights = trained.weights_file(replace(config, features=features), 0)
    seeds = [0, 3, 7]
    policy_name = "q" if name.startswith("q") else name

    def policy():
        return make_policy(policy_name, config, weights=weights, epsilon=0.2)

    batched = evaluate_follow_seeds(config, [policy() for _ in seeds], seeds, 120, record=True)
    for k, seed in enumerate(seeds):
        alone = evaluate_follow(config, policy(), seed, 120, record=True)
        assert batched[k].total_reward == alone.total_reward
        for metric, values in alone.metrics.items():
            np.testing.assert_array_equal(batched[k].metrics[metric], values)
        assert summarize_follow(batched[k].metrics) == summarize_follow(alone.metrics)
        np.testing.assert_array_equal(batched[k].positions, alone.positions)
        np.testing.assert_array_equal(batched[k].start.positions, alone.start.positions)


def test_what_is_not_batched_here_is_trained_seed_by_seed(monkeypatch, reference_path):
    """A follower on follow-v1 batches through follow-v2's kernel (as each learns alone);
    on the reference path nothing batches, and the seeds train one by one."""
    v1 = replace(
        SMALL, episodes=1, crowd_episodes=1, follow=replace(SMALL.follow, features="follow-v1")
    )
    assert batchable(v1)
    for seed, result in zip([1, 2], train_flock_seeds(v1, [1, 2]), strict=True):
        assert_same_training(result, train_flock(v1, seed))
    reference_path()
    assert not batchable(SMALL)
    calls = []
    monkeypatch.setattr(batch_training, "_train_batch", lambda *a: calls.append(a))
    train_flock_seeds(replace(SMALL, episodes=1, crowd_episodes=0), [0, 1])
    assert calls == []


def test_a_batch_takes_what_the_reproduction_already_trained(tmp_path, monkeypatch):
    with training_cache(tmp_path / "cache"):
        first = train_flock(SMALL, 4)
        trained = []
        real = batch_training._train_batch

        def spy(config, seeds):
            trained.append(list(seeds))
            return real(config, seeds)

        monkeypatch.setattr(batch_training, "_train_batch", spy)
        results = train_flock_seeds(SMALL, [4, 5, 6])
        assert trained == [[5, 6]]
        assert_same_training(results[0], first)
        again = train_flock_seeds(SMALL, [5, 6])  # now shared: nothing trains
        assert trained == [[5, 6]]
        assert_same_training(again[0], results[1])


@pytest.mark.parametrize("epsilon", [0.0, 0.3, 1.0])
def test_one_birds_exploration_draws_are_the_size_one_draws(epsilon):
    quick, general = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(300):
        explore, uniform = exploration_draws(1, epsilon, quick)
        np.testing.assert_array_equal(explore, general.random(1) < epsilon)
        np.testing.assert_array_equal(uniform, general.integers(0, 91, size=1))
        assert explore.dtype == bool and uniform.shape == (1,)


def _worlds(b, n, seed, spread=90.0):
    rng = np.random.default_rng(seed)
    return FlockBatch(
        rng.uniform(0, spread, (b, n, 2)), rng.uniform(0, 360, (b, n)), rng.uniform(0, 3, (b, n))
    )


def _state(batch, w):
    n = batch.shape[1]
    return make_state(
        batch.positions[w],
        batch.headings[w],
        batch.speeds[w],
        [Role.LEADER] + [Role.LEARNER] * (n - 1),
    )


def test_batch_kernels_answer_each_world_as_alone():
    """Decisions with kept features and new weights, follow-v2, flock-v2 (all pairs and
    past them) and the rewards' terms."""
    batch = _worlds(5, 6, 0)
    rng = np.random.default_rng(1)
    birds = np.array([1, 3, 4])
    weights, new = rng.normal(0, 9, (5, 4)), rng.normal(0, 9, (5, 4))
    override = np.where(rng.random((5, 3)) < 0.4, rng.integers(0, 91, (5, 3)), -1)
    predicted = batch.positions + batch.velocities
    args = (batch.positions, batch.headings, batch.speeds, predicted, birds, 0, WORLD)
    greedy, chosen, best, kept = linear_kernels.batch_flock_v1_decide(
        *args, weights, override, keep=True
    )
    again = linear_kernels.batch_decide_again(kept, new, override)
    follow = features_fast.batch_follow_v2_features(*args)
    heading = features_fast.batch_flock_v2_features(*args)
    moved = _worlds(5, 6, 2)
    terms = reward_kernels.batch_flock_terms(
        batch.positions, moved.positions, birds, 0, WORLD.too_close_radius
    )
    task = FlockTask(FlockConfig())
    rewards = task.reward_batch(batch, moved, birds, None, np.zeros(6, np.int8))
    for w in range(5):
        snap = Snapshot.of(_state(batch, w), WORLD)
        g, c, b, k = linear_kernels.flock_v1_decide(snap, birds, weights[w], override[w], keep=True)
        for ours, theirs in zip((greedy, chosen, best, kept), (g, c, b, k), strict=True):
            np.testing.assert_array_equal(ours[w], theirs)
        alone_again = linear_kernels.decide_again(k, new[w], override[w])
        for ours, theirs in zip(again, alone_again, strict=True):
            np.testing.assert_array_equal(ours[w], theirs)
        np.testing.assert_array_equal(follow[w], features_fast.follow_v2_features(snap, birds))
        np.testing.assert_array_equal(heading[w], features_fast.flock_v2_features(snap, birds))
        alone = task.reward(_state(batch, w), _state(moved, w), birds)
        np.testing.assert_array_equal(rewards[w], alone)
        assert terms[0][w].dtype.kind == "i"
    for n, spread in ((9, 40.0), (40, 60.0), (120, 300.0)):  # past all pairs: the grid
        big = _worlds(3, n, 3, spread)
        many = np.arange(1, n)
        ahead = big.positions + big.velocities
        heading = features_fast.batch_flock_v2_features(
            big.positions, big.headings, big.speeds, ahead, many, 0, WORLD
        )
        for w in range(3):
            snap = Snapshot.of(_state(big, w), WORLD)
            np.testing.assert_array_equal(heading[w], features_fast.flock_v2_features(snap, many))
            reference = get_feature_set("flock-v2").compute(
                snap, many, candidate_moves(snap.state, many, WORLD.max_speed)
            )
            np.testing.assert_allclose(heading[w], reference, rtol=0, atol=1e-9)


NOISES = [
    NoiseConfig("gaussian", 0.25),
    NoiseConfig("dropout", 0.5),
    NoiseConfig("delay", 3.0),
    NoiseConfig("fov", 180.0),
    NoiseConfig("gaussian", 0.0),
]


@pytest.mark.parametrize(
    ("noise", "features"),
    [(n, "flock-v1") for n in NOISES]  # every model's sensing
    + [(n, "flock-v3") for n in NOISES[1:3]]  # the headings of birds hidden, and delayed
    + [(n, "flock-v4") for n in NOISES[1:4]]  # its sensed neighbourhood: who is seen, when
    + [(n, "flock-v5") for n in NOISES[:2]]  # and where each bird senses its leader
    + [(replace(n, track=True), "flock-v5") for n in NOISES[:3]]  # tracking, world by world
    + [(replace(NOISES[1], track=True), "flock-v6")]  # its weights averaged
    + [(NOISES[0], "flock-v7"), (replace(NOISES[2], track=True), "flock-v7")],  # sensed flow
    ids=lambda x: x if isinstance(x, str) else str(x),
)
def test_learners_under_noise_trained_as_one_batch_learn_what_each_learns_alone(noise, features):
    """Every world's sensor draws from its own generator, the copies' from theirs."""
    config = replace(SMALL, crowd_size=4, features=features)
    if features in ("flock-v6", "flock-v7"):
        config = replace(config, crowd_episodes=2, average_last=1.0)
    seeds = [0, 5]
    batched = train_noisy_seeds(config, noise, seeds)
    for seed, result in zip(seeds, batched, strict=True):
        learner = NoisyPolicy(
            LinearQPolicy(
                get_feature_set(features),
                epsilon=config.q.epsilon,
                config=config.q,
                learning=True,
            ),
            noise,
            seed,
        )
        assert_same_training(result, train_flock(config, seed, learner=learner))
        assert isinstance(result.policy, NoisyPolicy)


def test_noise_models_mixed_in_one_batch_learn_what_each_learns_alone():
    """Four models, a seed twice: each world senses through its own model (the delay
    keeps its own past), and its follower is trained once per seed."""
    config = replace(SMALL, crowd_size=4)
    runs = [
        (NoiseConfig("delay", 2.0), 3),
        (NoiseConfig("gaussian", 0.25), 0),
        (NoiseConfig("fov", 180.0), 3),
        (NoiseConfig("delay", 2.0), 5),
        (NoiseConfig("dropout", 0.5), 0),
        (NoiseConfig("dropout", 0.5, track=True), 0),  # a group of its own: it tracks
    ]
    mixed = train_noisy_runs(config, runs)
    for (noise, seed), result in zip(runs, mixed, strict=True):
        (alone,) = train_noisy_runs(config, [(noise, seed)])  # one run: trained alone
        assert_same_training(result, alone)
        assert result.policy.noise == noise


def test_seeds_are_shared_out_in_order_without_empty_shares():
    from boidlab.training.parallel import seed_shares

    assert seed_shares([4, 5, 6, 7, 8], 2) == [[4, 5, 6], [7, 8]]
    assert seed_shares([3], 2) == [[3]]
    assert seed_shares([1, 2], 1) == [[1, 2]]
    assert all(isinstance(s, int) for share in seed_shares(range(6), 4) for s in share)


def test_train_variants_in_batches_saves_what_seed_by_seed_saves(tmp_path):
    from boidlab.training.parallel import train_variants

    configs = {"a": replace(SMALL, crowd_episodes=0), "b": replace(SMALL, episodes=2)}
    seeds = [0, 1, 2]
    one, curves_one = train_variants(
        train_flock, configs, seeds, tmp_path / "one", workers=1, progress=False, desc=""
    )
    two, curves_two = train_variants(
        train_flock,
        configs,
        seeds,
        tmp_path / "two",
        workers=2,
        progress=False,
        desc="",
        train_seeds=train_flock_seeds,
    )
    assert one.keys() == two.keys()
    for key in one:
        np.testing.assert_array_equal(one[key].weights, two[key].weights)
        name, seed = key
        a = (tmp_path / "one" / f"{name}_seed{seed}.json").read_text()
        assert a == (tmp_path / "two" / f"{name}_seed{seed}.json").read_text()
    for name in configs:
        np.testing.assert_array_equal(curves_one[name], curves_two[name])


def test_train_variants_derives_a_learner_from_another_ones_training(tmp_path):
    """flock-v5 taken from flock-v6's training (unaveraged) saves what training it does."""
    from boidlab.tasks.flock import FlockTrainResult
    from boidlab.training.parallel import train_variants

    lengths = {
        "episodes": 2,
        "steps": 40,
        "crowd_episodes": 3,  # 2 averaged
        "crowd_size": 6,
        "follow": SMALL.follow,
    }
    six, five = flock_v6_config(**lengths), flock_v5_config(**lengths)
    kw = {"workers": 1, "progress": False, "desc": "", "train_seeds": train_flock_seeds}
    both, curves = train_variants(
        train_flock,
        {"six": six, "five": five},
        [0, 1],
        tmp_path / "both",
        derived={"five": ("six", FlockTrainResult.unaveraged)},
        **kw,
    )
    _, alone_curves = train_variants(train_flock, {"five": five}, [0, 1], tmp_path / "one", **kw)
    for seed in (0, 1):
        a = (tmp_path / "both" / f"five_seed{seed}.json").read_text()
        assert a == (tmp_path / "one" / f"five_seed{seed}.json").read_text()
        assert not np.array_equal(both[("six", seed)].weights, both[("five", seed)].weights)
    np.testing.assert_array_equal(curves["five"], alone_curves["five"])


def test_workers_start_clean_after_parallel_kernels_ran_here(reference_path):
    """A worker forked from a process whose compiled kernels had started their threads
    could die; workers now come from a clean server, with this process's switches."""
    from boidlab.training.parallel import run_jobs

    train_flock_seeds(replace(SMALL, episodes=1, crowd_episodes=0), [7, 8])  # threads up
    reference_path()
    results = run_jobs(_worker_switch, [(), ()], workers=2, progress=False)
    assert results == [False, False]


def _worker_switch():
    from boidlab.core import backend

    return backend.fast_enabled()
