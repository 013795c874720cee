"""Many worlds at once: a batch moves every world exactly as it would move alone."""

import numpy as np
import pytest

import boidlab.features.fast as features_fast
from boidlab.core import backend
from boidlab.core.batch import FlockBatch, integrate_batch
from boidlab.core.world import WorldConfig, integrate
from boidlab.features.base import Snapshot
from boidlab.policies import linear_kernels
from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy

WORLD = WorldConfig()


def random_batch(b, n, seed, spread=120.0):
    rng = np.random.default_rng(seed)
    return FlockBatch(
        rng.uniform(0, spread, (b, n, 2)),
        rng.uniform(0, 360, (b, n)),
        rng.uniform(0, 3, (b, n)),
    )


def test_integrate_batch_is_integrate_world_by_world():
    batch = random_batch(5, 7, 0)
    rng = np.random.default_rng(1)
    turns, dspeeds = rng.uniform(-45, 45, (5, 7)), rng.uniform(-0.3, 0.3, (5, 7))
    moved = integrate_batch(batch, turns, dspeeds, 3.0)
    for w in range(5):
        alone = integrate(batch.world(w), turns[w], dspeeds[w], 3.0)
        assert np.array_equal(moved.positions[w], alone.positions)
        assert np.array_equal(moved.headings[w], alone.headings)
        assert np.array_equal(moved.speeds[w], alone.speeds)


def rules(n: int, topological: int) -> FlockRulesPolicy:
    """The Reynolds flock, metric (0) or with each bird's nearest (at most n - 1)."""
    return FlockRulesPolicy(FlockRulesConfig(topological=min(topological, n - 1)))


@pytest.mark.parametrize("topological", [0, 7])
@pytest.mark.parametrize("n, spread", [(16, 120.0), (16, 40.0), (3, 60.0), (40, 300.0)])
def test_batched_rules_match_the_reference_in_every_world(n, spread, topological, reference_path):
    batch = random_batch(6, n, n, spread)
    policy = rules(n, topological)
    turns, dspeeds = policy.act_batch(batch, WORLD)
    assert np.all(turns[:, 0] == 0) and np.all(dspeeds[:, 0] == 0)  # the leader is not flocked
    birds = np.arange(1, n)
    reference_path()  # the NumPy reference
    for w in range(6):
        ref = policy.act(Snapshot.of(batch.world(w), WORLD), birds, np.random.default_rng(0))
        np.testing.assert_allclose(turns[w, 1:], ref.turns, atol=1e-9)
        np.testing.assert_allclose(dspeeds[w, 1:], ref.speed_changes, atol=1e-9)
    slow_turns, slow_dspeeds = policy.act_batch(batch, WORLD)  # the fallback, world by world
    np.testing.assert_allclose(slow_turns, turns, atol=1e-9)
    np.testing.assert_allclose(slow_dspeeds, dspeeds, atol=1e-9)


def test_a_batch_is_deterministic_with_one_or_two_threads():
    numba = pytest.importorskip("numba")
    batch = random_batch(64, 16, 3, 100.0)
    policy = FlockRulesPolicy()
    out = []
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        b = batch
        for _ in range(20):
            t, s = policy.act_batch(b, WORLD)
            b = integrate_batch(b, t, s, WORLD.max_speed)
        out.append(b.positions)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("topological", [0, 7])
