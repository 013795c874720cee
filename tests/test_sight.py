"""flock-sight-v4: the leader seen by line of sight, the way round where an obstacle hides it."""

import contextlib
from dataclasses import replace

import numpy as np
import pytest

from boidlab.core.batch import FlockBatch
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors, signed_turn, vector_headings, wrap_degrees
from boidlab.core.maze import Maze
from boidlab.core.world import Role, WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.features.sight import (
    FAN,
    NEAR_LOOKS,
    SIDE_SLACK,
    SIGHT,
    STEEPEST,
    TOUCH_FLOOR,
    WIDE_CLEARANCE_SHARE,
    WIDE_FAN,
    Look,
    _blocked,
    _way_by_side,
    closing,
    way_to_leader,
)
from boidlab.tasks.split import (
    BOIDLAB_LEARNERS,
    SplitConfig,
    obstacle_course,
    split_training_course,
)

CONFIG = SplitConfig()
OX, OY, R = CONFIG.course.obstacles[0]
MAZE = obstacle_course(CONFIG.course)
WORLD = WorldConfig()
SIGHTED = get_feature_set("flock-sight-v4")
WALLS = get_feature_set("flock-walls-v4")
DELTA, HEADING = (WALLS.feature_names.index(n) for n in ("leader_delta", "leader_heading_delta"))


def _snapshot(positions, headings, maze=MAZE):
    n = len(positions)
    state = make_state(positions, headings, [2.0] * n, [Role.LEADER] + [Role.RULES] * (n - 1))
    return Snapshot.of(state, WORLD, maze)


def test_a_bird_behind_the_obstacle_takes_the_way_round_on_the_side_it_leans_to():
    birds = np.array([[OX - R - 40.0, OY], [OX - R - 40.0, OY]])
    leader = np.array([OX + R + 100.0, OY])
    way = way_to_leader(MAZE, birds, leader, np.array([100.0, 80.0]))  # east, and either side
    assert way.hidden.all()
    turn = signed_turn(90.0, way.bearing)  # from the leader's bearing (east)
    assert 0 < turn[0] <= FAN and -FAN <= turn[1] < 0  # each on the side it leans to
    assert turn[0] == pytest.approx(-turn[1])  # the course is symmetric
    away = np.hypot(*(leader - birds[0]))
    assert np.allclose(np.hypot(*(way.point - birds).T), away)  # as far as the leader
    length = np.full(2, min(away, SIGHT))
    clear = _blocked(MAZE, birds, way.bearing[:, None], length, np.full(2, 15.0))
    assert not clear.any()  # the way's own line passes the obstacle
    nearer = _blocked(MAZE, birds, way.bearing[:, None] - np.sign(turn)[:, None] * 5.0,
                      length, np.full(2, 15.0))  # fmt: skip
    assert nearer.all()  # and it is the least turn that does


def test_in_the_open_and_with_no_way_seen_the_features_are_flock_walls_v4s_to_the_bit():
    rng = np.random.default_rng(3)
    n = 24
    positions = np.c_[rng.uniform(300, 700, n), rng.uniform(300, 500, n)]  # left of it
    positions[0] = [500.0, 400.0]  # the leader among them: in sight of every bird
    snap = _snapshot(positions, rng.uniform(-180, 180, n))
    birds = np.arange(1, n)
    assert not way_to_leader(
        MAZE, positions[birds], positions[0], snap.state.headings[birds]
    ).hidden.any()
    assert np.array_equal(SIGHTED(snap, birds), WALLS(snap, birds))
    # a bird boxed in, walls on every side ahead of it: no clear bearing, no way
    walls = np.ones((5, 5), dtype=bool)
    walls[2, 1:3] = True
    walls[2, 1] = False
    boxed = Maze(walls, (2, 1), (2, 1), 20.0)
    snap = _snapshot(np.array([[90.0, 50.0], [30.0, 50.0]]), np.array([90.0, 90.0]), boxed)
    assert not way_to_leader(boxed, snap.state.positions[1:], snap.state.positions[0],
                             snap.state.headings[1:]).hidden.any()  # fmt: skip
    assert np.array_equal(SIGHTED(snap, np.array([1])), WALLS(snap, np.array([1])))


