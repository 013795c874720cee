"""The authors' protocol (boidlab.authors): their definitions, features, order of updates,
bug switches, and the port against what their own code gave."""

from dataclasses import replace

import numpy as np
import pytest

from boidlab.authors import runs
from boidlab.authors.birds import learner_velocity
from boidlab.authors.features import (
    FOLLOW_ACTIONS,
    MAZE_ACTIONS,
    flock_features,
    follow_features,
    maze_features,
    very_nearby,
)
from boidlab.authors.learner import AuthorsLearners, greedy_last
from boidlab.authors.mazes import authors_maze, box_clear
from boidlab.authors.protocol import SWITCHES, AuthorsProtocol
from boidlab.authors.reference import measured_by_their_code, published_weights
from boidlab.cli.main import main
from boidlab.core.errors import ConfigError
from boidlab.core.world import Role
from boidlab.metrics.flock import (
    AUTHORS_FLOCK_METRICS,
    FlockMetricsDefinition,
    flock_metrics_over,
)
from boidlab.metrics.follow import (
    AUTHORS_FOLLOW_METRICS,
    FollowMetricsConfig,
    follow_step_metrics,
)
from boidlab.metrics.stats import prediction_interval, reproduces, summarize

P = AuthorsProtocol()
L, F, LEARN, RULES = Role.LEADER, Role.FOLLOWER, Role.LEARNER, Role.RULES


def one(x):
    return np.asarray(x, dtype=np.float64)[None, ...]


# --- the authors' metric definitions, by hand -----------------------------------------


def test_separation_by_their_definition_counts_pairs_under_20_without_the_leader():
    # f1-f2 at 19.9 counts, f3-f4 at 20.1 does not; the leader sits 7 from f1 and must
    # not count; boidlab's definition (radius 30, the leader in) counts all four pairs.
    positions = np.array([[[105.0, 5.0], [100.0, 0.0], [119.9, 0.0], [200.0, 0.0], [220.1, 0.0]]])
    headings = np.zeros((1, 5))
    roles = np.array([L, LEARN, LEARN, LEARN, LEARN])
    theirs = flock_metrics_over(positions, headings, roles, AUTHORS_FLOCK_METRICS)
    ours = flock_metrics_over(positions, headings, roles, FlockMetricsDefinition())
    assert theirs["separation"].tolist() == [1.0]
    assert ours["separation"].tolist() == [4.0]
    # cohesion of the four followers only: centroid (160, 0)
    expected = np.mean([60.0, 40.1, 40.0, 60.1])
    assert theirs["cohesion"][0] == pytest.approx(expected)


def test_their_definition_takes_every_10th_step():
    t = 25
    positions = np.zeros((t, 3, 2))
    positions[:, 0] = [500.0, 500.0]  # the leader, far away
    positions[:, 2, 0] = 100.0  # bird 2 is 100 from bird 1...
    positions[::10, 2, 0] = 10.0  # ...except at steps 0, 10, 20: a crash
    roles = np.array([L, LEARN, LEARN])
    theirs = flock_metrics_over(positions, np.zeros((t, 3)), roles, AUTHORS_FLOCK_METRICS)
    assert theirs["separation"].tolist() == [1.0, 1.0, 1.0]
    every = flock_metrics_over(positions, np.zeros((t, 3)), roles, FlockMetricsDefinition())
    assert every["separation"].sum() == 3 and every["separation"].shape == (t,)


