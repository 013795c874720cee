"""Training results shared inside a reproduction, and nowhere else."""

import os

import numpy as np

from boidlab.io.memo import ENV, training_cache
from boidlab.tasks import follow as follow_module
from boidlab.tasks.follow import FollowConfig, train_follow

SMALL = FollowConfig.small(steps=30)


def counting(monkeypatch):
    calls = []
    real = follow_module.q_learn

    def q_learn(*args, **kwargs):
        calls.append(args[3])  # the seed
        return real(*args, **kwargs)

    monkeypatch.setattr(follow_module, "q_learn", q_learn)
    return calls


def test_inside_a_reproduction_the_same_training_runs_once(tmp_path, monkeypatch):
    calls = counting(monkeypatch)
    with training_cache(tmp_path / "cache") as folder:
        first = train_follow(SMALL, 3)
        assert len(list(folder.iterdir())) == 1
        again = train_follow(SMALL, 3)
        other_seed = train_follow(SMALL, 4)
        other_config = train_follow(FollowConfig(episodes=2, steps=31), 3)
    assert calls == [3, 4, 3]  # the repeat was loaded, not trained
    np.testing.assert_array_equal(first.policy.weights_, again.policy.weights_)
    np.testing.assert_array_equal(first.episode_rewards, again.episode_rewards)
    assert not np.array_equal(first.policy.weights_, other_seed.policy.weights_)
    assert other_config.episode_rewards.shape == (2,)
    assert not (tmp_path / "cache").exists()  # removed with the reproduction
    assert ENV not in os.environ


def test_outside_a_reproduction_nothing_is_stored(tmp_path, monkeypatch):
    calls = counting(monkeypatch)
    train_follow(SMALL, 3)
    train_follow(SMALL, 3)
    assert calls == [3, 3]


def test_an_unreadable_stored_result_is_trained_again(tmp_path, monkeypatch):
    calls = counting(monkeypatch)
    with training_cache(tmp_path / "cache") as folder:
        train_follow(SMALL, 3)
        (stored,) = folder.iterdir()
        stored.write_bytes(b"not a pickle")
        result = train_follow(SMALL, 3)
    assert calls == [3, 3]
    assert result.episode_rewards.shape == (2,)


def test_a_cache_folder_that_cannot_be_written_only_costs_the_sharing(tmp_path, monkeypatch):
    calls = counting(monkeypatch)
    with training_cache(tmp_path / "cache") as folder:
        folder.rmdir()
        (tmp_path / "cache").write_text("a file where the folder was")
        train_follow(SMALL, 3)
        train_follow(SMALL, 3)
    assert calls == [3, 3]