def test_a_hidden_birds_leader_features_follow_the_way_and_nothing_else_changes():
    positions = np.array([[OX + R + 100.0, OY], [OX - R - 40.0, OY + 5.0], [OX - R - 90, OY]])
    snap = _snapshot(positions, np.array([90.0, 110.0, 90.0]))
    birds = np.array([1])
    seen, walls = SIGHTED(snap, birds), WALLS(snap, birds)
    others = [k for k in range(WALLS.n_features) if k not in (DELTA, HEADING)]
    assert np.array_equal(seen[..., others], walls[..., others])
    assert not np.array_equal(seen[..., DELTA], walls[..., DELTA])
    way = way_to_leader(MAZE, positions[1], positions[0], np.float64(110.0))
    # the action that gains most on the way point turns towards the way's bearing
    best = int(np.argmin(seen[0, :, DELTA]))
    assert seen[0, best, DELTA] < 0 and seen[0, best, HEADING] <= 0
    assert way.hidden and 0 < float(signed_turn(90.0, way.bearing)) <= FAN


@pytest.mark.parametrize("name", [n for n in BOIDLAB_LEARNERS if n.startswith("flock-sight-")])
def test_the_batched_form_is_each_worlds_own(name):
    sighted = get_feature_set(name)
    rng = np.random.default_rng(5)
    n = 20
    states, snaps = [], []
    for w in range(3):
        positions = np.c_[rng.uniform(820, 1180, n), rng.uniform(290, 510, n)]
        positions = np.where(MAZE.is_wall(positions)[:, None], [[800.0, 250.0 + 10 * w]], positions)
        positions[0] = [OX + R + 150.0, OY]
        snap = _snapshot(positions, rng.uniform(-180, 180, n))
        states.append(snap.state)
        snaps.append(snap)
    birds = np.arange(1, n)
    batch = FlockBatch.stack(states)
    predicted = np.stack([s.predicted for s in snaps])
    phi = sighted.batched(batch, predicted, birds, WORLD, MAZE)
    hidden = 0
    for w, snap in enumerate(snaps):
        assert np.array_equal(phi[w], sighted(snap, birds))
        hidden += way_to_leader(MAZE, snap.state.positions[birds], snap.state.positions[0],
                                snap.state.headings[birds]).hidden.sum()  # fmt: skip
    assert hidden > 5  # the test looks at hidden birds, not only seen ones


def test_flock_sight_v8_looks_all_the_way_round_off_an_obstacles_face():
    from boidlab.features.sight import (
        CLEARANCE_SHARE,
        MARGIN,
        WIDE_CLEARANCE_SHARE,
        WIDE_FAN,
        Look,
    )

    bird = np.array([[938.0, 352.0]])  # 2 from the disc's face, the leader beyond the disc
    leader = np.array([1400.0, 400.0])
    heading = np.array([90.0])
    bearing = vector_headings(leader - bird)
    margin = np.minimum(MARGIN, CLEARANCE_SHARE * MAZE.wall_distance(bird, MARGIN))
    assert _blocked(MAZE, bird, bearing[:, None], np.full(1, SIGHT), margin).all()
    assert not way_to_leader(MAZE, bird, leader, heading).hidden.any()  # none clear within 90
    wide = way_to_leader(MAZE, bird, leader, heading, Look(WIDE_FAN, WIDE_CLEARANCE_SHARE))
    assert wide.hidden.all() and abs(float(signed_turn(bearing, wide.bearing)[0])) > FAN
    # flock-sight-v7 keeps flock-walls-v7's leader features there; flock-sight-v8 takes the way
    snap = _snapshot(np.array([leader, bird[0]]), np.array([90.0, 90.0]))
    one = np.array([1])
    walls = get_feature_set("flock-walls-v7")(snap, one)
    assert np.array_equal(get_feature_set("flock-sight-v7")(snap, one), walls)
    v8 = get_feature_set("flock-sight-v8")(snap, one)
    names = get_feature_set("flock-walls-v7").feature_names
    delta, turn = names.index("leader_delta"), names.index("leader_heading_delta")
    others = [k for k in range(len(names)) if k not in (delta, turn)]
    assert not np.array_equal(v8[..., delta], walls[..., delta])
    assert np.array_equal(v8[..., others], walls[..., others])


