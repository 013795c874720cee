"""The deep Q-learner (DQN): learning, files, and ``boidlab reproduce deep``."""

import json
from dataclasses import replace

import numpy as np
import pytest

from boidlab.core.errors import BoidlabError, ConfigError
from boidlab.features import get_feature_set
from conftest import assert_readable

torch = pytest.importorskip("torch")

from boidlab.policies.deep import DQNConfig, DQNPolicy, load_dqn, save_dqn  # noqa: E402
from boidlab.reports import deep as deep_reproduce  # noqa: E402
from boidlab.tasks.follow import (  # noqa: E402
    FollowConfig,
    evaluate_follow,
    make_policy,
    train_follow,
)

FS = get_feature_set("follow-v2")


def batch(seed: int = 0, b: int = 32):
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(b, FS.n_features))
    rewards = rng.normal(scale=5.0, size=b)
    next_phi = rng.normal(size=(b, 91, FS.n_features))
    return phi, rewards, next_phi


def test_one_gradient_step_reduces_the_loss_on_a_fixed_batch():
    policy = DQNPolicy(FS, DQNConfig(), seed=3, learning=True)
    data = batch()
    before = policy.loss_on(*data)
    policy.train_on(*data)
    assert policy.n_updates_ == 1
    assert policy.loss_on(*data) < before


def test_the_target_network_follows_the_online_one_every_target_every_steps():
    policy = DQNPolicy(FS, DQNConfig(target_every=3), seed=3, learning=True)
    data = batch()
    first = [p.clone() for p in policy.target.parameters()]
    for _ in range(2):
        policy.train_on(*data)
    assert all(torch.equal(a, b) for a, b in zip(first, policy.target.parameters(), strict=True))
    policy.train_on(*data)
    assert all(
        torch.equal(a, b)
        for a, b in zip(policy.online.parameters(), policy.target.parameters(), strict=True)
    )


def test_saving_and_loading_gives_the_same_q_values(tmp_path):
    policy = DQNPolicy(FS, DQNConfig(hidden=(16, 8)), seed=5, learning=True)
    policy.train_on(*batch())
    save_dqn(tmp_path / "model.json", policy, seed=5, config={"experiment": "follow"})
    loaded = load_dqn(tmp_path / "model.json", task="follow")
    phi = batch(1)[2]
    assert np.array_equal(loaded.q_from_features(phi), policy.q_from_features(phi))
    assert loaded.config.hidden == (16, 8) and loaded.n_updates_ == 1
    assert not loaded.learning and loaded.epsilon == 0.0


def test_loading_checks_the_shape_the_task_and_the_format(tmp_path):
    policy = DQNPolicy(FS, DQNConfig(hidden=(16,)), seed=5)
    path = tmp_path / "model.json"
    save_dqn(path, policy)
    with pytest.raises(BoidlabError, match="holds a follow policy"):
        load_dqn(path, task="flock")
    data = json.loads(path.read_text())
    data["dqn"]["hidden"] = [32]
    (tmp_path / "shape.json").write_text(json.dumps(data))
    with pytest.raises(BoidlabError, match="do not match hidden layers"):
        load_dqn(tmp_path / "shape.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "boidlab-weights"}))
    with pytest.raises(BoidlabError, match="is not a boidlab DQN model file"):
        load_dqn(tmp_path / "other.json")
    with pytest.raises(BoidlabError, match="no DQN model file"):
        load_dqn(tmp_path / "missing.json")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("hidden", (), "dqn.hidden"),
        ("batch_size", 0, "dqn.batch_size"),
        ("gamma", 1.5, "gamma"),
        ("warmup", -1, "dqn.warmup"),
    ],
)
def test_bad_settings_are_refused(field, value, message):
    with pytest.raises(ConfigError, match=message):
        DQNConfig(**{field: value})


def short_follow_run(seed: int) -> tuple[DQNPolicy, np.ndarray]:
    config = replace(FollowConfig(), episodes=8, steps=250)
    learner = DQNPolicy(FS, DQNConfig(warmup=100), seed=seed, epsilon=0.2, learning=True)
    result = train_follow(config, seed, learner=learner)
    return result.policy, result.episode_rewards


