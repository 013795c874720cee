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
    env = flock_v0.parallel_env(n_birds=4, max_steps=10, info_features=True)
    obs, infos = env.reset(seed=0)
    assert set(obs) == {"bird_1", "bird_2", "bird_3"}
    assert infos["bird_1"]["features"].shape == (91, 4)
    _, rewards, _, truncations, _ = env.step({a: 45 for a in env.agents})
    allowed = {-40.0, -20.0, -1.0, 1.0, 5.0, 7.0}
    assert set(rewards.values()) <= allowed and not any(truncations.values())


# The ecosystem's checkers, warnings as errors.

import subprocess  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

from pettingzoo.test import api_test, max_cycles_test  # noqa: E402

from boidlab.api import evaluate  # noqa: E402
from boidlab.envs import EPISODE_STEPS, MONITOR_KEYS  # noqa: E402


@pytest.fixture
def strict():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", category=DeprecationWarning)  # the libraries' own
        yield


@pytest.mark.parametrize("env_id", boidlab.envs.ENV_IDS)
def test_gymnasium_checker_without_warnings(env_id, strict):
    env = gym.make(env_id, max_steps=30)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", boidlab.envs.ENV_IDS)
def test_sb3_checker_without_warnings(env_id, strict):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, max_steps=30)
    sb3_checker.check_env(env, warn=True)


def test_pettingzoo_checkers_without_warnings(strict):
    parallel_api_test(flock_v0.parallel_env(n_birds=5, max_cycles=30), num_cycles=40)
    parallel_seed_test(lambda: flock_v0.parallel_env(n_birds=5, max_cycles=30))
    max_cycles_test(flock_v0)
    render_test(lambda render_mode=None: flock_v0.env(n_birds=4, render_mode=render_mode))
    api_test(flock_v0.env(n_birds=5, max_cycles=30), num_cycles=40)