V9 = Look(WIDE_FAN, WIDE_CLEARANCE_SHARE, TOUCH_FLOOR, near=True, by_side=True)
V10 = replace(V9, side_slack=SIDE_SLACK, steepest=STEEPEST)


def test_flock_sight_v9_parts_birds_to_their_own_sides_of_the_obstacle():
    # 16 units before the obstacle's face, either side of its axis, all heading north
    birds = np.array([[OX - R - 16.0, OY + dy] for dy in (-27.0, -8.0, 8.0, 27.0)])
    leader = np.array([OX + 1150.0, OY])
    headings = np.zeros(4)  # north: flock-sight-v8 sends every one the same way
    v8 = way_to_leader(MAZE, birds, leader, headings, Look(WIDE_FAN, WIDE_CLEARANCE_SHARE))
    v9 = way_to_leader(MAZE, birds, leader, headings, V9)
    assert v8.hidden.all() and v9.hidden.all()
    assert (np.abs(signed_turn(v8.bearing, 0.0)) < 5.0).all()  # all north: two cross the axis
    south = v9.point[:, 1] > OY  # y grows downwards: south of the axis is y > OY
    assert np.array_equal(south, birds[:, 1] > OY)  # each round its own side
    centroid, seen = MAZE.wall_centroid(birds, SIGHT)
    assert seen.all() and np.allclose(centroid[:, 0], OX, atol=10.0)


def test_flock_sight_v9_takes_a_way_off_the_face_it_is_stopped_on_and_not_past_a_corner():
    # 0.2 off the face, as the walls leave a bird they stop; the leader beyond the disc
    stopped, leader, north = np.array([[OX - R - 0.2, OY + 5.0]]), np.array([1300.0, OY]), 0.0
    wide = Look(WIDE_FAN, WIDE_CLEARANCE_SHARE)
    floored = Look(WIDE_FAN, WIDE_CLEARANCE_SHARE, TOUCH_FLOOR)
    ahead = np.c_[[5.0, 10.0, 15.0]]
    for look, leaves in ((wide, False), (floored, True)):
        way = way_to_leader(MAZE, stopped, leader, np.array([north]), look)
        assert way.hidden.all()
        along = MAZE.wall_distance(stopped + ahead * heading_vectors(way.bearing), 15.0)
        assert (along.min() > TOUCH_FLOOR) == leaves  # flock-sight-v8's grazes the face
    # along the face, a line that dips towards a corner of its steps within 5 units
    bird, bearing, length, margin = np.array([[938.0, 460.0]]), 137.0, np.full(1, 40.0), 1.6
    dips = MAZE.wall_distance(bird + np.c_[[1.0, 5.0]] * heading_vectors(bearing), 15.0)
    assert dips[0] < margin < dips[1]
    lines = np.array([[bearing]])
    assert not _blocked(MAZE, bird, lines, length, np.array([margin]), Look().looks()).any()
    assert _blocked(MAZE, bird, lines, length, np.array([margin]), V9.looks()).all()


def test_flock_sight_v10_keeps_to_its_own_side_when_the_line_along_the_face_tilts_into_it():
    # just south of the axis, just outside the wall radius of the face; the leader far
    # east and a little north, so the line along the face southwards (90 degrees from the
    # leader's bearing) tilts towards the face and is blocked, the northern one is clear
    bird, leader = np.array([[OX - R - 15.02, OY + 26.8]]), np.array([2150.0, 410.0])
    assert MAZE.wall_distance(bird, 20.0)[0] > 15.0
    for heading in (0.0, 180.0):  # whichever way it faces
        v9 = way_to_leader(MAZE, bird, leader, np.array([heading]), V9)
        v10 = way_to_leader(MAZE, bird, leader, np.array([heading]), V10)
        assert v9.hidden.all() and v10.hidden.all()
        assert v9.point[0, 1] < OY < v10.point[0, 1]  # flock-sight-v9 crosses the axis
        turn9, turn10 = (abs(float(signed_turn(90.0, w.bearing[0]))) for w in (v9, v10))
        assert turn10 - turn9 <= SIDE_SLACK  # the other side turns less, by no more than that


