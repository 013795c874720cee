"""The fast path (compiled cell grid and kernels) against the NumPy reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from boidlab.core import backend
from boidlab.core.actions import ACTION_TURNS
from boidlab.core.world import WorldConfig, candidate_moves, make_state
from boidlab.features import get_feature_set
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
    with backend.use_reference():
        return fn()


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

    from boidlab.tasks.flock import FlockConfig, train_flock

    config = FlockConfig.small(episodes=2, steps=120)  # and a short crowd stage
    fast_result = train_flock(config, seed=3)
    with backend.use_reference():
        reference = train_flock(config, seed=3)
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


def rules(n: int = 1000, topological: int = 0):
    """The Reynolds flock, metric (0) or with each bird's nearest (at most n - 1)."""
    from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy

    return FlockRulesPolicy(FlockRulesConfig(topological=min(topological, n - 1)))


@pytest.mark.parametrize("topological", [0, 7])
@pytest.mark.parametrize("n", [5, 64, 2000])
@pytest.mark.parametrize("clustered", [False, True])
def test_compiled_reynolds_step_matches_the_reference(n, clustered, topological):
    rng = np.random.default_rng(7 * n + clustered)
    state = flock(n, rng, clustered)
    snap = Snapshot.of(state, WorldConfig())
    birds = np.arange(1, n)
    policy = rules(n, topological)
    fast_controls = policy.act(snap, birds, rng)
    ref_controls = reference(lambda: policy.act(snap, birds, rng))
    turn_gap = (fast_controls.turns - ref_controls.turns + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(turn_gap, 0.0, atol=1e-9)
    np.testing.assert_allclose(fast_controls.speed_changes, ref_controls.speed_changes, atol=1e-9)


@pytest.mark.parametrize("layout", ["lattice", "stray", "one_clump"])
def test_compiled_reynolds_controls_match_the_reference_on_awkward_grids(layout):
    """Birds exactly on cell borders (a lattice one radius apart), a stray bird so far
    off that the grid widens its cells, and a whole flock inside one cell; only some
    birds asked for."""
    from boidlab.policies.flock_rules import FlockRulesPolicy

    rng = np.random.default_rng(5)
    radius = WorldConfig().neighbour_radius
    if layout == "lattice":
        g = np.arange(12) * radius / 2
        pos = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    elif layout == "stray":
        pos = rng.uniform(0, 600, (400, 2))
        pos[7] = (1e6, -3e5)
    else:
        pos = rng.normal(0, 4, (300, 2))
    n = pos.shape[0]
    state = make_state(pos, rng.uniform(0, 360, n), rng.uniform(0, 3, n), [0] + [1] * (n - 1))
    snap = Snapshot.of(state, WorldConfig())
    birds = np.sort(rng.choice(np.arange(1, n), n // 3, replace=False))
    policy = FlockRulesPolicy()
    got = policy.act(snap, birds, rng)
    ref = reference(lambda: policy.act(snap, birds, rng))
    np.testing.assert_allclose((got.turns - ref.turns + 180.0) % 360.0 - 180.0, 0.0, atol=1e-9)
    np.testing.assert_allclose(got.speed_changes, ref.speed_changes, atol=1e-9)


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
    backend.reprobe()
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 300, (200, 2))
    with pytest.warns(RuntimeWarning, match="falls back to its NumPy reference"):
        i, j, _ = pairs_within(points, 30.0)
    expected = pairs_within(points, 30.0, method="tree")
    np.testing.assert_array_equal(i, expected[0])
    np.testing.assert_array_equal(j, expected[1])
    assert get_feature_set("flock-v1").fast is None  # features run in NumPy
    assert not backend.fast_path()
    monkeypatch.undo()
    backend.reprobe()
    assert backend.fast_path()  # numba back: the fast path again


@pytest.mark.parametrize("topological", [0, 7])
@pytest.mark.parametrize("n", [5, 64, 2000])
@pytest.mark.parametrize("clustered", [False, True])
def test_compiled_reynolds_world_step_matches_act_then_integrate(n, clustered, topological):
    rng = np.random.default_rng(11 * n + clustered)
    state = flock(n, rng, clustered)
    policy = rules(n, topological)
    moved = policy.step(state, WorldConfig(), leader_turn=5.0, leader_speed_change=0.1)
    ref = reference(lambda: policy.step(state, WorldConfig(), 5.0, 0.1))
    np.testing.assert_allclose(moved.positions, ref.positions, rtol=0, atol=1e-9)
    gap = (moved.headings - ref.headings + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(gap, 0.0, atol=1e-9)
    np.testing.assert_allclose(moved.speeds, ref.speeds, rtol=0, atol=1e-9)
    assert moved.headings[0] == pytest.approx((state.headings[0] + 5.0) % 360.0)


@pytest.mark.parametrize("topological", [0, 7])
def test_a_compiled_reynolds_run_is_the_same_bit_for_bit_on_one_or_two_threads(topological):
    import numba

    start = flock(3000, np.random.default_rng(4), clustered=True)
    policy = rules(3000, topological)
    finals = []
    threads = numba.get_num_threads()
    try:
        for k in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(k)
            state = start
            for _ in range(30):
                state = policy.step(state, WorldConfig())
            finals.append(state)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(finals[0].positions, finals[1].positions)
    assert np.array_equal(finals[0].headings, finals[1].headings)


@pytest.mark.parametrize("epsilon", [0.0, 0.3])
@pytest.mark.parametrize("clustered", [False, True])
def test_the_decision_kernel_learns_and_chooses_as_the_reference(epsilon, clustered):
    """Several learning steps of LinearQPolicy on flock-v1: the compiled decision (no
    (M, 91, 4) array; TD target with the old weights, choice with the new) takes the
    reference's actions and reaches its weights."""
    from boidlab.core.world import integrate

    rng = np.random.default_rng(21 + clustered)
    start = flock(400, rng, clustered)
    birds = np.arange(1, 400)
    world = WorldConfig()

    def run():
        policy = LinearQPolicy(get_feature_set("flock-v1"), W, epsilon=epsilon, learning=True)
        draws = np.random.default_rng(8)
        state, actions = start, []
        for step in range(6):
            controls = policy.act(Snapshot.of(state, world), birds, draws)
            actions.append(controls.actions)
            policy.observe(np.linspace(-1.0, 1.0, birds.size) * (step + 1) * 0.01)
            turns, dspeeds = np.zeros(state.n), np.zeros(state.n)
            turns[birds], dspeeds[birds] = controls.turns, controls.speed_changes
            state = integrate(state, turns, dspeeds, world.max_speed)
        return np.array(actions), policy.weights_, policy.n_updates_

    fast_actions, fast_w, fast_updates = run()
    ref_actions, ref_w, ref_updates = reference(run)
    np.testing.assert_array_equal(fast_actions, ref_actions)
    np.testing.assert_allclose(fast_w, ref_w, rtol=1e-12, atol=1e-9)
    assert fast_updates == ref_updates == 5 * birds.size


def test_the_decision_kernel_is_used_only_where_it_applies():
    from boidlab.features.base import with_bias

    assert LinearQPolicy(get_feature_set("flock-v1"), W)._fast_decide() is not None
    assert LinearQPolicy(with_bias(get_feature_set("flock-v1")), [*W, 0.0])._fast_decide() is None
    assert LinearQPolicy(get_feature_set("follow-v2"), np.zeros(3))._fast_decide() is None
    with backend.use_reference():
        assert LinearQPolicy(get_feature_set("flock-v1"), W)._fast_decide() is None


def test_flock_features_among_walls_match_the_reference():
    """flock-walls-v1 in the obstacle course (compiled flock part, walls in NumPy)."""
    from boidlab.tasks.split import CourseConfig, obstacle_course

    course = CourseConfig()
    maze = obstacle_course(course)
    rng = np.random.default_rng(3)
    n = 200
    pos = np.column_stack(
        [rng.uniform(850, 1150, n), rng.uniform(250, 550, n)]
    )  # around the obstacle
    state = make_state(pos, rng.uniform(0, 360, n), rng.uniform(0, 3, n), [0] + [1] * (n - 1))
    snap = Snapshot.of(state, WorldConfig(), maze)
    birds = np.arange(1, n)
    fs = get_feature_set("flock-walls-v1")
    phi = fs(snap, birds)
    ref = reference(lambda: fs(snap, birds))
    assert np.count_nonzero(ref[..., 4]) > 0  # some candidates are close to the obstacle
    np.testing.assert_allclose(phi, ref, rtol=0, atol=1e-9)


def _random_maze(rng, rows, cols, cell_size):
    from boidlab.core.maze import Maze

    walls = rng.random((rows, cols)) < 0.3
    walls[0, 0] = walls[-1, -1] = False
    return Maze(walls, (0, 0), (rows - 1, cols - 1), cell_size)


@pytest.mark.parametrize("reach", [5.0, 20.0, 35.5, 60.0])
def test_compiled_wall_sensing_is_the_reference_bit_for_bit(reach):
    """Points inside and outside the grid, on cell borders and corners, in walls."""
    from boidlab.mazes import resolve_maze

    rng = np.random.default_rng(int(reach))
    for maze in (resolve_maze("train"), _random_maze(rng, 13, 17, 7.5)):
        width, height = maze.size
        pts = rng.uniform([-40, -40], [width + 40, height + 40], (4000, 2))
        s = maze.cell_size
        pts[:1000] = np.round(pts[:1000] / s) * s  # corners
        pts[1000:1500, 0] = np.round(pts[1000:1500, 0] / s) * s  # vertical borders
        pts[1500:2000, 1] = np.round(pts[1500:2000, 1] / s) * s  # horizontal borders
        shaped = pts.reshape(40, 100, 2)
        dist, near = maze.nearest_wall(shaped, reach)
        ref_dist, ref_near = maze.nearest_wall_reference(shaped, reach)
        assert dist.shape == (40, 100) and near.shape == (40, 100, 2)
        assert np.isfinite(dist).any() and (dist == 0).any()
        assert np.isinf(dist).any() or reach > 5  # far from every wall, at short reach
        np.testing.assert_allclose(dist, ref_dist, rtol=0, atol=1e-12)  # here: the same bits
        np.testing.assert_allclose(near, ref_near, rtol=0, atol=1e-12)


def test_wall_sensing_falls_back_to_numpy_without_the_kernel(monkeypatch):
    from boidlab.core import compiled, walls
    from boidlab.mazes import resolve_maze

    def broken(*args):
        raise RuntimeError("no compiler")

    compiled.forget("walls")
    monkeypatch.setattr(walls, "_nearest_wall", broken)
    maze = resolve_maze("test")
    pts = np.random.default_rng(1).uniform(0, 400, (50, 2))
    try:
        with pytest.warns(RuntimeWarning, match="falls back to NumPy for wall sensing"):
            dist, _ = maze.nearest_wall(pts, 60.0)
        np.testing.assert_array_equal(dist, maze.nearest_wall_reference(pts, 60.0)[0])
        maze.nearest_wall(pts, 60.0)  # warned once: this call is silent
    finally:
        compiled.forget("walls")


@pytest.mark.parametrize("n", [2, 3, 6, 16, 300])
def test_compiled_reward_distances_are_the_reference_bit_for_bit(n):
    from boidlab.rewards import kernels
    from boidlab.tasks.flock import _centroid_and_leader_distances

    rng = np.random.default_rng(n)
    positions = rng.normal(500.0, 200.0, (n, 2))
    birds = np.arange(1, n)[::-1]
    got = kernels.centroid_and_leader_distances(positions, birds, 0)
    expected = _centroid_and_leader_distances(positions, birds)
    for a, b in zip(got, expected, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_flock_reward_is_the_same_with_the_fast_path_off():
    from boidlab.tasks.flock import FlockConfig, FlockTask

    rng = np.random.default_rng(7)
    task = FlockTask(FlockConfig())
    before = flock(40, rng)
    spread = before.positions * 4  # about one other bird within the too-close radius
    before = make_state(spread, before.headings, before.speeds, before.roles)
    moved = spread + rng.normal(0, 3, (40, 2))
    after = make_state(moved, before.headings, before.speeds, before.roles)
    birds = np.arange(1, 40)
    fast_rewards = task.reward(before, after, birds)
    reference_rewards = reference(lambda: task.reward(before, after, birds))
    np.testing.assert_array_equal(fast_rewards, reference_rewards)
    assert len(set(fast_rewards.tolist())) > 2  # crashes, and closer and farther birds


@pytest.mark.parametrize("predict", ["current", "extrapolate"])
@pytest.mark.parametrize("n", [2, 9, 300])
def test_compiled_follow_features_are_the_reference_bit_for_bit(n, predict):
    rng = np.random.default_rng(n)
    world = WorldConfig(predict_others=predict)
    state = flock(n, rng)
    state.positions[-1] = state.positions[0] + [0.3, -0.4]  # inside the minimum distance
    snap = Snapshot.of(state, world)
    birds = np.arange(1, n)[::-1]
    fs = get_feature_set("follow-v2")
    assert fs.fast is not None
    phi = fs(snap, birds)
    ref = reference(lambda: fs(snap, birds))
    assert (phi[..., 2] > 0).any()  # inside R
    assert (phi[..., 2] == 0).any() or n == 2  # and outside it
    np.testing.assert_allclose(phi, ref, rtol=0, atol=1e-12)  # on this machine: the same bits


@pytest.mark.parametrize("n", [2, 3, 6, 8, 20, 90])
def test_compiled_flock_v2_features_match_the_reference(n):
    """Up to 8 birds one kernel (all pairs, in the reference's order), the same bits here;
    above, the flock-v1 kernel (to rounding) and the reference's heading feature."""
    rng = np.random.default_rng(n)
    fs = get_feature_set("flock-v2")
    assert fs.fast is not None
    inside = 0
    for spread in (40.0, 150.0, 400.0):
        pos = rng.uniform(0, spread, (n, 2))
        state = make_state(pos, rng.uniform(0, 360, n), rng.uniform(0, 3, n), [0] + [1] * (n - 1))
        snap = Snapshot.of(state, WorldConfig())
        birds = np.arange(1, n)[::-1]
        phi = fs(snap, birds)
        ref = reference(lambda snap=snap, birds=birds: fs(snap, birds))
        if n <= 8:
            np.testing.assert_allclose(phi, ref, rtol=0, atol=1e-12)  # here: the same bits
        else:
            np.testing.assert_allclose(phi, ref, rtol=1e-9, atol=1e-9)
            np.testing.assert_array_equal(phi[..., 4], ref[..., 4])
        inside += int((phi[..., 0] > 0).sum())
    assert inside > 0  # some candidates come too close


@pytest.mark.parametrize("n", [2, 6, 20, 90])
def test_compiled_and_batched_flock_v3_features_match_the_reference(n):
    """flock-v3 is flock-v2 and the leader-heading change, on every path."""
    from boidlab.core.batch import FlockBatch

    rng = np.random.default_rng(n)
    fs = get_feature_set("flock-v3")
    assert fs.fast is not None and fs.batch is not None
    world = WorldConfig()
    pos = rng.uniform(0, 150.0, (3, n, 2))
    head, speed = rng.uniform(0, 360, (3, n)), rng.uniform(0, 3, (3, n))
    birds = np.arange(1, n)
    batch = FlockBatch(pos, head, speed)
    got = fs.batch(batch, pos + batch.velocities, birds, world, None)
    for w in range(3):
        snap = Snapshot.of(batch.world(w), world)
        ref = reference(lambda snap=snap: fs(snap, birds))
        np.testing.assert_allclose(fs(snap, birds), ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got[w], ref, rtol=1e-9, atol=1e-9)
        v2 = reference(lambda snap=snap: get_feature_set("flock-v2")(snap, birds))
        np.testing.assert_array_equal(ref[..., :5], v2)
    turned = ref[..., 5]
    straight = np.flatnonzero(np.isclose(ACTION_TURNS, 0.0))[0]
    np.testing.assert_allclose(turned[:, straight], 0.0, atol=1e-12)  # no turn, no change
    assert np.all(np.abs(turned) <= np.deg2rad(np.abs(ACTION_TURNS)).max() + 1e-12)


@pytest.mark.parametrize("n", [2, 3, 9, 40])
def test_compiled_and_batched_flock_v4_features_match_the_reference(n):
    """flock-v4 keeps flock-v3's crash, leader and leader-heading features and takes its
    neighbourhood topologically: batched gives what one world gives, bit for bit, and
    the features of its own kernels are the reference's to the bit."""
    from boidlab.core.batch import FlockBatch
    from boidlab.features.flock import NEAREST

    rng = np.random.default_rng(n)
    fs = get_feature_set("flock-v4")
    assert fs.fast is not None and fs.batch is not None
    world = WorldConfig()
    pos = rng.uniform(0, 300.0, (3, n, 2))
    head, speed = rng.uniform(0, 360, (3, n)), rng.uniform(0, 3, (3, n))
    birds = np.arange(1, n)
    batch = FlockBatch(pos, head, speed)
    got = fs.batch(batch, pos + batch.velocities, birds, world, None)
    for w in range(3):
        snap = Snapshot.of(batch.world(w), world)
        ref = reference(lambda snap=snap: fs(snap, birds))
        np.testing.assert_array_equal(got[w], fs(snap, birds))
        np.testing.assert_allclose(got[w], ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(got[w][..., 3:], ref[..., 3:])  # its own kernels: exact
        v3 = reference(lambda snap=snap: get_feature_set("flock-v3")(snap, birds))
        np.testing.assert_array_equal(ref[..., [0, 1, 2, 5]], v3[..., [0, 1, 2, 5]])
        # the neighbourhood: the NEAREST nearest birds, whoever they are
        k = min(NEAREST, n - 1)
        state = snap.state
        moves = candidate_moves(state, birds, world.max_speed).positions
        for i, b in enumerate(birds):
            d = np.linalg.norm(state.positions - state.positions[b], axis=1)
            d[b] = np.inf
            near = np.argsort(d, kind="stable")[:k]
            now = np.linalg.norm(state.positions[b] - state.positions[near].mean(axis=0))
            after = np.linalg.norm(moves[i] - snap.predicted[near].mean(axis=0), axis=-1)
            np.testing.assert_allclose(ref[i, :, 3], after - now, atol=1e-9)


@pytest.mark.parametrize("n", [2, 9, 40])
def test_flock_v5_is_flock_v4_and_the_leaders_closeness_on_every_path(n):
    """flock-v5's first six features are flock-v4's to the bit; the seventh is R_L / d to
    the leader's next place inside R_L (1.5 too-close radii), else 0; compiled, batched
    and the reference agree."""
    from boidlab.core.batch import FlockBatch
    from boidlab.features.flock import LEADER_MARGIN

    rng = np.random.default_rng(n)
    v4, v5 = get_feature_set("flock-v4"), get_feature_set("flock-v5")
    world = WorldConfig()
    pos = rng.uniform(0, 120.0, (3, n, 2))
    head, speed = rng.uniform(0, 360, (3, n)), rng.uniform(0, 3, (3, n))
    birds = np.arange(1, n)
    batch = FlockBatch(pos, head, speed)
    got = v5.batch(batch, pos + batch.velocities, birds, world, None)
    margin = LEADER_MARGIN * world.too_close_radius
    for w in range(3):
        snap = Snapshot.of(batch.world(w), world)
        ref = reference(lambda snap=snap: v5(snap, birds))
        np.testing.assert_array_equal(got[w], v5(snap, birds))
        np.testing.assert_array_equal(ref[..., :6], reference(lambda snap=snap: v4(snap, birds)))
        moves = candidate_moves(snap.state, birds, world.max_speed).positions
        d = np.linalg.norm(moves - snap.predicted[0], axis=-1)
        np.testing.assert_allclose(ref[..., 6], np.where(d < margin, margin / d, 0.0), rtol=1e-12)
        np.testing.assert_allclose(got[w], ref, rtol=1e-9, atol=1e-9)
    if n > 2:  # some actions end near the leader, some not
        assert (got[..., 6] > 0).any() and (got[..., 6] == 0).any()


@pytest.mark.parametrize("n", [2, 9, 40, 300])
def test_flock_v7_is_flock_v5_with_crash_features_to_the_others_moved_by_the_local_flow(n):
    """flock-v7's last five features are flock-v5's to the bit; crash-bird 1 and 2 are
    R / d to the two nearest others inside R, each other bird moved by the deciding
    bird's local flow (the step of its 15 nearest birds' centroid), not by its own
    velocity; compiled, batched and the reference agree, from 2 birds to 300."""
    from boidlab.core.batch import FlockBatch
    from boidlab.features.base import MIN_DISTANCE
    from boidlab.features.flock import FLOW_NEAREST

    rng = np.random.default_rng(n)
    v5, v7 = get_feature_set("flock-v5"), get_feature_set("flock-v7")
    world = WorldConfig()
    pos = rng.uniform(0, 4.0 * n + 60.0, (3, n, 2))
    head, speed = rng.uniform(0, 360, (3, n)), rng.uniform(0, 3, (3, n))
    birds = np.arange(1, n)
    batch = FlockBatch(pos, head, speed)
    got = v7.batch(batch, pos + batch.velocities, birds, world, None)
    radius = world.too_close_radius
    for w in range(3):
        snap = Snapshot.of(batch.world(w), world)
        ref = reference(lambda snap=snap: v7(snap, birds))
        np.testing.assert_array_equal(got[w], v7(snap, birds))
        np.testing.assert_array_equal(got[w][..., 2:], v5(snap, birds)[..., 2:])
        np.testing.assert_array_equal(
            ref[..., 2:], reference(lambda snap=snap: v5(snap, birds))[..., 2:]
        )
        np.testing.assert_allclose(got[w], ref, rtol=1e-9, atol=1e-9)
        state = snap.state
        moves = candidate_moves(state, birds, world.max_speed).positions
        for i, b in enumerate(birds):  # by hand: the flow, then every other bird moved by it
            d = np.linalg.norm(state.positions - state.positions[b], axis=1)
            d[b] = np.inf
            near = np.argsort(d, kind="stable")[: min(FLOW_NEAREST, n - 1)]
            flow = (snap.predicted[near] - state.positions[near]).mean(axis=0)
            others = np.delete(state.positions, b, axis=0) + flow
            gap = np.sort(np.linalg.norm(moves[i][:, None] - others[None], axis=-1), axis=1)
            gap = np.pad(gap, ((0, 0), (0, 2)), constant_values=np.inf)[:, :2]
            want = np.where(gap < radius, radius / np.maximum(gap, MIN_DISTANCE), 0.0)
            np.testing.assert_allclose(ref[i, :, :2], want, rtol=1e-9)
    crash = got[..., :2] > 0
    assert crash.any() and not crash.all()  # some actions end near another bird, some not
    own = v5.batch(batch, pos + batch.velocities, birds, world, None)[..., :2]
    # two birds: the other is the leader, its velocity the flow: flock-v5's prediction
    assert (got[..., :2] != own).any() == (n > 2)


def _three_worlds(n):
    """Three worlds of ``n`` random birds (bird 0 the leader) as one batch, the birds
    that decide, and each world's positions after its birds' own velocities."""
    from boidlab.core.batch import FlockBatch

    rng = np.random.default_rng(n)
    pos = rng.uniform(0, 4.0 * n + 60.0, (3, n, 2))
    head, speed = rng.uniform(0, 360, (3, n)), rng.uniform(0, 3, (3, n))
    batch = FlockBatch(pos, head, speed)
    return batch, np.arange(1, n), pos + batch.velocities


def _each_world_agrees(feature_set, batch, birds, world, got):
    """``got`` (the batched form of ``feature_set``) is, world by world, the compiled
    form to the bit and the reference to 1e-9."""
    for w in range(batch.shape[0]):
        snap = Snapshot.of(batch.world(w), world)
        np.testing.assert_array_equal(got[w], feature_set(snap, birds))
        np.testing.assert_allclose(
            got[w], reference(lambda snap=snap: feature_set(snap, birds)), rtol=1e-9, atol=1e-9
        )


@pytest.mark.parametrize("n", [2, 9, 40])
def test_flock_v8_is_flock_v7_with_its_closeness_features_soft(n):
    """flock-v8 is flock-v7 with crash-bird 1 and 2 and the leader's closeness each less
    1 inside its radius, 0 outside (R / d - 1: 0 at the radius, no jump); its other
    features are flock-v7's; compiled, batched and the reference agree."""
    v7, v8 = get_feature_set("flock-v7"), get_feature_set("flock-v8")
    assert v8.feature_names == v7.feature_names
    world = WorldConfig(too_close_factor=1.1)
    batch, birds, predicted = _three_worlds(n)
    got = v8.batch(batch, predicted, birds, world, None)
    hard = v7.batch(batch, predicted, birds, world, None)
    close = hard[..., [0, 1, 6]]
    assert ((close > 0) == (close >= 1)).all()  # R / d inside R: the jump from 0 to 1
    np.testing.assert_array_equal(got[..., [0, 1, 6]], np.where(close > 0, close - 1, 0))
    np.testing.assert_array_equal(got[..., 2:6], hard[..., 2:6])
    _each_world_agrees(v8, batch, birds, world, got)
    if n > 2:
        assert (close > 0).any() and (close == 0).any()


@pytest.mark.parametrize("n", [2, 9, 40])
def test_flock_v9_is_flock_v8_with_its_pull_to_the_leader_grown(n):
    """flock-v9 is flock-v8 with the change in distance to the leader times the square
    root of each bird's distance to the leader now, in too-close radii; its other
    features are flock-v8's; compiled, batched and the reference agree."""
    v8, v9 = get_feature_set("flock-v8"), get_feature_set("flock-v9")
    assert v9.feature_names == v8.feature_names
    assert v9.feature_names[2] == "leader_delta"
    world = WorldConfig(too_close_factor=1.05)
    batch, birds, predicted = _three_worlds(n)
    got = v9.batch(batch, predicted, birds, world, None)
    base = v8.batch(batch, predicted, birds, world, None)
    pos = batch.positions
    ahead = np.linalg.norm(pos[:, 1:] - pos[:, :1], axis=-1)  # each bird to the leader
    grown = base[..., 2] * np.sqrt(ahead / world.too_close_radius)[..., None]
    np.testing.assert_allclose(got[..., 2], grown, rtol=1e-12, atol=1e-12)
    assert (np.abs(got[..., 2]) > np.abs(base[..., 2]))[ahead > world.too_close_radius].all()
    np.testing.assert_array_equal(np.delete(got, 2, -1), np.delete(base, 2, -1))
    _each_world_agrees(v9, batch, birds, world, got)


@pytest.mark.parametrize("n", [1, 2, 5, 8, 9, 40, 300, 700])
@pytest.mark.parametrize("lattice", [False, True])
def test_the_compiled_neighbourhood_is_the_reference_bit_for_bit(n, lattice):
    """flock-v4's nearest neighbours, compiled: the same birds (ties to the lower index,
    as on a lattice, where many are equally far), the same sums, one world or a batch,
    from a scan of every bird or (700) through the grid of cells."""
    from boidlab.features import fast
    from boidlab.features.flock import NEAREST, nearest_indices, neighbourhood

    rng = np.random.default_rng(n)
    pos = rng.uniform(0.0, 300.0, (3, n, 2))
    if lattice:
        pos = np.round(pos / 60.0) * 60.0
    pred = pos + rng.normal(size=pos.shape)
    head = rng.uniform(0.0, 360.0, (3, n))
    birds = np.arange(n)[::-1][: max(n - 1, 0)]  # any order, not only 0..M-1
    batched = fast.nearest_neighbourhood(pos, pred, head, birds, NEAREST)
    for w in range(3):
        idx = nearest_indices(pos[w], birds)
        ref = neighbourhood(pos[w][idx], pred[w][idx], head[w][idx], np.ones(idx.shape, bool))
        alone = fast.nearest_neighbourhood(pos[w], pred[w], head[w], birds, NEAREST)
        for r, a, b in zip(ref, alone, batched, strict=True):
            np.testing.assert_array_equal(a, r)
            np.testing.assert_array_equal(b[w], r)


@pytest.mark.parametrize("layout", ["two flocks", "a line", "one place"])
def test_the_grid_finds_the_nearest_in_awkward_flocks(layout):
    """Through the grid of cells (from GRID_FROM birds), where cells are empty or full:
    two tight flocks far apart, birds in a line, every bird at one place."""
    from boidlab.features import fast
    from boidlab.features.flock import NEAREST, nearest_indices, neighbourhood

    rng = np.random.default_rng(7)
    n = fast.GRID_FROM + 88
    if layout == "two flocks":
        pos = rng.normal(0.0, 20.0, (n, 2)) + rng.choice([0.0, 9000.0], size=(n, 1))
    elif layout == "a line":
        pos = np.stack([rng.uniform(0.0, 1e4, n), np.full(n, 5.0)], axis=1)
    else:
        pos = np.full((n, 2), 3.0)
    pred, head = pos + 1.0, rng.uniform(0.0, 360.0, n)
    birds = np.arange(n)
    idx = nearest_indices(pos, birds)
    ref = neighbourhood(pos[idx], pred[idx], head[idx], np.ones(idx.shape, bool))
    for r, g in zip(ref, fast.nearest_neighbourhood(pos, pred, head, birds, NEAREST), strict=True):
        np.testing.assert_array_equal(g, r)


def test_nearest_indices_rank_ties_to_the_lower_index():
    from boidlab.features.flock import nearest_indices

    square = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [5.0, 5.0]])
    np.testing.assert_array_equal(nearest_indices(square, np.array([0]), k=3), [[1, 2, 3]])
    np.testing.assert_array_equal(nearest_indices(square, np.array([5]), k=1), [[1]])


def test_the_leader_heading_change_is_the_angle_closed_towards_the_leader():
    from boidlab.features.flock import leader_heading_change

    # 40 degrees off the leader's heading; turning 10 towards it closes 10, away opens 10
    got = leader_heading_change(np.array([50.0]), np.array([[40.0, 60.0, 50.0]]), 10.0)
    np.testing.assert_allclose(got, np.deg2rad([[-10.0, 10.0, 0.0]]))
    # across north: 350 and 10 are 20 apart
    got = leader_heading_change(np.array([350.0]), np.array([[0.0]]), 10.0)
    np.testing.assert_allclose(got, np.deg2rad([[-10.0]]))


# Places on a lattice of a quarter of the neighbour radius: birds exactly on cell
# borders and exactly at the radius from each other.
_QUARTER = WorldConfig().neighbour_radius / 4
_lattice = st.integers(min_value=-12, max_value=12).map(lambda v: v * _QUARTER)


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(2, 50), st.just(2)), elements=_lattice),
    st.integers(0, 2**32 - 1),
)
def test_the_reynolds_block_scan_misses_no_neighbour_on_cell_borders(points, seed):
    """The grid kernel (each cell's block of three runs) against the reference, birds on
    the cell borders and at the radius exactly."""
    from boidlab.policies.flock_rules import FlockRulesPolicy

    rng = np.random.default_rng(seed)
    n = points.shape[0]
    state = make_state(points, rng.uniform(0, 360, n), rng.uniform(0, 3, n), [0] + [1] * (n - 1))
    snap = Snapshot.of(state, WorldConfig(predict_others="current"))
    birds = np.arange(1, n)
    policy = FlockRulesPolicy()
    got = policy.act(snap, birds, rng)
    ref = reference(lambda: policy.act(snap, birds, rng))
    np.testing.assert_allclose((got.turns - ref.turns + 180.0) % 360.0 - 180.0, 0.0, atol=1e-9)
    np.testing.assert_allclose(got.speed_changes, ref.speed_changes, atol=1e-9)