def test_their_alignment_frames():
    positions = np.array([[[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]]])
    north = np.array([[0.0, 350.0, 10.0]])  # two birds either side of north
    learned = np.array([L, LEARN, LEARN])
    rules = np.array([L, RULES, RULES])
    plain = FlockMetricsDefinition(include_leader=False)
    # equation (2) on 350 and 10: their mean, 180, folds to 180; each folds to 10
    assert flock_metrics_over(positions, north, learned, plain)["alignment"][0] == 170.0
    # their +90 on learned birds: 80 and 100 about 90
    assert flock_metrics_over(positions, north, learned, AUTHORS_FLOCK_METRICS)["alignment"][
        0
    ] == pytest.approx(10.0)
    # their rule birds' velocity angle from east (-90): 260 and 280
    assert flock_metrics_over(positions, north, rules, AUTHORS_FLOCK_METRICS)["alignment"][
        0
    ] == pytest.approx(10.0)
    # the circular measures use the true headings whatever the frame
    assert flock_metrics_over(positions, north, learned, AUTHORS_FLOCK_METRICS)[
        "alignment_circular"
    ][0] == pytest.approx(10.0)


def test_their_follow_definitions_good_follow_and_band():
    before = np.array([30.0, 30.0, 30.0, 30.0])
    after = np.array([30.0, 28.0, 40.0, 27.9])  # same distance, at 28, at 40, a crash
    h = np.zeros(4)
    ours = follow_step_metrics(before, after, h, 0.0, FollowMetricsConfig())
    theirs = follow_step_metrics(before, after, h, 0.0, AUTHORS_FOLLOW_METRICS)
    assert ours["good_follows"].tolist() == [0, 1, 0, 1]  # strictly closer
    assert theirs["good_follows"].tolist() == [1, 1, 0, 1]  # not farther
    assert ours["ideal_distance"].tolist() == [1, 1, 1, 0]  # [28, 40]
    assert theirs["ideal_distance"].tolist() == [1, 0, 1, 0]  # (28, 40]
    assert ours["crashes"].tolist() == theirs["crashes"].tolist() == [0, 0, 0, 1]


def test_the_learner_heading_offset_applies_to_learned_followers_only():
    config = replace(AUTHORS_FOLLOW_METRICS, learner_heading_offset=90.0)
    d = np.array([30.0, 30.0])
    values = follow_step_metrics(
        d, d, np.array([0.0, 0.0]), 0.0, config, learned=np.array([True, False])
    )
    assert values["alignment"].tolist() == [90.0, 0.0]
    assert values["alignment_circular"].tolist() == [0.0, 0.0]


# --- their features ---------------------------------------------------------------------


def test_follow_features_inside_the_radius_only_too_close_is_on():
    turns, _ = FOLLOW_ACTIONS
    near = follow_features(one([0.0, 0.0]), one(90.0)[0:1], one([10.0, 0.0]), 2.0, P)[0]
    inside = near[:, 0] > 0
    assert inside.all()  # every move ends within 30 of a leader 10 away
    assert np.all(near[:, 1:] == 0.0)
    far = follow_features(one([0.0, 0.0]), np.array([90.0]), one([100.0, 0.0]), 2.0, P)[0]
    assert np.all(far[:, 0] == 0.0) and np.all(far[:, 2] > 0)
    # moving straight at speed 2 + 0 towards the leader: 2 units closer
    straight = np.flatnonzero((turns == 0) & (FOLLOW_ACTIONS[1] == 0))[0]
    assert far[straight, 1] == pytest.approx(-2.0)
    assert far[straight, 2] == pytest.approx(1 / 98.0)


def test_flock_features_inside_the_radius_only_the_crash_features_are_on():
    others = np.array([[[20.0, 0.0], [0.0, 25.0]]])  # two birds near the bird at the origin
    phi = flock_features(one([0.0, 0.0]), np.array([270.0]), one([400.0, 0.0]), others, P)[0]
    close = phi[:, 0] > 0
    assert close.any()
    assert np.all(phi[close, 2:] == 0.0)  # centroid and leader-delta switched off
    assert np.all(phi[~close, :2] == 0.0)
    two = phi[:, 1] > 0
    # their index bug: "second" is 1 / the nearest's distance again
    assert np.allclose(phi[two, 1], phi[two, 0])


