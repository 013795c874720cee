"""The public API (boidlab.make, train, evaluate, ...): its docstring examples run, and
what it gives is what the command line and the task functions give."""

import doctest

import numpy as np
import pytest

import boidlab
import boidlab.api
import boidlab.core.config
from boidlab.core.errors import BoidlabError


@pytest.mark.parametrize("module", [boidlab.api, boidlab.core.config], ids=lambda m: m.__name__)
def test_docstring_examples_run(module):
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    failures, tried = doctest.testmod(module, optionflags=flags)
    assert tried > 0
    assert failures == 0


def test_the_package_top_gives_the_api():
    assert set(boidlab.api.__all__) <= set(boidlab.__all__)
    assert boidlab.make is boidlab.api.make
    with pytest.raises(AttributeError):
        boidlab.no_such_thing  # noqa: B018


def test_a_world_steps_as_the_evaluation_run_flies():
    from boidlab.tasks.flock import SPEC as FLOCK
    from boidlab.tasks.flock import FlockConfig, evaluate_flock

    world = boidlab.make("flock", "rules", size=6, seed=2)
    world.step(30)
    alone = evaluate_flock(
        FlockConfig(), FLOCK.make_policy("rules", FlockConfig()), 6, 2, 30, record=True
    )
    np.testing.assert_array_equal(world.positions, alone.positions[-1])
    episode = world.run(30)
    np.testing.assert_array_equal(episode.positions, alone.positions)
    world.reset()
    assert world.t == 0
    np.testing.assert_array_equal(world.positions, alone.start.positions)


def test_a_world_under_noise_steps_as_its_run_flies_and_differs_from_the_clean_one():
    world = boidlab.make("flock", "rules", size=6, seed=2, noise="dropout:0.5")
    world.step(30)
    episode = world.run(30)
    np.testing.assert_array_equal(world.positions, episode.positions[-1])
    clean = boidlab.make("flock", "rules", size=6, seed=2).run(30)
    assert not np.array_equal(episode.positions, clean.positions)


def test_trained_weights_fly_and_save(tmp_path):
    trained = boidlab.train("follow", episodes=2, steps=40, seed=1)
    path = trained.save(tmp_path / "w.json")
    again = boidlab.load_weights(path, task="follow")
    np.testing.assert_array_equal(again.weights, trained.weights.weights)
    scores = boidlab.evaluate("follow", "q", weights=path, seeds=[0], steps=100)
    assert set(scores) == {
        "good_follows",
        "ideal_distance",
        "crashes",
        "alignment",
        "alignment_circular",
    }


def test_configure_with_features_starts_from_that_learners_recipe_as_the_cli_does():
    from dataclasses import replace

    from boidlab.tasks.flock import FlockConfig, flock_v7_config

    v7 = boidlab.configure("flock", features="flock-v7", crowd_size=64)
    assert v7 == replace(flock_v7_config(), crowd_size=64)
    assert boidlab.configure("flock", features="flock-v2") == FlockConfig(features="flock-v2")
    # A configuration given is the base, whatever the features.
    given = FlockConfig(episodes=2)
    assert boidlab.configure("flock", given, features="flock-v7") == replace(
        given, features="flock-v7"
    )


def test_bad_names_are_one_clear_error():
    with pytest.raises(BoidlabError, match="unknown task 'flok'"):
        boidlab.make("flok")
    with pytest.raises(BoidlabError, match="has no option 'mase'"):
        boidlab.make("maze", mase="test")
    with pytest.raises(BoidlabError, match="episodez"):
        boidlab.configure("follow", episodez=3)
    with pytest.raises(BoidlabError, match="policy must be one of"):
        boidlab.make("flock", "rulez")
    with pytest.raises(ValueError, match=r"positions \(T, N, 2\)"):
        boidlab.flock_metrics(np.zeros((3, 2)), np.zeros(3))