def test_each_kernel_compiles_one_signature_whatever_the_views_it_is_given():
    """A read-only view (a broadcast, one bird's row) or a strided index array is a new
    type to numba, and would compile a kernel again: the wrappers hand every kernel the
    same types. One bird and many, one world and a batch, exact and sensed, a wall
    lookup over a broadcast: one signature each."""
    from boidlab.core.batch import FlockBatch
    from boidlab.core.maze import Maze
    from boidlab.core.walls import _nearest_wall
    from boidlab.features import fast
    from boidlab.policies.noisy import NoiseConfig, Sensor, perceived_flock_v5

    rng = np.random.default_rng(0)
    v5 = get_feature_set("flock-v5")
    world = WorldConfig()
    for n in (2, 9):  # one deciding bird (every per-bird row a contiguous view), then 8
        pos = rng.uniform(0, 120.0, (2, n, 2))
        batch = FlockBatch(pos, rng.uniform(0, 360, (2, n)), rng.uniform(0, 3, (2, n)))
        for birds in (np.arange(1, n), np.arange(n)[1::2]):  # the second strided
            v5.batch(batch, pos + batch.velocities, birds, world, None)
            snap = Snapshot.of(batch.world(0), world)
            v5(snap, birds)
            view = Sensor(NoiseConfig("gaussian", 0.25), 1).view(snap, birds)
            perceived_flock_v5(snap, birds, view)
    maze = Maze(np.zeros((4, 4), bool) | np.eye(4, dtype=bool), (0, 1), (1, 0), 20.0)
    maze.wall_distance(np.broadcast_to(np.array([30.0, 30.0]), (5, 2)), 60.0)
    maze.wall_distance(rng.uniform(0, 80.0, (5, 2)), 60.0)
    kernels = [fast._batch_flock_v4_local, fast._batch_sensed_neighbourhood, _nearest_wall]
    if fast._batch_flock_v4_local.signatures:  # numba runs here (not NUMBA_DISABLE_JIT)
        for kernel in kernels:
            assert len(kernel.signatures) == 1, kernel.py_func.__name__