def test_the_flock_move_is_as_long_whatever_the_speed_change_or_the_bird_speed():
    turns, _ = FOLLOW_ACTIONS
    others = np.array([[[60.0, 60.0]]])
    phi = flock_features(one([0.0, 0.0]), np.array([45.0]), one([200.0, 100.0]), others, P)[0]
    for turn in np.unique(turns):
        rows = phi[turns == turn]
        assert np.all(rows == rows[0])  # the 7 speed changes of a turn alike
    # straight on towards a leader dead ahead: leader-delta is exactly -flock_move
    ahead = flock_features(
        one([0.0, 0.0]), np.array([90.0]), one([300.0, 0.0]), np.array([[[0.0, 300.0]]]), P
    )[0]
    straight = np.flatnonzero(turns == 0)
    assert np.allclose(ahead[straight, 3], -P.flock_move)


def test_maze_features_switch_at_twice_the_crash_radius():
    maze = authors_maze("train")
    phi = maze_features(one([300.0, 50.0]), np.array([90.0]), one([340.0, 50.0]), 3.0, maze, P)[0]
    assert phi.shape == (98, 4)
    assert np.all(phi[:, 1:3] == 0.0)  # within 60: only too-close (the change in distance)
    turns, changes = MAZE_ACTIONS
    assert (turns == 180).sum() == 7
    back = np.flatnonzero((turns == 180) & (changes == 0))[0]
    assert phi[back, 0] == pytest.approx(3.0)  # the turn about: 3 units farther


def test_the_maze_wall_test_is_a_box_from_the_top_left():
    walls = np.zeros((100, 100), bool)
    walls[50, 50] = True
    points = np.array([[30.0, 30.0], [30.9, 30.9], [29.0, 30.0], [-0.5, 10.0], [85.0, 10.0]])
    # (30, 30): its corner (50, 50) is the wall; (30.9, 30.9) truncates onto it too;
    # (29, 30) misses it; (-0.5, 10) truncates to 0 and is on the map; (85, 10) pokes out
    assert box_clear(walls, points, 20).tolist() == [False, False, True, True, False]


def test_their_maze_reward_summed_by_hand():
    from boidlab.authors.rewards import total_maze_reward

    leader = np.zeros((6, 2))
    follower = np.array([[40.0, 0], [35.0, 0], [35.0, 0], [50.0, 0], [20.0, 0], [20.0, 0]])
    clear = np.array([True, True, True, True, False])
    # closer: 35 / 8; the same: 0; away: -50 / 2; inside 30: -2 / 20; a wall: -1000
    expected = 35 / 8 + 0 - 25 - 0.1 - 1000
    assert total_maze_reward(follower, leader, clear, P) == pytest.approx(expected)


# --- the order of updates ----------------------------------------------------------------


def test_a_flock_bird_sees_the_birds_that_moved_before_it(monkeypatch):
    seen = []
    original = runs.flock_features

    def spy(position, heading, leader, others, protocol):
        seen.append((position.copy(), others.copy()))
        return original(position, heading, leader, others, protocol)

    monkeypatch.setattr(runs, "flock_features", spy)
    p = AuthorsProtocol(eval_steps=1)
    follow = published_weights("follow")
    flock = published_weights("flock")
    monkeypatch.setitem(runs.FLOCK_BIRDS, "2", 2)  # leader, follower, two flock birds
    (track,) = runs.evaluate_flock(p, "2", "q", [follow], [0], [flock])
    after = track.positions[0]  # the world after the step: leader, follower, birds 2 and 3
    (_, others2), (p3, others3) = seen
    # bird 2 decides first: it sees bird 3 where it started; bird 3 sees bird 2 moved
    np.testing.assert_array_equal(others3[0, 1], after[2])
    assert not np.array_equal(others2[0, 1], after[3])
    np.testing.assert_array_equal(others2[0, 1], p3[0])
    # both see the follower and the leader after their moves this step
    np.testing.assert_array_equal(others2[0, 0], after[1])


