"""The flocking experiment: curriculum, baselines, commands and bad input."""

import json
from dataclasses import replace

import numpy as np
import pytest

from boidlab.cli.main import main
from boidlab.core.errors import ConfigError
from boidlab.tasks.flock import (
    FlockConfig,
    evaluate_flock,
    make_flock_policy,
    train_flock,
)
from conftest import assert_readable

CONFIG = FlockConfig()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("flock")
    argv = ["train", "flock", "--episodes", "3", "--steps", "60", "--seed", "2", "--out", str(out)]
    argv += ["--set", "follow.episodes=3", "--set", "follow.steps=60", "--quiet"]
    assert main(argv) == 0
    return out


def test_reynolds_flock_of_16_stays_together_without_crowding():
    ep = evaluate_flock(CONFIG, make_flock_policy("rules", CONFIG), 16, seed=0, steps=1500)
    settled = {k: v[300:] for k, v in ep.metrics.items()}
    assert np.mean(settled["groups"] == 1) > 0.9
    assert settled["separation"].mean() < 1.0
    assert settled["polarization"].mean() > 0.9
    rand = evaluate_flock(CONFIG, make_flock_policy("random", CONFIG), 16, seed=0, steps=1500)
    assert settled["cohesion"].mean() < rand.metrics["cohesion"][300:].mean()


def test_same_seed_same_flock_bit_for_bit():
    policy = make_flock_policy("rules", CONFIG)
    a = evaluate_flock(CONFIG, policy, 16, seed=4, steps=100, record=True)
    b = evaluate_flock(CONFIG, policy, 16, seed=4, steps=100, record=True)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.headings, b.headings)


def test_curriculum_trains_the_third_bird_beside_a_follower():

    config = FlockConfig.small(crowd_episodes=0)
    result = train_flock(config, seed=1)
    assert result.policy.n_updates_ == 2 * 50
    assert result.follower.feature_set.name == "follow-v2"
    assert result.episode_rewards.shape == (2,)
    wf = result.weights_file(config, 1)
    assert wf.config["follower"]["features"] == "follow-v2"


def test_crowd_stage_goes_on_training_one_bird_among_its_copies():
    from dataclasses import replace

    trio = FlockConfig.small(crowd_episodes=0)
    crowd = replace(trio, crowd_episodes=3, crowd_size=5)
    first = train_flock(trio, seed=1)
    result = train_flock(crowd, seed=1)
    # one learner, so one update a step; the trio's updates keep counting
    assert result.policy.n_updates_ == 2 * 50 + 3 * 50
    assert result.episode_rewards.shape == (5,) and result.episode_td_errors.shape == (5,)
    assert np.array_equal(result.episode_rewards[:2], first.episode_rewards)
    assert not np.array_equal(result.policy.weights_, first.policy.weights_)
    assert not result.policy.learning and result.policy.epsilon == 0.0
    again = train_flock(crowd, seed=1)
    assert np.array_equal(again.policy.weights_, result.policy.weights_)


def test_averaged_weights_are_the_mean_of_the_last_episodes_weights():
    """flock.average_last 0.5 of 5 crowd episodes: the learner trains as it does without
    averaging, and ends with the mean of the weights its last 3 episodes ended with."""
    from dataclasses import replace

    from boidlab.policies import LinearQPolicy

    config = FlockConfig.small(crowd_episodes=5, crowd_size=5)
    ends: dict[int, np.ndarray] = {}
    learner = LinearQPolicy.fresh(config.features, config.q)
    plain = train_flock(
        config,
        2,
        learner=learner,
        progress=lambda e, r: ends.setdefault(e, learner.weights_.copy()),
    )
    averaged = train_flock(replace(config, average_last=0.5), 2)
    assert np.array_equal(averaged.episode_rewards, plain.episode_rewards)  # the same training
    last = [ends[config.episodes + e] for e in (2, 3, 4)]
    assert np.array_equal(averaged.policy.weights_, sum(last[1:], last[0].copy()) / 3)
    assert not np.array_equal(averaged.policy.weights_, plain.policy.weights_)
    whole = train_flock(replace(config, average_last=1.0), 2).policy.weights_
    assert np.allclose(whole, np.mean([ends[config.episodes + e] for e in range(5)], axis=0))