@pytest.mark.parametrize("n, spread", [(16, 120.0), (3, 60.0), (40, 300.0)])
def test_a_batch_step_moves_every_world_as_the_reference_moves_it_alone(
    n, spread, topological, reference_path
):
    batch = random_batch(5, n, 7 + n, spread)
    policy = rules(n, topological)
    moved = batch
    for _ in range(3):
        moved = policy.step_batch(moved, WORLD)  # one compiled call per step
    reference_path()
    for w in range(5):
        alone = batch.world(w)
        for _ in range(3):
            alone = policy.step(alone, WORLD)  # the NumPy reference, world by world
        np.testing.assert_allclose(moved.positions[w], alone.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(moved.speeds[w], alone.speeds, rtol=0, atol=1e-9)


@pytest.mark.parametrize("topological", [0, 7])
def test_batch_steps_are_the_same_bit_for_bit_on_one_or_two_threads(topological):
    numba = pytest.importorskip("numba")
    batch = random_batch(64, 16, 5, 100.0)
    policy = rules(16, topological)
    out = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            b = batch
            for _ in range(20):
                b = policy.step_batch(b, WORLD)
            out.append(b.positions)
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("fast_path", [True, False])
def test_a_batch_step_with_leader_controls_moves_each_leader_as_told(fast_path, reference_path):
    if not fast_path:
        reference_path()
    batch = random_batch(4, 9, 11, 150.0)
    policy = FlockRulesPolicy()
    turns, dspeeds = np.array([10.0, -5.0, 0.0, 3.0]), np.array([0.1, -0.2, 0.0, 0.3])
    moved = policy.step_batch(batch, WORLD, turns, dspeeds)
    for w in range(4):
        alone = policy.step(batch.world(w), WORLD, turns[w], dspeeds[w])
        np.testing.assert_allclose(moved.positions[w], alone.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(moved.headings[w], alone.headings, rtol=0, atol=1e-9)


@pytest.mark.parametrize("n", [3, 16, 64, 65, 300])
def test_batch_metrics_are_each_worlds_metrics(n):
    from boidlab.metrics.flock import FLOCK_METRICS, flock_step_metrics_reference
    from boidlab.metrics.kernels import batch_flock_metrics, flock_metrics

    batch = random_batch(5, n, n, np.sqrt(n * 3000.0))
    got = batch_flock_metrics(batch.positions, batch.headings, 0, 30.0, 60.0)
    slow = reference_metrics(batch)
    is_leader = np.arange(n) == 0
    for w in range(5):
        ref = flock_step_metrics_reference(batch.positions[w], batch.headings[w], is_leader)
        expected = [ref[m] for m in FLOCK_METRICS]
        np.testing.assert_allclose(got[w], expected, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(slow[w], expected, rtol=0, atol=0)
        # and to the bit what the compiled metrics give the world alone
        alone = flock_metrics(batch.positions[w], batch.headings[w], is_leader, 30.0, 60.0)
        np.testing.assert_array_equal(got[w], alone)


def reference_metrics(batch):
    from boidlab.metrics.flock import batch_flock_metrics

    with backend.use_reference():  # world by world, in NumPy
        return batch_flock_metrics(batch.positions, batch.headings, 0, 30.0, 60.0)


def test_the_rules_flock_over_seeds_as_one_batch_is_each_seeds_evaluation():
    """Same starts, leaders and metrics as evaluate_flock, seed by seed (to rounding while
    the runs have not parted: chaos)."""
    from boidlab.metrics.flock import FLOCK_METRICS
    from boidlab.tasks.flock import FlockConfig, evaluate_flock, evaluate_rules_seeds

    config = FlockConfig()
    seeds = [0, 3, 4]
    batched, recorded = evaluate_rules_seeds(config, 16, seeds, 30, record_at=(0, 29))
    for k, seed in enumerate(seeds):
        policy = FlockRulesPolicy(config.rules)
        alone = evaluate_flock(config, policy, 16, seed, 30, record=True)
        for t in (0, 29):
            np.testing.assert_allclose(recorded[t][0][k], alone.positions[t], rtol=0, atol=1e-9)
            np.testing.assert_allclose(recorded[t][1][k], alone.headings[t], rtol=0, atol=1e-9)
        for m in FLOCK_METRICS:
            assert batched[m].shape == (3, 30)
            np.testing.assert_allclose(batched[m][k], alone.metrics[m], rtol=1e-9, atol=1e-9)


def _learned(weights, epsilon):
    from boidlab.features import get_feature_set
    from boidlab.policies import LinearQPolicy

    return LinearQPolicy(get_feature_set("flock-v1"), weights, epsilon=epsilon)


@pytest.mark.parametrize("epsilon", [0.0, 0.2])
@pytest.mark.parametrize("fast", [True, False])
def test_learned_flocks_over_seeds_as_one_batch_fly_as_each_seed_alone(
    epsilon, fast, reference_path
):
    """Each seed with its own weights: the batch (compiled, or world by world where the
    kernels are off) flies every seed bit for bit as evaluate_flock flies it, the explorers'
    draws included; the metrics agree to rounding (one kernel for all worlds)."""
    from boidlab.metrics.flock import FLOCK_METRICS
    from boidlab.tasks.flock import FlockConfig, evaluate_flock, evaluate_seeds

    if not fast:
        reference_path()
    config = FlockConfig()
    seeds = [2, 5, 7]
    rng = np.random.default_rng(9)
    weights = [np.array([-38.0, -28.0, -5.0, 1.0]) + rng.normal(0, 3, 4) for _ in seeds]
    policies = [_learned(w, epsilon) for w in weights]
    steps = 40
    batched, recorded = evaluate_seeds(config, policies, 16, seeds, steps, record_at=(0, steps - 1))
    for k, seed in enumerate(seeds):
        alone = evaluate_flock(config, _learned(weights[k], epsilon), 16, seed, steps, record=True)
        for t in (0, steps - 1):
            np.testing.assert_array_equal(recorded[t][0][k], alone.positions[t])
            np.testing.assert_array_equal(recorded[t][1][k], alone.headings[t])
        for m in FLOCK_METRICS:
            assert batched[m].shape == (3, steps)
            np.testing.assert_allclose(batched[m][k], alone.metrics[m], rtol=1e-12, atol=1e-12)


def test_a_batch_needs_one_policy_per_seed_that_does_not_learn():
    from boidlab.core.errors import BoidlabError
    from boidlab.tasks.flock import FlockConfig, evaluate_seeds

    with pytest.raises(BoidlabError, match="3 seeds need as many policies, got 2"):
        evaluate_seeds(FlockConfig(), [_learned(np.zeros(4), 0.0)] * 2, 16, [0, 1, 2], 5)
    learner = _learned(np.zeros(4), 0.0)
    learner.learning = True
    with pytest.raises(BoidlabError, match="policies that do not learn"):
        evaluate_seeds(FlockConfig(), [learner], 16, [0], 5)


@pytest.mark.parametrize("n, spread", [(16, 120.0), (64, 150.0), (200, 60.0)])
def test_batched_flock_v1_actions_are_each_worlds_decision(n, spread):
    """Per-world weights and explorers: the batch kernel takes, world by world, the action
    flock_v1_decide takes (random and crowded flocks)."""
    from boidlab.core.world import Role, make_state

    batch = random_batch(4, n, 11, spread)
    rng = np.random.default_rng(12)
    weights = rng.normal(0, 10, (4, 4))
    birds = np.arange(1, n)
    override = np.where(rng.random((4, n - 1)) < 0.3, rng.integers(0, 91, (4, n - 1)), -1)
    predicted = batch.positions + batch.velocities
    actions = linear_kernels.batch_flock_v1_actions(
        batch.positions,
        batch.headings,
        batch.speeds,
        predicted,
        birds,
        0,
        WORLD,
        weights,
        override,
    )
    for w in range(4):
        state = make_state(
            batch.positions[w], batch.headings[w], batch.speeds[w], [Role.LEADER] + [1] * (n - 1)
        )
        greedy, _, _, _ = linear_kernels.flock_v1_decide(
            Snapshot.of(state, WORLD), birds, weights[w], override[w]
        )
        np.testing.assert_array_equal(actions[w], np.where(override[w] >= 0, override[w], greedy))


@pytest.mark.parametrize(
    "noise", [("gaussian", 0.25), ("dropout", 0.5), ("delay", 3.0), ("fov", 180.0)]
)
def test_learned_flocks_under_noise_over_seeds_fly_as_each_seed_alone(noise, monkeypatch):
    """Each world's sensor draws from its own generator, as alone: bit for bit."""
    from boidlab.policies.noisy import NoiseConfig, NoisyPolicy
    from boidlab.tasks.flock import FlockConfig, evaluate_flock, evaluate_seeds

    calls = []
    batched_features = features_fast.batch_perceived_flock_v1
    monkeypatch.setattr(
        features_fast,
        "batch_perceived_flock_v1",
        lambda *a: calls.append(1) or batched_features(*a),
    )

    config = FlockConfig()
    seeds = [1, 4]

    def policies():
        w = np.array([-38.0, -28.0, -5.0, 1.0])
        return [NoisyPolicy(_learned(w, 0.1), NoiseConfig(*noise), s) for s in seeds]

    _, recorded = evaluate_seeds(config, policies(), 16, seeds, 25, record_at=(24,))
    assert len(calls) == 26  # one call a step for both worlds, one for the final state
    for k, (seed, policy) in enumerate(zip(seeds, policies(), strict=True)):
        alone = evaluate_flock(config, policy, 16, seed, 25, record=True)
        np.testing.assert_array_equal(recorded[24][0][k], alone.positions[24])
        np.testing.assert_array_equal(recorded[24][1][k], alone.headings[24])


def _every_feature_set():
    from boidlab.features import FEATURE_SETS

    return sorted([*FEATURE_SETS, *(name + "+bias" for name in FEATURE_SETS)])


@pytest.mark.parametrize("name", _every_feature_set())
@pytest.mark.parametrize("n", [3, 12])
def test_every_sets_batched_form_is_each_worlds_features_alone(name, n):
    """A set's batched form (what a batch of learners decides on) gives each world the
    very numbers the set gives that world alone."""
    from boidlab.core.world import FlockState, Role
    from boidlab.features import get_feature_set
    from boidlab.mazes import builtin_maze

    fs = get_feature_set(name)
    if fs.batched is None:
        pytest.skip(f"{name} declares no batched form (its learners batch world by world)")
    assert fs.batch is not None, f"{name}'s batched form is off on the fast path"
    maze = builtin_maze("train") if fs.name.startswith(("maze", "flock-walls")) else None
    batch = random_batch(4, n, n + len(name), spread=80.0 if n == 3 else 200.0)
    batch = FlockBatch(batch.positions + 100.0, batch.headings, batch.speeds, leader=0)
    birds = np.arange(1, n)
    predicted = batch.positions + batch.velocities
    phi = fs.batch(batch, predicted, birds, WORLD, maze)
    roles = np.array([Role.LEADER] + [Role.LEARNER] * (n - 1), dtype=np.int8)
    for w in range(4):
        state = batch.world(w, roles)
        assert isinstance(state, FlockState)
        alone = fs(Snapshot.of(state, WORLD, maze), birds)
        np.testing.assert_array_equal(phi[w], alone, err_msg=f"{name}, world {w}")


@pytest.mark.parametrize("fast", [True, False])
def test_rules_on_the_paper_actions_fly_the_nearest_of_the_91(fast, reference_path):
    """``paper_actions``: the rules' own turn and speed change, each rounded to the
    nearest of the learner's, in every path (one world, a batch, a step)."""
    from boidlab.core.actions import decode, nearest_actions

    if not fast:
        reference_path()
    batch = random_batch(4, 16, 3)
    free = FlockRulesPolicy()
    paper = FlockRulesPolicy(FlockRulesConfig(paper_actions=True))
    turns, dspeeds = free.act_batch(batch, WORLD)
    got_turns, got_dspeeds = paper.act_batch(batch, WORLD)
    birds = np.arange(1, 16)
    for w in range(4):
        want = nearest_actions(turns[w, birds], dspeeds[w, birds])
        alone = paper.act(Snapshot.of(batch.world(w), WORLD), birds, np.random.default_rng(0))
        np.testing.assert_array_equal(alone.actions, want)
        np.testing.assert_array_equal(alone.turns, decode(want)[0])
        np.testing.assert_array_equal(got_turns[w, birds], alone.turns)
        np.testing.assert_array_equal(got_dspeeds[w, birds], alone.speed_changes)
    assert not np.array_equal(got_turns, turns)  # the rounding did something
    moved = paper.step_batch(batch, WORLD)
    expected = integrate_batch(batch, got_turns, got_dspeeds, WORLD.max_speed)
    np.testing.assert_array_equal(moved.positions, expected.positions)
    np.testing.assert_array_equal(paper.step(batch.world(1), WORLD).positions, moved.positions[1])