def test_flock_sight_v10_never_takes_a_way_that_closes_on_the_wall_it_is_near():
    # stopped 3.7 units before a step of the face, the leader beyond the disc: flock-sight-v9's
    # way runs into the step's corner, every move along it nearer the wall
    bird, leader, heading = np.array([[936.26, 341.46]]), np.array([[2150.0, 410.0]]), 24.0
    clearance = MAZE.wall_distance(bird, 15.0)[0]
    looks = np.array(NEAR_LOOKS)[:, None]
    for look, closes in ((V9, True), (V10, False)):
        way = way_to_leader(MAZE, bird, leader, np.array([heading]), look)
        assert way.hidden.all()
        along = MAZE.wall_distance(bird + looks * heading_vectors(way.bearing), 15.0)
        steep = along < clearance - looks[:, 0] * np.tan(np.deg2rad(STEEPEST))
        assert steep.any() == closes
    # the lines it refuses are those, and only for a bird within the wall radius
    lines = np.array([[0.0, 24.0, 90.0, 270.0]])
    length = np.full(1, SIGHT)
    assert np.array_equal(
        closing(MAZE, bird, lines, length, STEEPEST), [[False, True, True, False]]
    )
    free = np.array([[OX - R - 40.0, OY]])
    assert not closing(MAZE, free, lines, length, STEEPEST).any()


def test_the_search_by_side_at_no_slack_is_the_interleaved_search():
    """With no slack and no limit on closing, searching each side on its own finds the
    bearing the interleaved search (+5, -5, +10, ...) finds, for every hidden bird."""
    rng = np.random.default_rng(11)
    n = 400
    birds = np.column_stack([OX + rng.uniform(-2 * R, 0, n), OY + rng.uniform(-R, R, n)])
    birds = birds[~MAZE.is_wall(birds)]
    leader = np.array([OX + 3 * R, OY])
    headings = rng.uniform(0, 360, len(birds))
    way = way_to_leader(MAZE, birds, leader, headings, V9)
    h = np.flatnonzero(way.hidden)
    assert h.size > 50
    bearing = vector_headings(leader - birds[h])
    lean = np.where(signed_turn(bearing, headings[h]) < 0, -1.0, 1.0)
    from boidlab.features.sight import FAN_STEP, MARGIN, obstacle_lean

    lean = obstacle_lean(MAZE, birds[h], bearing, lean)
    turns = np.arange(FAN_STEP, WIDE_FAN + FAN_STEP / 2, FAN_STEP)
    length = np.minimum(np.hypot(*(leader - birds[h]).T), SIGHT)
    margin = np.maximum(
        np.minimum(MARGIN, V9.share * MAZE.wall_distance(birds[h], MARGIN)), V9.floor
    )
    found, seen = _way_by_side(MAZE, birds[h], bearing, lean, turns, length, margin, V9)
    assert seen.all()
    np.testing.assert_array_equal(found, way.bearing[h])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_flock_sight_v10s_search_by_side_is_every_line_walked_and_the_rule_applied(compiled):
    """The second side is searched only over the turns by which it could still win, and
    the steep lines are passed over: the same way as walking every line of both sides
    and applying the rule (the first side's least clear turn, unless the other's is more
    than the slack less), for birds near the face and farther off."""
    from boidlab.core import backend
    from boidlab.features.sight import FAN_STEP, MARGIN, blocked_reference

    rng = np.random.default_rng(5)
    n = 500
    angle = rng.uniform(100, 260, n)  # round the west face, some within the wall radius
    reach = R + rng.uniform(2, 40, n)
    birds = np.column_stack([OX, OY]) + reach[:, None] * heading_vectors(angle)
    leader = np.array([OX + 3 * R, OY + 20.0])
    bearing = vector_headings(leader - birds)
    lean = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    turns = np.arange(FAN_STEP, WIDE_FAN + FAN_STEP / 2, FAN_STEP)
    length = np.minimum(np.hypot(*(leader - birds).T), SIGHT)
    clearance = MAZE.wall_distance(birds, MARGIN)
    margin = np.maximum(np.minimum(MARGIN, V10.share * clearance), V10.floor)
    with backend.use_reference() if not compiled else contextlib.nullcontext():
        found, seen = _way_by_side(
            MAZE, birds, bearing, lean, turns, length, margin, V10, clearance
        )
    firsts, tried = [], []
    for side in (lean, -lean):
        lines = wrap_degrees(bearing[:, None] + side[:, None] * turns)
        clear = ~blocked_reference(MAZE, birds, lines, length, margin, V10.looks())
        clear &= ~closing(MAZE, birds, lines, length, STEEPEST, clearance)
        firsts.append(np.where(clear.any(1), np.argmax(clear, 1), -1))
        tried.append(lines)
    (own, other), rows = firsts, np.arange(n)
    own_turn = np.where(own >= 0, turns[own], np.inf)
    other_turn = np.where(other >= 0, turns[other], np.inf)
    keep = (own >= 0) & (own_turn <= other_turn + SIDE_SLACK)
    expected = np.where(keep, tried[0][rows, own], tried[1][rows, other])
    np.testing.assert_array_equal(seen, (own >= 0) | (other >= 0))
    np.testing.assert_array_equal(found[seen], expected[seen])
    assert (keep & (other >= 0) & (other_turn < own_turn)).any()  # the slack kept a side
    assert (~keep & seen).any() and np.isfinite(clearance).any()


