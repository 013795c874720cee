"""The leader-less migrating flock: the example experiment of docs/architecture.md (one
task module, one line in the registry, this test)."""

import numpy as np

import boidlab
from boidlab.cli.main import main
from boidlab.sim.loop import fly_batch, run_episode
from boidlab.sim.seeding import Purpose, episode_streams
from boidlab.tasks.leaderless import SPEC, LeaderlessConfig, leaderless_setup


def test_the_rules_flock_migrates_together_where_random_birds_scatter():
    rules = boidlab.evaluate("leaderless", "rules", seeds=[0, 1, 2], steps=600)
    rand = boidlab.evaluate("leaderless", "random", seeds=[0, 1, 2], steps=600)
    for k in range(3):
        assert rules["groups"][k] < 1.2 < rand["groups"][k]
        assert rules["polarization"][k] > 0.9 > rand["polarization"][k]
        assert rules["separation"][k] < rand["separation"][k]


def test_the_goal_stands_still_and_is_not_measured():
    world = boidlab.make("leaderless", "rules", size=9, seed=4)
    goal = world.positions[0].copy()
    episode = world.run(200)
    np.testing.assert_array_equal(episode.positions[:, 0], np.broadcast_to(goal, (200, 2)))
    flock = boidlab.flock_metrics(episode.positions[:, 1:], episode.headings[:, 1:])
    np.testing.assert_allclose(episode.metrics["cohesion"], flock["cohesion"], rtol=1e-12)
    east = episode.positions[-1, 1:, 0].mean() - episode.positions[0, 1:, 0].mean()
    assert east > 100  # the flock goes the goal's way (east)


def _setup(config, policy, seed):
    return leaderless_setup(config, policy, 7, episode_streams(seed, Purpose.EVAL, 1)[0])


def test_a_batch_of_leaderless_runs_flies_each_as_alone():
    """Random birds exactly; the Reynolds flock's one compiled batch step to rounding
    (its documented exception: the same flock, not the same last digits)."""
    config = LeaderlessConfig()
    for name, exact in (("random", True), ("rules", False)):
        policy = SPEC.make_policy(name, config)
        flown = fly_batch(
            [_setup(config, policy, s) for s in (2, 5)], 60, metrics=True, record=True
        )
        for w, seed in enumerate((2, 5)):
            alone = run_episode(_setup(config, policy, seed), 60, record=True)
            if exact:
                np.testing.assert_array_equal(flown.positions[:, w], alone.positions)
                for metric, values in alone.metrics.items():
                    np.testing.assert_array_equal(flown.metrics[metric][w], values)
            else:
                np.testing.assert_allclose(flown.positions[:, w], alone.positions, atol=1e-8)


def test_it_is_in_the_cli_and_the_sweeps_but_trains_nothing(capsys, tmp_path):
    assert main(["eval", "leaderless", "--policy", "rules", "--steps", "50", "--json"]) == 0
    assert '"size": 17' in capsys.readouterr().out
    assert main(["train", "leaderless"]) == 2
    assert "invalid choice: 'leaderless'" in capsys.readouterr().err
    from boidlab.sweeps import parse_spec

    spec = parse_spec({"experiment": "leaderless", "seeds": 1, "grid": {"size": [5, 9]}})
    assert spec.metric == "separation" and len(spec.trials()) == 2