def test_a_rule_bird_reads_the_bird_before_it_after_its_move(monkeypatch):
    calls = []
    original = runs.rules_velocity

    def spy(position, velocity, others, others_velocity, protocol, cap=None):
        calls.append((others.copy(), others_velocity.copy()))
        return original(position, velocity, others, others_velocity, protocol, cap)

    monkeypatch.setattr(runs, "rules_velocity", spy)
    monkeypatch.setitem(runs.FLOCK_BIRDS, "2", 2)
    p = AuthorsProtocol(eval_steps=1)
    (track,) = runs.evaluate_flock(p, "2", "rules", [published_weights("follow")], [3])
    after = track.positions[0]
    others3 = calls[1][0][0]  # bird 3 sees leader, follower, bird 2
    np.testing.assert_array_equal(others3[2], after[2])


# --- the bug switches: each changes what it says and nothing else ----------------------


def test_every_bug_is_a_named_switch_whose_default_is_the_code():
    assert set(SWITCHES) == {
        "second_is_nearest",
        "update_with_next_features",
        "follow_alignment_plus_90",
        "flock_alignment_plus_90",
        "float_wall_lookup",
        "mirrored_learner_velocity",
    }
    defaults = {name: getattr(P, name) for name in SWITCHES}
    # the shipped follow metric's +90 does not give the paper's table: off
    assert defaults == {**dict.fromkeys(SWITCHES, True), "follow_alignment_plus_90": False}


def test_switch_second_is_nearest_changes_the_second_feature_only():
    others = np.array([[[20.0, 0.0], [0.0, 25.0], [300.0, 300.0]]])
    args = (one([0.0, 0.0]), np.array([270.0]), one([400.0, 0.0]), others)
    bug = flock_features(*args, P)[0]
    fixed = flock_features(*args, replace(P, second_is_nearest=False))[0]
    np.testing.assert_array_equal(np.delete(bug, 1, axis=1), np.delete(fixed, 1, axis=1))
    two = bug[:, 1] > 0
    assert two.any() and np.all(fixed[two, 1] < bug[two, 1])  # 1 / a farther bird


def test_switch_update_with_next_features_changes_what_the_update_scores_only(monkeypatch):
    def record(protocol):
        log = {"chosen": [], "scored": []}
        original_choose, original_update = AuthorsLearners.choose, AuthorsLearners.update

        def choose(self, phi, explore, uniform):
            a = original_choose(self, phi, explore, uniform)
            if self.feature_names[0] == "closest":
                log["chosen"].append((phi.copy(), a.copy()))
            return a

        def update(self, phi_sa, rewards, next_phi):
            log["scored"].append((phi_sa.copy(), rewards.copy(), next_phi.copy()))
            return original_update(self, phi_sa, rewards, next_phi)

        monkeypatch.setattr(AuthorsLearners, "choose", choose)
        monkeypatch.setattr(AuthorsLearners, "update", update)
        runs.train_flock(protocol, [published_weights("follow")], [0])
        monkeypatch.undo()
        return log

    small = AuthorsProtocol(flock_episodes=1, flock_steps=1)
    bug, fixed = record(small), record(replace(small, update_with_next_features=False))
    (phi, a), (phi_b, a_b) = bug["chosen"][0], fixed["chosen"][0]
    np.testing.assert_array_equal(phi, phi_b)  # the same step until the update
    assert a.tolist() == a_b.tolist()
    (sa, r, nxt), (sa_b, r_b, nxt_b) = bug["scored"][0], fixed["scored"][0]
    np.testing.assert_array_equal(r, r_b)
    np.testing.assert_array_equal(nxt, nxt_b)
    np.testing.assert_array_equal(sa[0], nxt[0, a[0]])  # phi(s', a)
    np.testing.assert_array_equal(sa_b[0], phi[0, a[0]])  # phi(s, a)