def test_a_short_training_run_beats_random_on_the_follow_task():
    policy, _ = short_follow_run(seed=0)
    assert not policy.learning and policy.epsilon == 0.0 and policy.n_updates_ > 0
    config = FollowConfig()
    learned = evaluate_follow(config, policy, seed=0, steps=1000).metrics
    rand = evaluate_follow(config, make_policy("random", config), seed=0, steps=1000).metrics
    assert learned["good_follows"].sum() > rand["good_follows"].sum()


def test_the_same_seed_trains_the_same_network():
    a, ra = short_follow_run(seed=2)
    b, rb = short_follow_run(seed=2)
    assert np.array_equal(ra, rb)
    for pa, pb in zip(a.online.parameters(), b.online.parameters(), strict=True):
        assert torch.equal(pa, pb)


def test_reproduce_deep_writes_tables_curves_and_models(tmp_path, monkeypatch, figures):
    small = deep_reproduce.DeepScale(follow=(2, 60), flock=(1, 60), maze=(1, 150))
    monkeypatch.setattr(deep_reproduce, "DEFAULT_SCALE", small)
    monkeypatch.setattr(deep_reproduce, "EVAL_STEPS", 100)
    monkeypatch.setattr(deep_reproduce, "MAZE_RUNS", 1)
    original = deep_reproduce.task_config

    def tiny(task, scale):
        config = original(task, scale)
        if task == "flock":
            config = replace(config, crowd_episodes=1, follow=replace(config.follow, episodes=1))
        return config

    monkeypatch.setattr(deep_reproduce, "task_config", tiny)
    results, section = deep_reproduce.reproduce_deep(
        tmp_path / "deep", [0, 1], progress=False, dqn=DQNConfig(warmup=20)
    )
    assert set(results["tasks"]) == {"follow", "flock", "maze"}
    for task, by in results["tasks"].items():
        assert set(by) == {"linear", "dqn", "rules"}
        assert len(by["dqn"][deep_reproduce.METRICS[task][0]]["per_seed"]) == 2
        assert (tmp_path / "deep" / f"learning_{task}.png").exists()
        training = results["training"][task]["dqn"]
        assert training["parameters"] > 1000 and training["gradient_steps"] > 0
    assert results["training"]["flock"]["linear"]["env_steps"] == 120  # trio + crowd
    assert "### Flock of 16 (100 steps)" in section and "DQN against linear" in section
    model = load_dqn(tmp_path / "deep" / "weights" / "maze_dqn_seed1.json", task="maze")
    assert model.feature_set.name == "maze-v1+bias"
    assert json.loads((tmp_path / "deep" / "weights" / "follow_linear_seed0.json").read_text())[
        "features"
    ] == ("follow-v2")
    assert figures
    for name, fig in figures.items():
        assert_readable(name, fig)


def test_train_and_eval_a_dqn_from_the_command_line(tmp_path, capsys):
    from boidlab.cli.main import main

    out = tmp_path / "dqn"
    argv = ["train", "follow", "--learner", "dqn", "--episodes", "2", "--steps", "80"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    assert (out / "model.json").exists() and (out / "learning_curve.csv").exists()
    assert not (out / "weights.json").exists()
    capsys.readouterr()
    model = str(out / "model.json")
    assert main(["eval", "follow", "--policy", "dqn", "--weights", model, "--steps", "50"]) == 0
    assert "follow: policy dqn, 50 steps" in capsys.readouterr().out
    assert main(["eval", "maze", "--policy", "dqn", "--weights", model, "--steps", "50"]) == 2
    assert "holds a follow policy" in capsys.readouterr().err
    assert main(["eval", "follow", "--policy", "dqn", "--steps", "50"]) == 2
    assert "the dqn policy needs --weights FILE" in capsys.readouterr().err
    assert main(["train", "follow", "--learner", "deep", "--out", str(tmp_path / "x")]) == 2
    assert "--learner must be linear or dqn, got 'deep'" in capsys.readouterr().err
