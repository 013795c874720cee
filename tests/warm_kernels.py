"""Compile the kernels the tests fly into numba's disk cache, in a process of its own.

``tests/conftest.py`` starts this at the start of a session where there are two cores or
more: on a cold cache (a fresh clone, as in CI) compiling takes about as long as the
tests themselves, and the test process runs on one core. What this process compiles
first, the tests then load from the cache; what they reach first, they compile
themselves, as without it. It changes no result: a kernel compiled here is the one the
test process would have compiled. Its output is dropped, and it stops with the session.
"""

from __future__ import annotations

import numpy as np


def main() -> None:
    from boidlab.cli.main import main as cli
    from boidlab.features import get_feature_set
    from boidlab.policies import LinearQPolicy
    from boidlab.policies.flock_rules import FlockRulesPolicy
    from boidlab.policies.noisy import NoiseConfig
    from boidlab.tasks.flock import FlockConfig, evaluate_seeds, flock_v5_config
    from boidlab.training.batch import train_flock_seeds, train_noisy_runs

    config = FlockConfig()
    policy = LinearQPolicy(get_feature_set("flock-v1"), np.array([-38.0, -28.0, -5.0, 1.0]))
    evaluate_seeds(config, [policy, policy], 16, [0, 1], 3)  # the batched flock-v1 decision
    rules = FlockRulesPolicy(config.rules)
    evaluate_seeds(config, [rules, rules], 16, [0, 1], 3)
    small = flock_v5_config(
        episodes=1, steps=5, crowd_episodes=1, crowd_size=6, follow=FlockConfig.small().follow
    )
    train_flock_seeds(small, [0, 1])
    noises = [NoiseConfig("dropout", 0.5, True), NoiseConfig("gaussian", 0.25)]
    train_noisy_runs(small, [(noises[0], 0), (noises[0], 1)])
    train_noisy_runs(small, [(noises[1], 0), (noises[1], 1)])
    for task in ("split", "maze", "leaderless"):  # conftest drops this process's output
        cli(["eval", task, "--policy", "rules", "--steps", "3", "--quiet"])


if __name__ == "__main__":
    main()