def test_registered_on_import_boidlab_with_episode_lengths():
    code = (
        "import boidlab, gymnasium as gym\n"
        "for i in ('boidlab/FollowLeader-v0', 'boidlab/MazeFollow-v0'):\n"
        "    print(gym.make(i).spec.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["400", "1200"]
    assert EPISODE_STEPS == {"boidlab/FollowLeader-v0": 400, "boidlab/MazeFollow-v0": 1200}


def test_follow_eval_mode_is_boidlab_eval_and_info_sums_to_it():
    config = FollowConfig.small()
    trained = train_follow(config, seed=1)
    weights = trained.weights_file(config, 1)
    steps = 300
    expected = evaluate("follow", "q", weights=weights, seeds=[7], steps=steps, config=config)
    env = gym.make(
        "boidlab/FollowLeader-v0",
        settings=["episodes=2", "steps=50"],
        purpose="eval",
        info_features=True,
        max_steps=steps,
        max_episode_steps=steps,
    )
    policy, rng = trained.policy, np.random.default_rng(0)

    def greedy(obs, info):
        return int(policy.act_on_features(info["features"][None], rng).actions[0])

    _, infos = _fly_from(env, 7, greedy, steps)
    last = infos[-1]
    for name, values in expected.items():
        assert last["episode_metrics"][name] == values[0], name
        assert last[name] == values[0]
    per_step = [i["metrics"] for i in infos[1:]]
    assert sum(m["ideal_distance"] for m in per_step) == expected["ideal_distance"][0]
    assert sum(m["crashes"] for m in per_step) == expected["crashes"][0]
    assert sum(i["in_band"] for i in infos[1:]) == expected["ideal_distance"][0]
    assert set(MONITOR_KEYS["boidlab/FollowLeader-v0"]) <= set(last)


def _fly_from(env, seed, act, steps):
    obs, info = env.reset(seed=seed)
    seen, infos = [obs], [info]
    for _ in range(steps):
        obs, _, _, truncated, info = env.step(act(obs, info))
        seen.append(obs)
        infos.append(info)
        if truncated:
            break
    return np.array(seen), infos


def test_reset_option_purpose_eval_equals_make_argument():
    made = gym.make("boidlab/FollowLeader-v0", purpose="eval", max_steps=20)
    switched = gym.make("boidlab/FollowLeader-v0", max_steps=20)
    a, _ = made.reset(seed=4)
    b, _ = switched.reset(seed=4, options={"purpose": "eval"})
    c, _ = switched.reset(seed=4, options={"purpose": "train"})
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert switched.unwrapped.purpose == "train"


def test_flock_eval_mode_is_boidlab_eval():
    steps = 120
    expected = evaluate("flock", "random", seeds=[5], steps=steps, size=6)
    env = flock_v0.parallel_env(n_birds=6, purpose="eval", max_cycles=steps)
    env.reset(seed=5)
    infos = None
    while env.agents:
        draws = env.np_random.integers(0, 91, size=len(env.agents))  # as RandomPolicy draws
        _, _, _, _, infos = env.step(dict(zip(env.agents, map(int, draws), strict=True)))
    summary = infos["bird_1"]["episode_metrics"]
    for name, values in expected.items():
        assert summary[name] == pytest.approx(values[0], rel=1e-12, abs=1e-12), name


def test_maze_eval_mode_is_boidlab_eval():
    steps = 80
    expected = evaluate("maze", "random", seeds=[2], steps=steps, maze="test")
    env = gym.make("boidlab/MazeFollow-v0", maze="test", purpose="eval", max_steps=steps)
    env.reset(seed=2)
    truncated, info = False, {}
    while not truncated:
        draw = int(env.unwrapped.np_random.integers(0, 91, size=1)[0])
        _, _, _, truncated, info = env.step(draw)
    for name, values in expected.items():
        assert info["episode_metrics"][name] == pytest.approx(values[0], rel=1e-12), name
    assert isinstance(info["wall_touch"], bool)


def test_observations_stay_in_their_boxes():
    """Random and learned birds, far and near: every observation (and the flock's
    state) inside its Box."""
    config = FollowConfig.small()
    policy = train_follow(config, seed=0).policy
    rng = np.random.default_rng(1)
    follow = gym.make("boidlab/FollowLeader-v0", max_steps=400, info_features=True)
    for act in (
        lambda o, i: int(rng.integers(91)),
        lambda o, i: 42,  # no turn, slowing to a stop: the leader leaves it far behind
        lambda o, i: int(policy.act_on_features(i["features"][None], rng).actions[0]),
    ):
        seen, _ = _fly_from(follow, 2, act, 400)
        space = follow.observation_space
        assert np.all(seen >= space.low) and np.all(seen <= space.high)
    small = gym.make("boidlab/FollowLeader-v0", max_steps=400, settings=["world.crash_radius=5"])
    far = np.hypot(*_fly_from(small, 2, lambda o, i: 42, 400)[0][:, :2].T)
    assert np.isclose(far.max(), 20.0, rtol=1e-5)  # capped (100 units away), not unbounded
    maze = gym.make("boidlab/MazeFollow-v0", max_steps=300)
    seen, _ = _fly_from(maze, 1, lambda o, i: int(rng.integers(91)), 300)
    assert np.all(seen >= maze.observation_space.low) and np.all(
        seen <= maze.observation_space.high
    )
    flock = flock_v0.parallel_env(n_birds=8, max_cycles=300)
    flock.reset(seed=0)
    while flock.agents:
        obs, *_ = flock.step({a: int(rng.integers(91)) for a in flock.agents})
        space = flock.observation_space("bird_1")
        assert all(space.contains(o) for o in obs.values())
        if flock.agents:
            assert flock.state_space.contains(flock.state())


def test_info_features_only_when_asked():
    env = gym.make("boidlab/FollowLeader-v0", max_steps=5)
    _, info = env.reset(seed=0)
    assert "features" not in info
    assert {"step", "distance", "in_band", "crash", "metrics"} <= set(info)
    flock = flock_v0.parallel_env(n_birds=4, info_features=True)
    _, infos = flock.reset(seed=0)
    assert infos["bird_1"]["features"].shape[0] == 91


def test_different_seeds_different_episodes():
    for env_id in boidlab.envs.ENV_IDS:
        env = gym.make(env_id, max_steps=5)
        firsts = [env.reset(seed=s)[0] for s in range(12)]
        distinct = {f.tobytes() for f in firsts}
        assert len(distinct) == 12, env_id


def test_bad_reset_options_and_arguments():
    env = gym.make("boidlab/FollowLeader-v0")
    with pytest.raises(BoidlabError, match="no option 'purpse'"):
        env.reset(seed=0, options={"purpse": "eval"})
    with pytest.raises(BoidlabError, match="purpose"):
        env.reset(seed=0, options={"purpose": "test"})
    with pytest.raises(BoidlabError, match="purpose"):
        gym.make("boidlab/FollowLeader-v0", purpose="evaluate")
    with pytest.raises(BoidlabError, match="max_steps"):
        gym.make("boidlab/FollowLeader-v0", max_steps=0)
    with pytest.raises(BoidlabError, match="another name"):
        flock_v0.parallel_env(max_cycles=5, max_steps=6)
    with pytest.raises(BoidlabError, match="reset"):
        flock_v0.parallel_env().state()
    assert flock_v0.parallel_env(max_steps=7).max_cycles == 7


def test_render_mode_without_pygame_fails_at_construction(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "pygame" else real(name, *a)
    )
    with pytest.raises(BoidlabError, match="pygame-ce"):
        gym.make("boidlab/FollowLeader-v0", render_mode="rgb_array")
    with pytest.raises(BoidlabError, match="pygame-ce"):
        flock_v0.parallel_env(render_mode="human")


def test_flock_state_space():
    env = flock_v0.parallel_env(n_birds=5)
    env.reset(seed=1)
    state = env.state()
    assert state.shape == env.state_space.shape == (20,)
    assert np.allclose(state[:2], 0.0)  # the leader, relative to itself
