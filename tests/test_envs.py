"""The Gymnasium and PettingZoo environments, under the ecosystem's own checkers."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test

import boidlab.envs
from boidlab.core.errors import BoidlabError
from boidlab.envs import flock_v0, q_learn_env
from boidlab.tasks.follow import FollowConfig, train_follow


@pytest.mark.parametrize("env_id", boidlab.envs.ENV_IDS)
def test_gymnasium_env_checker(env_id):
    env = gym.make(env_id, max_steps=50)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", boidlab.envs.ENV_IDS)
def test_gymnasium_rgb_array_frames(env_id):
    env = gym.make(env_id, render_mode="rgb_array", max_steps=5)
    env.reset(seed=1)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()


def test_same_seed_same_episode():
    def run(seed):
        env = gym.make("boidlab/FollowLeader-v0", max_steps=30)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in range(30):
            obs, r, *_ = env.step(a % 91)
            out.append(np.append(obs, r))
        return np.concatenate(out)

    assert np.array_equal(run(3), run(3)) and not np.array_equal(run(3), run(4))


def test_our_learner_through_the_env_matches_boidlab_train():
    config = FollowConfig(episodes=3, steps=80)
    trained = train_follow(config, seed=5)
    env = gym.make("boidlab/FollowLeader-v0", settings=["episodes=3", "steps=80"])
    policy, totals = q_learn_env(env, episodes=3, seed=5)
    np.testing.assert_array_equal(policy.weights_, trained.policy.weights_)
    np.testing.assert_array_equal(totals, trained.episode_rewards)


def test_our_learner_through_the_maze_env_matches_train_maze():
    from boidlab.tasks.maze import MazeConfig, train_maze

    trained = train_maze(MazeConfig(episodes=2, steps=60), seed=2)
    env = gym.make("boidlab/MazeFollow-v0", maze="train", settings=["episodes=2", "steps=60"])
    policy, totals = q_learn_env(env, episodes=2, seed=2)
    np.testing.assert_array_equal(policy.weights_, trained.policy.weights_)
    np.testing.assert_array_equal(totals, trained.episode_rewards)


def test_our_shared_learner_through_the_flock_env_matches_our_own_loop():
    from boidlab.envs import q_learn_parallel_env
    from boidlab.sim.learning import q_learn
    from boidlab.tasks.flock import FlockConfig, run_flock_episode

    config = FlockConfig()
    policy, totals, _ = q_learn(
        "flock-v1",
        config.q,
        2,
        seed=4,
        run=lambda p, streams: run_flock_episode(config, p, 6, streams, 50, metrics=False),
    )
    env = flock_v0.parallel_env(n_birds=6, max_steps=50)
    shared, env_totals = q_learn_parallel_env(env, episodes=2, seed=4)
    np.testing.assert_array_equal(shared.weights_, policy.weights_)
    np.testing.assert_array_equal(env_totals, totals)


def test_bad_env_arguments():
    env = gym.make("boidlab/FollowLeader-v0")
    env.reset(seed=0)
    with pytest.raises(BoidlabError, match="action"):
        env.step(91)
    with pytest.raises(BoidlabError, match="render_mode"):
        gym.make("boidlab/FollowLeader-v0", render_mode="ascii")
    with pytest.raises(BoidlabError, match="settings"):
        gym.make("boidlab/FollowLeader-v0", settings=["nope=1"])


@pytest.mark.parametrize("n_birds", [2, 3, 16])
def test_pettingzoo_parallel_api(n_birds):
    parallel_api_test(flock_v0.parallel_env(n_birds=n_birds, max_steps=40), num_cycles=60)


@pytest.mark.parametrize("n_birds", [3, 16])
def test_pettingzoo_seed(n_birds):
    parallel_seed_test(lambda: flock_v0.parallel_env(n_birds=n_birds, max_steps=40))


def test_pettingzoo_render():
    render_test(lambda render_mode=None: flock_v0.env(n_birds=5, render_mode=render_mode))


def test_flock_env_rewards_are_the_flock_reward():
    env = flock_v0.parallel_env(n_birds=4, max_steps=10)
    obs, infos = env.reset(seed=0)
    assert set(obs) == {"bird_1", "bird_2", "bird_3"}
    assert infos["bird_1"]["features"].shape == (91, 4)
    _, rewards, _, truncations, _ = env.step({a: 45 for a in env.agents})
    allowed = {-40.0, -20.0, -1.0, 1.0, 5.0, 7.0}
    assert set(rewards.values()) <= allowed and not any(truncations.values())