def test_wall_centroid_is_the_mean_of_the_wall_cells_within_reach():
    walls = np.zeros((5, 5), dtype=bool)
    walls[1, 3] = walls[3, 3] = True
    maze = Maze(walls, (2, 0), (2, 1), 10.0)
    centroid, seen = maze.wall_centroid(np.array([[25.0, 25.0], [15.0, 25.0]]), 15.0)
    assert seen[0] and np.allclose(centroid[0], [35.0, 25.0])  # (35, 15) and (35, 35)
    assert not seen[1] and np.array_equal(centroid[1], [15.0, 25.0])  # none within 15
    edge, seen = maze.wall_centroid(np.array([[5.0, 5.0]]), 10.0)
    assert seen[0] and np.allclose(edge[0], [0.0, 0.0])  # (-5, 5) and (5, -5): outside is wall


def test_the_training_leader_can_go_round_and_a_bad_choice_is_refused():
    assert split_training_course(CONFIG).leader_over_walls  # as the runs: over
    assert not split_training_course(SplitConfig(training_leader="round")).leader_over_walls
    assert split_training_course(
        SplitConfig(leader_over_obstacles=False, training_leader="over")
    ).leader_over_walls
    with pytest.raises(
        ConfigError, match=r"split\.training_leader must be one of as-run, over, round"
    ):
        SplitConfig(training_leader="under")


def test_train_split_takes_boidlabs_learners_with_their_recipes():
    from boidlab.tasks.split import SPEC, with_learner

    sight = SPEC.base_config("flock-sight-v4")
    walls = SPEC.base_config("flock-walls-v4")
    assert sight.flock.features == "flock-sight-v4" and sight.training_leader == "round"
    assert walls.flock.features == "flock-walls-v4" and walls.training_leader == "as-run"
    assert sight.flock.crowd_size == walls.flock.crowd_size == 32  # flock-v4's recipe
    seven = SPEC.base_config("flock-sight-v7")  # flock-v7's recipe: its weights averaged
    assert seven.training_leader == "round" and seven.flock.average_last == 0.5
    assert seven.flock.features == "flock-sight-v7" and seven.flock.crowd_size == 32
    v7 = get_feature_set("flock-v7").feature_names
    assert get_feature_set("flock-sight-v7").feature_names == (*v7, "wall_close_inverse")
    eight = SPEC.base_config("flock-sight-v8")  # the same, its crash penalty narrower
    assert eight.flock.world.penalty_factor == 1.1 and eight.flock.world.too_close_factor == 1.25
    assert (
        eight.flock == replace(seven.flock, features="flock-sight-v8", world=eight.flock.world)
        and eight.training_leader == "round"
    )
    assert get_feature_set("flock-sight-v8").feature_names == (*v7, "wall_close_inverse")
    nine = SPEC.base_config("flock-sight-v9")  # flock-sight-v8's recipe, another look
    assert nine.flock == replace(eight.flock, features="flock-sight-v9")
    assert nine.training_leader == "round"
    assert get_feature_set("flock-sight-v9").feature_names == (*v7, "wall_close_inverse")
    ten = SPEC.base_config("flock-sight-v10")  # and again
    assert ten.flock == replace(eight.flock, features="flock-sight-v10")
    assert ten.training_leader == "round"
    assert get_feature_set("flock-sight-v10").feature_names == (*v7, "wall_close_inverse")
    eleven = SPEC.base_config("flock-sight-v11")  # flock-v8's recipe: one radius, 1.1
    assert eleven.flock.world.too_close_factor == 1.1 and eleven.flock.world.penalty_factor == 0
    assert eleven.flock == replace(
        SPEC.base_config("flock-sight-v7").flock,
        features="flock-sight-v11",
        world=eleven.flock.world,
    )
    assert eleven.training_leader == "round"
    assert get_feature_set("flock-sight-v11").feature_names == (*v7, "wall_close_inverse")
    assert SPEC.base_config("flock-walls-v1") == SplitConfig()  # the paper's: the defaults
    with pytest.raises(ConfigError, match=r"split\.learner must be one of"):
        with_learner(CONFIG, "flock-v4")