def test_flock_v6_is_flock_v5_averaged_and_flock_v7_trains_as_flock_v6():
    from dataclasses import replace

    from boidlab.core.world import WorldConfig
    from boidlab.features import get_feature_set
    from boidlab.policies.flock_rules import FlockRulesPolicy
    from boidlab.policies.qlearning import TailAverage
    from boidlab.tasks.flock import (
        flock_v5_config,
        flock_v6_config,
        flock_v7_config,
        flock_v8_config,
        flock_v9_config,
        flock_v9_like,
    )

    v6 = flock_v6_config()
    assert v6.average_last == 0.5
    assert replace(v6, features="flock-v5", average_last=0.0) == flock_v5_config()
    five, six = get_feature_set("flock-v5"), get_feature_set("flock-v6")
    assert six.feature_names == five.feature_names and six.batched is five.batched
    # flock-v7: flock-v6's recipe over flock-v5's features, its crash features its own
    assert replace(flock_v7_config(), features="flock-v6") == v6
    assert get_feature_set("flock-v7").feature_names == five.feature_names
    # flock-v8: flock-v7's recipe over its softened features, at a too-close factor of 1.1
    v8 = flock_v8_config()
    assert v8.world.too_close_factor == 1.1 and v8.world == replace(
        WorldConfig(), too_close_factor=1.1
    )
    assert replace(v8, features="flock-v7", world=WorldConfig()) == flock_v7_config()
    # flock-v9: flock-v8's recipe over its grown pull, in a flock of 64, paid 8 a radian
    # for turning to the leader's heading and 5 for closing on it, too close at 1.05
    v9 = flock_v9_config()
    assert (v9.crowd_size, v9.world.too_close_factor) == (64, 1.05)
    assert (v9.reward.alignment, v9.reward.closer) == (8.0, 5.0)
    assert replace(v9.reward, alignment=5.0, closer=3.0) == v8.reward
    assert replace(v9, features="flock-v8", world=v8.world, crowd_size=32, reward=v8.reward) == v8
    # as a reproduction trains it: the base's lengths, its own crowd of 64
    short = FlockConfig(episodes=7, steps=50, crowd_episodes=3, crowd_size=6)
    assert flock_v9_like(short) == flock_v9_config(episodes=7, steps=50, crowd_episodes=3)
    with pytest.raises(ConfigError, match="crowd_episodes is 0"):
        replace(v6, crowd_episodes=0)
    with pytest.raises(ConfigError, match="needs the linear Q-learner, not rules"):
        TailAverage(2, 1.0, FlockRulesPolicy(v6.rules))