@pytest.mark.parametrize("task", ["follow", "flock"])
def test_switch_plus_90_changes_the_alignment_only(task):
    p = AuthorsProtocol(eval_steps=300)
    if task == "follow":
        (track,) = runs.evaluate_follow(p, "q", [0], [published_weights("follow")])
        off = track.metrics(p.follow_metrics)
        on = track.metrics(replace(p, follow_alignment_plus_90=True).follow_metrics)
    else:
        (track,) = runs.evaluate_flock(
            p, "3", "q", [published_weights("follow")], [0], [published_weights("flock")]
        )
        on = track.metrics(p.flock_metrics)
        off = track.metrics(replace(p, flock_alignment_plus_90=False).flock_metrics)
    assert on["alignment"] != off["alignment"]
    assert {k: v for k, v in on.items() if k != "alignment"} == {
        k: v for k, v in off.items() if k != "alignment"
    }


def test_switch_float_wall_lookup_changes_very_nearby_only_off_whole_pixels():
    sensing = np.zeros((100, 100), bool)
    sensing[50:60, :] = True
    points = np.array([[20.0, 20.0], [20.5, 20.0], [48.0, 20.0], [48.5, 20.0]])
    assert very_nearby(points, sensing, True).tolist() == [0.0, 1.0, 1.0, 1.0]
    assert very_nearby(points, sensing, False).tolist() == [0.0, 0.0, 1.0, 1.0]
    maze = authors_maze("train")
    args = (one([300.5, 50.0]), np.array([90.0]), one([600.0, 50.0]), 3.0, maze)
    bug = maze_features(*args, P)[0]
    fixed = maze_features(*args, replace(P, float_wall_lookup=False))[0]
    np.testing.assert_array_equal(bug[:, :3], fixed[:, :3])
    assert np.all(bug[:, 3] == 1.0) and np.all(fixed[:, 3] == 0.0)


def test_switch_mirrored_learner_velocity_flips_x_only():
    bug = learner_velocity(np.array([60.0]), np.array([2.0]), P)
    fixed = learner_velocity(
        np.array([60.0]), np.array([2.0]), replace(P, mirrored_learner_velocity=False)
    )
    assert bug[0, 0] == -fixed[0, 0] and bug[0, 1] == fixed[0, 1]


# --- learner, batches, the port ---------------------------------------------------------


def test_greedy_ties_go_to_the_highest_index():
    assert greedy_last(np.array([[1.0, 3.0, 3.0, 2.0]])).tolist() == [2]


def test_a_seed_flies_the_same_in_any_batch():
    p = AuthorsProtocol.small()
    follow = published_weights("follow")
    alone = runs.evaluate_flock(p, "3", "q", [follow], [4], [published_weights("flock")])[0]
    batch = runs.evaluate_flock(p, "3", "q", [follow] * 2, [1, 4], [published_weights("flock")] * 2)
    np.testing.assert_array_equal(alone.positions, batch[1].positions)
    trained = runs.train_follow(p, [2])[0]
    assert runs.train_follow(p, [0, 2])[1].weights == trained.weights
    maze = runs.evaluate_maze(p, "test", "rules", [3])[0]
    assert runs.evaluate_maze(p, "test", "rules", [1, 3])[1] == maze


def test_published_follow_weights_in_the_port_land_on_what_their_code_gave():
    p = AuthorsProtocol()
    tracks = runs.evaluate_follow(p, "q", list(range(5)), [published_weights("follow")] * 5)
    rows = [t.metrics(p.follow_metrics) for t in tracks]
    theirs = measured_by_their_code()["follow"]["q"]
    assert np.mean([r["good_follows"] for r in rows]) == pytest.approx(
        theirs["good_follows"], rel=0.03
    )
    assert np.mean([r["ideal_distance"] for r in rows]) == pytest.approx(
        theirs["ideal_distance"], rel=0.05
    )


@pytest.mark.slow  # three of the authors' 5,000-step evaluations: about 25 s
def test_published_flock_weights_in_the_port_land_on_what_their_code_gave():
    p = AuthorsProtocol()
    tracks = runs.evaluate_flock(
        p, "16", "q", [published_weights("follow")] * 3, [0, 1, 2], [published_weights("flock")] * 3
    )
    rows = [t.metrics(p.flock_metrics) for t in tracks]
    theirs = measured_by_their_code()["flock"]["16"]["q"]
    assert np.mean([r["cohesion"] for r in rows]) == pytest.approx(theirs["cohesion"], rel=0.08)
    assert np.mean([r["separation"] for r in rows]) == pytest.approx(theirs["separation"], rel=0.25)