@pytest.mark.parametrize("near", [False, True])
def test_the_compiled_line_of_sight_is_the_references_look_for_look(near):
    """Lines from anywhere on the course (inside the walls' and the obstacle's margin too),
    every bearing, short and long, with and without the near looks: each line left at its
    first blocked look gives the answer of all its looks."""
    from boidlab.core import walls
    from boidlab.features.sight import blocked_reference

    if not walls.usable():
        pytest.skip("numba does not compile here")
    rng = np.random.default_rng(5)
    width, height = MAZE.size
    m, k = 400, 7
    starts = np.column_stack([rng.uniform(0, width, m), rng.uniform(0, height, m)])
    starts[:100] = np.array([OX, OY]) + rng.normal(0, R + 20.0, (100, 2))  # round the obstacle
    bearings = rng.uniform(0, 360, (m, k))
    length = rng.uniform(0, 1.2 * SIGHT, m)
    margin = np.minimum(15.0, 0.5 * MAZE.wall_distance(starts, 15.0))
    along = Look(near=near).looks()
    fast = _blocked(MAZE, starts, bearings, length, margin, along)
    ref = blocked_reference(MAZE, starts, bearings, length, margin, along)
    assert fast.dtype == bool and fast.shape == (m, k)
    assert 0.1 < fast.mean() < 0.9  # some lines blocked, some clear
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize(
    "look", [Look(), V9, V10], ids=["flock-sight-v4", "flock-sight-v9", "flock-sight-v10"]
)
def test_the_compiled_way_round_is_the_references_bit_for_bit(look):
    """Birds anywhere before, beside and past the obstacle, their leader beyond it: the
    compiled search of the fan (each bird's first clear bearing, no line walked after
    it) finds the way the NumPy reference's chunks find, to the bit."""
    from boidlab.core import backend, walls
    from boidlab.features.sight import _first_clear, blocked_reference, first_clear_reference

    if not walls.usable():
        pytest.skip("numba does not compile here")
    rng = np.random.default_rng(8)
    n = 600
    birds = np.column_stack([OX + rng.uniform(-3 * R, R, n), OY + rng.uniform(-2 * R, 2 * R, n)])
    leader = np.array([OX + R + 100.0, OY])
    headings = rng.uniform(0, 360, n)
    fast = way_to_leader(MAZE, birds, leader, headings, look)
    with backend.use_reference():
        ref = way_to_leader(MAZE, birds, leader, headings, look)
    assert 0.2 < fast.hidden.mean() < 0.9
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_array_equal(a, b)
    bearings = rng.uniform(0, 360, (n, 30))
    length, margin = np.full(n, SIGHT), np.full(n, 15.0)
    along = look.looks()
    first = _first_clear(MAZE, birds, bearings, length, margin, along)
    np.testing.assert_array_equal(
        first, first_clear_reference(MAZE, birds, bearings, length, margin, along)
    )
    assert (first == -1).any() and (first > 0).any()
    walked = rng.random((n, 30)) < 0.6  # the lines passed over are never the answer
    some = _first_clear(MAZE, birds, bearings, length, margin, along, walked)
    np.testing.assert_array_equal(
        some, first_clear_reference(MAZE, birds, bearings, length, margin, along, walked)
    )
    clear = ~blocked_reference(MAZE, birds, bearings, length, margin, along) & walked
    np.testing.assert_array_equal(some, np.where(clear.any(1), np.argmax(clear, 1), -1))
    assert (some != first).any()