def test_one_averaged_training_gives_the_unaveraged_learner_too():
    """flock-v6's training, unaveraged, is flock-v5's: the same episodes and the same
    weights file, to the bit; the reproductions train it once for both."""
    from boidlab.reports.flock import trained_configs
    from boidlab.reports.noise import noise_configs
    from boidlab.tasks.flock import averaged_twins, flock_v5_config, flock_v6_config, unaveraged

    lengths = {
        "episodes": 2,
        "steps": 40,
        "crowd_episodes": 3,
        "crowd_size": 6,
        "follow": FlockConfig.small().follow,
    }
    six, five = flock_v6_config(**lengths), flock_v5_config(**lengths)
    assert unaveraged(six) == five and unaveraged(five) == five
    twin, alone = train_flock(six, 1).unaveraged(), train_flock(five, 1)
    assert twin.policy.feature_set.name == "flock-v5" and twin.last_weights is None
    np.testing.assert_array_equal(twin.episode_rewards, alone.episode_rewards)
    ours, theirs = twin.weights_file(five, 1), alone.weights_file(five, 1)
    np.testing.assert_array_equal(ours.weights, theirs.weights)
    assert (ours.feature_set, ours.n_updates, ours.config) == (
        theirs.feature_set,
        theirs.n_updates,
        theirs.config,
    )
    with pytest.raises(ValueError, match="did not average"):
        alone.unaveraged()
    base = FlockConfig.small()
    assert averaged_twins(trained_configs(base)) == {"flock-v5": "flock-v6"}
    assert averaged_twins(noise_configs(base)) == {"flock-v5": "flock-v6"}
    assert averaged_twins({"a": five, "b": replace(five, features="flock-v4")}) == {}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("crowd_size", 2, "flock.crowd_size must be at least 3, got 2"),
        ("crowd_episodes", -1, "flock.crowd_episodes must be 0 or more, got -1"),
        ("crowd_epsilon", 1.5, "crowd_epsilon"),
        ("average_last", 1.5, "flock.average_last must be between 0 and 1, got 1.5"),
    ],
)
def test_crowd_stage_settings_are_checked(field, value, message):
    from dataclasses import replace

    with pytest.raises(ConfigError, match=message):
        replace(CONFIG, **{field: value})


@pytest.mark.slow  # the full default curriculum
def test_learned_flock_of_16_crashes_less_than_random_and_stays_together():
    result = train_flock(CONFIG, seed=0)
    learned = evaluate_flock(CONFIG, result.policy, 16, seed=0, steps=1000)
    rand = evaluate_flock(CONFIG, make_flock_policy("random", CONFIG), 16, seed=0, steps=1000)
    assert learned.metrics["separation"].mean() < rand.metrics["separation"].mean()
    assert np.mean(learned.metrics["groups"] == 1) > 0.5


def test_train_flock_writes_weights_with_the_follower_inside(trained):
    data = json.loads((trained / "weights.json").read_text())
    assert data["task"] == "flock" and data["features"] == "flock-v1"
    assert set(data["weights"]) == {"crash_bird1", "crash_bird2", "leader_delta", "centroid_delta"}
    assert data["config"]["follower"]["features"] == "follow-v2"
    assert json.loads((trained / "follower.json").read_text())["task"] == "follow"
    assert (trained / "learning_curve.png").exists()


