"""The fast path (compiled cell grid and kernels) against the NumPy reference."""

import numpy as np
import pytest

from boidlab.core import neighbours
from boidlab.core.world import WorldConfig, make_state
from boidlab.features import fast, get_feature_set
from boidlab.features.base import Snapshot
from boidlab.policies import LinearQPolicy

W = np.array([-38.0, -28.0, -5.0, 1.2])


def flock(n, rng, clustered=False):
    if clustered:
        centres = rng.uniform(0, 400, (4, 2))
        pos = centres[rng.integers(0, 4, n)] + rng.normal(0, 12, (n, 2))
    else:
        pos = rng.uniform(0, np.sqrt(n * 283.0), (n, 2))
    return make_state(pos, rng.uniform(0, 360, n), rng.uniform(0, 3, n), [0] + [1] * (n - 1))


def reference(fn):
    previous = neighbours.DEFAULT_METHOD, fast.ENABLED
    neighbours.DEFAULT_METHOD, fast.ENABLED = "tree", False
    try:
        return fn()
    finally:
        neighbours.DEFAULT_METHOD, fast.ENABLED = previous


@pytest.mark.parametrize("n", [3, 16, 300, 3000])
@pytest.mark.parametrize("clustered", [False, True])
def test_compiled_flock_features_match_the_reference(n, clustered):
    rng = np.random.default_rng(n + clustered)
    snap = Snapshot.of(flock(n, rng, clustered), WorldConfig())
    birds = np.arange(1, n)
    fs = get_feature_set("flock-v1")
    assert fs.fast is not None
    phi = fs(snap, birds)
    ref = reference(lambda: fs(snap, birds))
    np.testing.assert_allclose(phi, ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal((phi @ W).argmax(axis=1), (ref @ W).argmax(axis=1))


def test_learning_through_the_fast_path_matches_the_reference():
    from dataclasses import replace

    from boidlab.experiments.flock import FlockConfig, train_flock

    config = replace(FlockConfig(), episodes=2, steps=120)
    config = replace(config, follow=replace(config.follow, episodes=2, steps=100))
    fast_result = train_flock(config, seed=3)
    previous = neighbours.DEFAULT_METHOD, fast.ENABLED
    neighbours.DEFAULT_METHOD, fast.ENABLED = "tree", False
    try:
        reference = train_flock(config, seed=3)
    finally:
        neighbours.DEFAULT_METHOD, fast.ENABLED = previous
    np.testing.assert_allclose(fast_result.policy.weights_, reference.policy.weights_, atol=1e-9)
    np.testing.assert_allclose(fast_result.episode_rewards, reference.episode_rewards)


def test_the_fast_path_is_deterministic():
    rng = np.random.default_rng(0)
    snap = Snapshot.of(flock(500, rng), WorldConfig())
    birds = np.arange(1, 500)
    policy = LinearQPolicy(get_feature_set("flock-v1"), W, epsilon=0.2)
    a = policy.act(snap, birds, np.random.default_rng(9)).actions
    b = policy.act(snap, birds, np.random.default_rng(9)).actions
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("n", [5, 64, 2000])
@pytest.mark.parametrize("clustered", [False, True])
def test_compiled_reynolds_step_matches_the_reference(n, clustered):
    from boidlab.policies.flock_rules import FlockRulesPolicy

    rng = np.random.default_rng(7 * n + clustered)
    state = flock(n, rng, clustered)
    snap = Snapshot.of(state, WorldConfig())
    birds = np.arange(1, n)
    policy = FlockRulesPolicy()
    fast_controls = policy.act(snap, birds, rng)
    ref_controls = reference(lambda: policy.act(snap, birds, rng))
    turn_gap = (fast_controls.turns - ref_controls.turns + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(turn_gap, 0.0, atol=1e-9)
    np.testing.assert_allclose(fast_controls.speed_changes, ref_controls.speed_changes, atol=1e-9)


def test_compiled_steps_give_the_same_answer_on_one_or_two_threads():
    import numba

    from boidlab.policies.flock_rules import FlockRulesPolicy

    rng = np.random.default_rng(5)
    snap = Snapshot.of(flock(3000, rng, clustered=True), WorldConfig())
    birds = np.arange(1, 3000)
    q_policy = LinearQPolicy(get_feature_set("flock-v1"), W)
    outputs = []
    threads = numba.get_num_threads()
    try:
        for k in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(k)
            rules = FlockRulesPolicy().act(snap, birds, rng)
            greedy = q_policy.act(snap, birds, np.random.default_rng(1)).actions
            outputs.append((rules.turns, rules.speed_changes, greedy))
    finally:
        numba.set_num_threads(threads)
    for a, b in zip(outputs[0], outputs[1], strict=True):
        np.testing.assert_array_equal(a, b)


def test_without_numba_everything_falls_back_to_the_reference_with_one_warning(monkeypatch):
    import sys

    import boidlab.core
    from boidlab.core.neighbours import pairs_within

    monkeypatch.setitem(sys.modules, "boidlab.core.cells", None)  # as if numba were missing
    monkeypatch.delattr(boidlab.core, "cells", raising=False)
    monkeypatch.setattr(neighbours, "_GRID", None)
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 300, (200, 2))
    with pytest.warns(RuntimeWarning, match="falls back to the k-d tree"):
        i, j, _ = pairs_within(points, 30.0)
    expected = pairs_within(points, 30.0, method="tree")
    np.testing.assert_array_equal(i, expected[0])
    np.testing.assert_array_equal(j, expected[1])
    assert get_feature_set("flock-v1").fast is None  # features run in NumPy
