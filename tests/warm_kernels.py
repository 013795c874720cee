"""Compile the kernels the tests fly into numba's disk cache, in a process of its own.

``tests/conftest.py`` starts this at the start of a session where there are two cores or
more: on a cold cache (a fresh clone, as in CI) compiling takes about as long as the
tests themselves (four minutes of CPU), and the test process runs on one core. What this
process compiles first, the tests then load from the cache; what they reach first, they
compile themselves, as without it. So it goes in the order the test files need them
(api, batch, batch_training, collective, fast, ...), leaving out what the session's
start compiles in the test process (flock-v1 in one world, the batched Reynolds step).
It changes no result: a kernel compiled here is the one the test process would have
compiled. Its output is dropped, and it stops with the session.
"""

from __future__ import annotations

import numpy as np


def main() -> None:
    from boidlab.cli.main import main as cli
    from boidlab.core.batch import FlockBatch
    from boidlab.core.world import WorldConfig, make_state
    from boidlab.features import FEATURE_SETS, fast, get_feature_set
    from boidlab.features.base import Snapshot
    from boidlab.features.flock import NEAREST
    from boidlab.mazes import builtin_maze
    from boidlab.policies import LinearQPolicy
    from boidlab.policies.couzin import CouzinConfig, couzin_step
    from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy
    from boidlab.policies.noisy import NoiseConfig
    from boidlab.policies.vicsek import VicsekConfig, vicsek_step
    from boidlab.tasks.flock import FlockConfig, evaluate_seeds, flock_v5_config
    from boidlab.training.batch import train_flock_seeds, train_noisy_runs

    rng = np.random.default_rng(0)
    world = WorldConfig()
    config = FlockConfig()
    state = make_state(
        rng.uniform(0, 120, (16, 2)), rng.uniform(0, 360, 16), np.full(16, 2.0), [0] + [3] * 15
    )
    FlockRulesPolicy(config.rules).step(state, world)  # test_api: the rules in one world
    batch = FlockBatch(
        rng.uniform(0, 120, (6, 16, 2)), rng.uniform(0, 360, (6, 16)), rng.uniform(0, 3, (6, 16))
    )
    for k in (0, 7):  # test_batch: the batched rules, metric and topological
        FlockRulesPolicy(FlockRulesConfig(topological=k)).act_batch(batch, world)
    birds = np.arange(1, 16)
    predicted = batch.positions + batch.velocities
    maze = builtin_maze("train")
    v1 = get_feature_set("flock-v1")
    v1.batch(batch, predicted, birds, world, None)  # flock-v1's batched form, which most use
    policy = LinearQPolicy(v1, np.array([-38.0, -28.0, -5.0, 1.0]))
    evaluate_seeds(config, [policy, policy], 16, [0, 1], 3)  # the batched flock-v1 decision
    for name, fs in sorted(FEATURE_SETS.items()):  # every set's batched form
        walls = maze if name.startswith(("maze", "flock-walls")) else None
        if fs.batch is not None:
            fs.batch(batch, predicted, birds, world, walls)
        fs(Snapshot.of(state, world, walls), birds)
    small = flock_v5_config(
        episodes=1, steps=5, crowd_episodes=1, crowd_size=6, follow=FlockConfig.small().follow
    )
    train_flock_seeds(small, [0, 1])  # test_batch_training
    noises = [NoiseConfig("dropout", 0.5, True), NoiseConfig("gaussian", 0.25)]
    train_noisy_runs(small, [(noises[0], 0), (noises[0], 1)])
    train_noisy_runs(small, [(noises[1], 0), (noises[1], 1)])
    positions, headings = rng.random((3, 300, 2)) * 8.0, rng.random((3, 300)) * 360.0
    vicsek_step(positions, headings, 8.0, VicsekConfig(), np.zeros(3), rng.random((3, 300)))
    couzin_step(positions[:, :40], headings[:, :40], CouzinConfig(), np.zeros((3, 40)))
    FlockRulesPolicy(FlockRulesConfig(topological=3)).act(Snapshot.of(state, world), birds, rng)
    big = rng.uniform(0.0, 300.0, (3, 700, 2))  # test_fast: the neighbourhood on the grid
    heads = rng.uniform(0.0, 360.0, (3, 700))
    fast.nearest_neighbourhood(big, big, heads, np.arange(699), NEAREST)
    fast.nearest_neighbourhood(big[0], big[0], heads[0], np.arange(699), NEAREST)
    crowd = make_state(big[0], heads[0], np.full(700, 2.0), [0] + [3] * 699)
    get_feature_set("flock-v2")(Snapshot.of(crowd, world), np.arange(1, 700))
    for task in ("split", "maze", "leaderless"):  # conftest drops this process's output
        cli(["eval", task, "--policy", "rules", "--steps", "3", "--quiet"])


if __name__ == "__main__":
    main()