@pytest.mark.parametrize("size", [3, 16])
def test_eval_flock_with_trained_weights(trained, tmp_path, capsys, size):
    traj = tmp_path / "flock.npz"
    argv = ["eval", "flock", "--weights", str(trained / "weights.json"), "--size", str(size)]
    assert main([*argv, "--steps", "40", "--trajectory", str(traj), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["size"] == size and out["metrics"]["groups"] >= 1
    with np.load(traj) as z:
        assert z["positions"].shape == (40, size, 2)
        for name in ("cohesion", "separation", "alignment", "polarization", "groups"):
            assert z[name].shape == (40,)


def test_eval_flock_rules_prints_metrics(capsys):
    assert main(["eval", "flock", "--policy", "rules", "--size", "5", "--steps", "30"]) == 0
    assert "polarization" in capsys.readouterr().out


def bad(capsys, *argv):
    assert main(list(argv)) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    return err


def test_flock_bad_input(trained, capsys):
    assert "flock size must be a whole number of at least 2, got 1" in bad(
        capsys, "eval", "flock", "--policy", "rules", "--size", "1"
    )
    assert "epsilon must be between 0 and 1" in bad(
        capsys, "eval", "flock", "--policy", "rules", "--epsilon", "-0.1"
    )
    flock_w = str(trained / "weights.json")
    follow_w = str(trained / "follower.json")
    assert "holds a follow policy (features follow-v2), but this run needs a flock policy" in bad(
        capsys, "eval", "flock", "--weights", follow_w
    )
    assert "holds a flock policy (features flock-v1), but this run needs a follow policy" in bad(
        capsys, "eval", "follow", "--weights", flock_w
    )
    assert "holds a flock policy" in bad(
        capsys, "train", "flock", "--follower-weights", flock_w, "--episodes", "1"
    )


def test_reproduce_flock_writes_report_figures_and_results(tmp_path, monkeypatch, figures):
    from boidlab.authors.protocol import AuthorsProtocol
    from boidlab.reports import flock as fr
    from boidlab.reports.reproduce import reproduce

    monkeypatch.setattr(
        fr,
        "DEFAULT_SCALE",
        fr.FlockScale(
            episodes=2,
            steps=40,
            eval_steps=((3, 60), (16, 60)),
            crowd_episodes=1,
            follow_episodes=2,
        ),
    )
    monkeypatch.setattr(fr, "SNAPSHOT_STEP", 50)
    monkeypatch.setattr(fr, "GIF_EVERY", 20)  # three frames in the GIF
    monkeypatch.setattr(fr, "SETTLE_STEP", 20)
    small = AuthorsProtocol.small()
    reproduce(["flock"], tmp_path, seeds=2, progress=False, authors=small)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["experiment"] == "flock" and results["seeds"] == [0, 1]
    assert set(results["sizes"]) == {"3", "16"}
    for size in ("3", "16"):
        assert {"q", "q_eps0.2", "q_flock-v2", "q_flock-v3", "rules", "random"} <= set(
            results["sizes"][size]
        )
        for metrics in results["sizes"][size].values():
            assert set(metrics) == {
                "cohesion",
                "separation",
                "alignment",
                "alignment_circular",
                "polarization",
                "nearest_neighbour",
                "leader_distance",
                "groups",
            }
    assert results["paper"]["16"]["q"]["separation"] == 0.164
    rules = results["sizes"]["16"]["rules"]["cohesion"]["per_seed"]  # flown as one batch
    assert len(rules) == 2 and rules[0] != rules[1]
    settled = results["settled"]
    assert settled["from_step"] == 20 and set(settled["sizes"]) == {"3", "16"}
    assert set(settled["sizes"]["16"]) == set(results["sizes"]["16"])
    later = settled["sizes"]["16"]["rules"]["cohesion"]["per_seed"]
    assert len(later) == 2 and later != rules
    report = (tmp_path / "report.md").read_text()
    assert "| separation ↓ | 0.164 | 0.258 |" in report
    assert "| separation ↓ | learned | 0.164 |" in report  # the three-way table
    assert "#### After the start: steps 20 on" in report and "| 16: polarization" in report
    authors = results["authors"]
    assert set(authors["sizes"]) == {"3", "16"} and authors["birds"]["16"]["flock"] == 15
    for size in ("3", "16"):
        assert set(authors["sizes"][size]) == {"q", "q_published", "rules"}
        assert set(results["authors_definitions"]["sizes"][size]) == set(results["sizes"][size])
    assert authors["protocol"]["eval_steps"] == small.eval_steps
    for fig in (
        "learning_curves.png",
        "snapshots.png",
        "metrics_3.png",
        "metrics_16.png",
        "start.png",
        "flock16.gif",
    ):
        assert (tmp_path / "flock" / fig).stat().st_size > 1000
        assert f"flock/{fig}" in report
    page = (tmp_path / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 5 and "data:image/gif;base64," in page
    assert "<table>" in page and "missing figure" not in page
    assert {"learning_curves.png", "snapshots.png", "metrics_16.png", "start.png"} <= set(figures)
    for name, fig in figures.items():
        assert_readable(name, fig)
    panels = figures["metrics_16.png"].axes
    assert any(line.get_linestyle() == "--" for line in panels[0].lines)  # the paper's value
    curves = figures["learning_curves.png"].axes[0]
    assert any("crowd stage" in t.get_text() for t in curves.texts)  # the stage is marked
    labels = [t.get_text() for t in curves.get_legend().get_texts()]
    assert not any("flock-v1-paper" in t for t in labels)  # human names, not keys


def test_eval_keeps_the_too_close_radius_the_weights_were_trained_with(trained):
    from boidlab.io.weights import load_weights
    from boidlab.tasks.flock import trained_too_close as _trained_too_close

    wf = load_weights(trained / "weights.json", task="flock")
    assert wf.config["world"]["too_close_factor"] == CONFIG.world.too_close_factor
    world = {**wf.config["world"], "too_close_factor": 1}
    paper = replace(wf, config={**wf.config, "world": world})
    assert _trained_too_close(CONFIG, paper, []).world.too_close_factor == 1.0
    old = replace(wf, config={k: v for k, v in wf.config.items() if k != "world"})
    assert _trained_too_close(CONFIG, old, []).world.too_close_factor == 1.0
    kept = _trained_too_close(CONFIG, paper, ["world.too_close_factor=1.5"])
    assert kept.world.too_close_factor == CONFIG.world.too_close_factor


@pytest.mark.parametrize(
    ("features", "feature"),
    [
        ("flock-v3", "leader_heading_delta"),
        ("flock-v4", "local_heading_delta"),
        ("flock-v6", "leader_close"),
    ],
)
def test_train_flock_for_a_size_with_a_learners_recipe(tmp_path, capsys, features, feature):
    """``train flock --features flock-v3`` (or flock-v4, flock-v6) trains that learner's
    recipe (its reward's alignment term, flock-v6's averaging, all of it recorded),
    ``--size`` the flock it will fly in; a size too small is one sentence and exit 2."""
    from boidlab.cli.main import main

    out = tmp_path / "v3"
    args = ["train", "flock", "--features", features, "--episodes", "1", "--steps", "30"]
    crowd = 3 if features == "flock-v6" else 1  # 2 of 3 averaged
    small = ["--set", f"crowd_episodes={crowd}", "--set", "follow.episodes=1", "--quiet"]
    assert main([*args, "--size", "5", *small, "--out", str(out)]) == 0
    data = json.loads((out / "weights.json").read_text())
    assert data["features"] == features and feature in data["weights"]
    assert data["config"]["crowd_size"] == 5
    assert data["config"]["reward"]["alignment"] == 5.0
    assert data["config"]["average_last"] == (0.5 if features == "flock-v6" else 0.0)
    last = out / "weights_last.json"  # averaged: the same training's last weights too
    assert last.exists() == (features == "flock-v6")
    if features == "flock-v6":
        twin = json.loads(last.read_text())
        assert twin["features"] == "flock-v5" and twin["config"]["average_last"] == 0.0
        assert twin["config"]["crowd_size"] == 5 and twin["n_updates"] == data["n_updates"]
        assert twin["weights"] != data["weights"]
    assert main([*args, "--size", "2", *small, "--out", str(tmp_path / "bad")]) == 2
    assert "--size of training must be 3 or more" in capsys.readouterr().err
    assert not (tmp_path / "bad" / "weights.json").exists()
    assert main(["eval", "flock", "--weights", str(out / "weights.json"), "--steps", "20",
                 "--size", "8", "--quiet"]) == 0  # fmt: skip


def test_flock_report_means_from_the_settle_step_are_the_series_tail(monkeypatch):
    from boidlab.reports import flock as fr

    monkeypatch.setattr(fr, "SETTLE_STEP", 12)
    config = fr.FlockConfig()
    (long,) = fr._batch_job(config, "rules", None, [], 16, [3], 40)
    totals, _, per_step, _, _, settled = long
    for m, series in per_step.items():
        assert series.shape == (40,)
        assert totals[m] == float(series.mean())
        assert settled[m] == float(series[12:].mean())
    assert settled["cohesion"] != totals["cohesion"]
    (short,) = fr._batch_job(config, "rules", None, [], 16, [3], 12)
    assert short[5] == {}