def test_their_maze_rule_bird_never_steers_and_scores_hundreds_of_thousands_below_zero():
    p = AuthorsProtocol(maze_runs=3)
    (result,) = runs.evaluate_maze(p, "train", "rules", [0])
    assert result["total_reward"] < -100_000
    assert result["wall_steps"] > 300


# --- settings, verdicts, the command line ------------------------------------------------


def test_bad_protocol_settings_name_the_field():
    with pytest.raises(ConfigError, match=r"authors\.second_is_nearest must be true or false"):
        AuthorsProtocol(second_is_nearest=3)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"authors\.eval_epsilon must be between 0 and 1"):
        AuthorsProtocol(eval_epsilon=2.0)
    with pytest.raises(ConfigError, match=r"authors\.follow_steps must be a whole number"):
        AuthorsProtocol(follow_steps=0)


def test_the_verdict_needs_three_seeds_and_asks_for_one_more_run():
    assert reproduces(summarize([10.0, 11.0]), 10.5) == "-"
    s = summarize([10.0, 11.0, 12.0, 11.0, 10.0])
    lo, hi = prediction_interval(s["per_seed"])
    assert lo < 10.0 and hi > 12.0  # wider than the spread of the seeds
    assert reproduces(s, 12.5) == "yes" and reproduces(s, 20.0) == "no"
    # a point (no spread): the figure stands for what rounds to it
    assert reproduces(summarize([100.4] * 3), 100) == "yes"
    assert reproduces(summarize([100.6] * 3), 100) == "no"
    assert reproduces(summarize([0.002, 0.0, 0.004]), 0.0) == "yes"  # 0.0: below 0.05
    # runs spread over far more than their values: inside, but undecided
    assert reproduces(summarize([-1e6, -2e5, -3e4, -5e5, -8e5]), -3792.56) == "undecided"


def test_printed_units():
    from boidlab.metrics.stats import printed_unit

    units = [printed_unit(x) for x in (4773, 24.1, 0.0, 54.768, -3792.56)]
    assert units == pytest.approx([1.0, 0.1, 0.1, 0.001, 0.01])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--protocol", "nope"], "unknown protocol 'nope'"),
        (["--set", "authors.nope=1"], "the authors' protocol has no setting 'nope'"),
        (["--set", "authors.second_is_nearest=3"], "must be true or false"),
        (
            ["--protocol", "boidlab", "--set", "authors.second_is_nearest=false"],
            "does not run with --protocol boidlab",
        ),
        (["--set", "boidlab.x=1"], "boidlab's protocol has no switches"),
        (["split", "--protocol", "authors"], "covers follow, flock, maze, not split"),
    ],
)
def test_reproduce_refuses_bad_protocols_and_switches(argv, message, tmp_path, capsys):
    code = main(["reproduce", *argv, "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_reproduce_with_the_authors_protocol_alone(tmp_path):
    from boidlab.reports.reproduce import reproduce

    top = reproduce(
        ["follow"],
        tmp_path,
        seeds=3,
        progress=False,
        protocol="authors",
        authors=AuthorsProtocol.small(),
    )
    assert set(top) == {"experiment", "seeds", "paper", "authors", "wall_time_s", "run"}
    assert top["run"]["protocols"] == ["authors"] and top["run"]["command"]
    verdicts = top["authors"]["reproduces"]["rules"]
    assert set(verdicts) == {"good_follows", "ideal_distance", "crashes", "alignment"}
    assert verdicts["ideal_distance"]["paper"] == 3956  # the logged value, not the typo
    report = (tmp_path / "report.md").read_text()
    assert (
        "| ideal_distance ↑ | rules | 2956¹ |" in report and "### boidlab's protocol" not in report
    )
