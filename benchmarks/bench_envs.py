"""Steps per second of the Gymnasium and PettingZoo environments, with and without the
learners' features in ``info``.

    python benchmarks/bench_envs.py [--seconds 2] [--json FILE]

One environment step of FollowLeader-v0, MazeFollow-v0 and flock_v0 (16 and 64 birds),
random actions, timed over ``--seconds`` after a short warm-up; ``info_features=True``
adds the feature vectors of all 91 actions that boidlab's linear Q-learner acts on
(what every step computed before they were made optional). Printed, never asserted:
these machines are noisy, compare the ratios taken in one run.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import boidlab.envs  # noqa: F401 - registers the environments
from boidlab.bench import machine
from boidlab.envs import flock_v0


def _gym_step(env_id: str, features: bool) -> Callable[[], object]:
    env = gym.make(env_id, info_features=features, max_episode_steps=-1, max_steps=10**7)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    return lambda: env.step(int(rng.integers(91)))


def _flock_step(n: int, features: bool) -> Callable[[], object]:
    env = flock_v0.parallel_env(n_birds=n, info_features=features, max_cycles=10**7)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = list(env.agents)

    def step() -> object:
        draws = map(int, rng.integers(0, 91, len(agents)))
        return env.step(dict(zip(agents, draws, strict=True)))

    return step


def _rate(step: Callable[[], object], seconds: float) -> float:
    for _ in range(20):
        step()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        n += 1
    return n / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="timing per case (2)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    cases = {
        "FollowLeader-v0": lambda f: _gym_step("boidlab/FollowLeader-v0", f),
        "MazeFollow-v0": lambda f: _gym_step("boidlab/MazeFollow-v0", f),
        "flock_v0, 16 birds": lambda f: _flock_step(16, f),
        "flock_v0, 64 birds": lambda f: _flock_step(64, f),
    }
    print(machine())
    print(f"{'environment':22} {'steps/s':>10} {'with features':>14} {'ratio':>7}")
    out: dict[str, float] = {}
    for name, make in cases.items():
        plain = _rate(make(False), args.seconds)
        featured = _rate(make(True), args.seconds)
        out[name], out[name + ", info_features"] = plain, featured
        print(f"{name:22} {plain:>10.0f} {featured:>14.0f} {plain / featured:>6.1f}x")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
