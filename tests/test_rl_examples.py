"""The examples for the RL libraries (examples/), each through its whole code path in a
few hundred steps: train, fly boidlab's evaluation runs, print the table. Skipped
without the ``[rl]`` extra (stable-baselines3, supersuit)."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _example(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_sb3_follow_example(algo, capsys):
    pytest.importorskip("stable_baselines3")
    example = _example("sb3_follow")
    args = ["--algo", algo, "--steps", "128", "--rollout", "32", "--q-episodes", "1"]
    rows = example.main([*args, "--eval-seeds", "1", "--eval-steps", "40"])
    out = capsys.readouterr().out
    assert f"SB3 {algo.upper()} (band reward)" in out and "boidlab linear Q" in out
    assert len(rows) == 5
    for scores in rows.values():
        assert 0 <= scores["ideal_distance"][0] <= 40


def test_supersuit_flock_example(capsys):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    example = _example("supersuit_flock")
    args = ["--birds", "4", "--steps", "192", "--rollout", "16", "--eval-steps", "30"]
    rows = example.main([*args, "--eval-seeds", "1"])
    out = capsys.readouterr().out
    assert "SB3 PPO, shared (cohesive reward)" in out and "Reynolds rules" in out
    for scores in rows.values():
        assert scores["polarization"][0] <= 1.0 + 1e-9


def test_supersuit_seeding_workaround_gives_the_same_flock_twice():
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    import numpy as np

    example = _example("supersuit_flock")
    first, second = (example.make_vec(4, "cohesive", 1, seed=3) for _ in range(2))
    np.testing.assert_array_equal(first.reset(), second.reset())