def _birds_round_the_obstacle(seed, n=20):
    """``n`` birds scattered round the obstacle (none in a wall), the leader beyond it:
    their positions, the snapshot and the learning birds (all but the leader)."""
    rng = np.random.default_rng(seed)
    positions = np.c_[rng.uniform(820, 1180, n), rng.uniform(290, 510, n)]
    positions = np.where(MAZE.is_wall(positions)[:, None], [[800.0, 250.0]], positions)
    positions[0] = [OX + R + 150.0, OY]
    return positions, _snapshot(positions, rng.uniform(-180, 180, n)), np.arange(1, n)


def test_flock_sight_v11_is_flock_sight_v10_with_its_closeness_features_soft():
    """flock-sight-v11 is flock-sight-v10, crash-bird 1 and 2 and the leader's closeness
    each less 1 inside its radius (0 outside), its other features (the wall's among them)
    flock-sight-v10's; the same in a batch."""
    _, snap, birds = _birds_round_the_obstacle(11)
    ten, eleven = get_feature_set("flock-sight-v10"), get_feature_set("flock-sight-v11")
    hard, soft = ten(snap, birds), eleven(snap, birds)
    close = hard[..., [0, 1, 6]]
    assert (close > 1).any() and (close == 0).any()
    np.testing.assert_array_equal(soft[..., [0, 1, 6]], np.where(close > 0, close - 1, 0))
    np.testing.assert_array_equal(soft[..., [2, 3, 4, 5, 7]], hard[..., [2, 3, 4, 5, 7]])


def test_flock_sight_v12_is_flock_sight_v11_with_its_pull_grown_and_flock_v9s_recipe():
    """flock-sight-v12 is flock-sight-v11, its change in distance to the leader times the
    square root of the leader's distance in too-close radii (its way round where the
    leader is hidden is flock-sight-v11's), the other features flock-sight-v11's to the
    bit; it trains with flock-v9's recipe (a crowd of 64) behind a leader going round."""
    from boidlab.tasks.flock import flock_v9_like
    from boidlab.tasks.split import SPEC

    positions, snap, birds = _birds_round_the_obstacle(12)
    eleven, twelve = get_feature_set("flock-sight-v11"), get_feature_set("flock-sight-v12")
    plain, grown = eleven(snap, birds), twelve(snap, birds)
    far = np.hypot(*(positions[birds] - positions[0]).T) / WORLD.too_close_radius
    np.testing.assert_allclose(grown[..., 2], plain[..., 2] * np.sqrt(far)[:, None], rtol=1e-12)
    others = [k for k in range(plain.shape[-1]) if k != 2]
    np.testing.assert_array_equal(grown[..., others], plain[..., others])
    assert twelve.feature_names == eleven.feature_names
    config = SPEC.base_config("flock-sight-v12")
    assert config.training_leader == "round"
    assert config.flock == flock_v9_like(SplitConfig().flock, features="flock-sight-v12")
    assert (config.flock.crowd_size, config.flock.world.too_close_factor) == (64, 1.05)


def test_train_split_with_an_averaging_learner_writes_its_last_weights_too(tmp_path):
    """``train split`` with a learner that averages its weights (flock-sight-v11) writes
    the averaged weights and the same training's last ones, each with the course's flock
    configuration it was trained in (averaged or not); both fly with ``eval split``."""
    import json

    from boidlab.cli.main import main

    out = tmp_path / "s11"
    small = ["--episodes", "1", "--steps", "30", "--set", "flock.crowd_episodes=3"]
    small += ["--set", "flock.crowd_size=5", "--set", "flock.follow.episodes=1", "--quiet"]
    assert main(["train", "split", "--features", "flock-sight-v11", *small, "--out", str(out)]) == 0
    data = json.loads((out / "weights.json").read_text())
    last = json.loads((out / "weights_last.json").read_text())
    assert data["features"] == last["features"] == "flock-sight-v11"
    assert (data["config"]["average_last"], last["config"]["average_last"]) == (0.5, 0.0)
    assert (
        last["config"]["world"] == data["config"]["world"]
        and last["n_updates"] == data["n_updates"]
    )
    assert last["weights"] != data["weights"]
    for name in ("weights.json", "weights_last.json"):
        assert main(["eval", "split", "--weights", str(out / name), "--steps", "20",
                     "--size", "6", "--quiet"]) == 0  # fmt: skip
