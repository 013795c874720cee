"""Cost of one step of the experiments' own episodes, fast path against the reference.

    python benchmarks/bench_episodes.py [--repeats 3] [--json FILE]

What ``boidlab reproduce`` spends its time on: training the follower, the
flocking trio and the crowd stage, the maze learner, and evaluating flocks of
16, 64 and 256 and the maze followers; the Reynolds and the learned flock of 16,
flock-v2 at 256, the trio and crowd training and the maze training (10 seeds)
and the maze runs (50), also as one batch (per world and step). Each is a short
real episode (the experiments' own functions), timed with the compiled kernels
(the default) and with them switched off (the NumPy reference, the k-d tree for
neighbours), in the same run; the figure is microseconds per step, the best of
``--repeats``. Printed, never asserted: these machines are noisy, compare the
ratios.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import replace

from boidlab.bench import machine
from boidlab.core import backend
from boidlab.core.heap import keep_headroom
from boidlab.mazes import resolve_maze
from boidlab.tasks.flock import (
    FlockConfig,
    evaluate_flock,
    evaluate_rules_seeds,
    evaluate_seeds,
    make_flock_policy,
    train_flock,
)
from boidlab.tasks.follow import FollowConfig, train_follow
from boidlab.tasks.maze import (
    MazeConfig,
    evaluate_maze,
    evaluate_maze_runs,
    make_maze_policy,
    train_maze,
)
from boidlab.training.batch import train_flock_seeds, train_maze_seeds

STEPS = 400


def _best(run: Callable[[], object], steps: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times) / steps * 1e6


def episodes() -> dict[str, tuple[Callable[[], object], int]]:
    """name -> (a run of real episodes, the steps it takes)."""
    flock = FlockConfig(episodes=2, crowd_episodes=0, steps=STEPS)
    follow = FollowConfig(episodes=2, steps=STEPS)
    follower = train_follow(follow, 0).weights_file(follow, 0)
    crowd = replace(flock, episodes=1, crowd_episodes=2)
    trained = train_flock(replace(flock, episodes=1), 0, follower=follower)
    weights = trained.weights_file(flock, 0)
    maze = MazeConfig(episodes=1, steps=STEPS)
    maze_weights = train_maze(maze, 0).weights_file(maze, 0)
    test_maze = resolve_maze("test")
    runs: dict[str, tuple[Callable[[], object], int]] = {
        "train follower (2 birds)": (lambda: train_follow(follow, 1), 2 * STEPS),
        "train trio (3 birds)": (lambda: train_flock(flock, 1, follower=follower), 2 * STEPS),
        "train crowd (6 birds, + trio)": (
            lambda: train_flock(crowd, 1, follower=follower),
            3 * STEPS,
        ),
        "train maze (2 birds)": (lambda: train_maze(maze, 1), STEPS),
    }
    for name, size in (("q", 16), ("rules", 16), ("q", 64), ("q", 256), ("rules", 256)):
        policy = make_flock_policy(name, flock, weights=weights)
        runs[f"evaluate flock {name} {size}"] = (
            lambda p=policy, s=size: evaluate_flock(flock, p, s, 0, STEPS),
            STEPS,
        )
    runs["evaluate flock rules 16, 10 seeds as one batch"] = (
        lambda: evaluate_rules_seeds(flock, 16, range(10), STEPS),
        10 * STEPS,  # per world-step, to compare with the row world by world
    )
    learned = [make_flock_policy("q", flock, weights=weights) for _ in range(10)]
    runs["evaluate flock q 16, 10 seeds as one batch"] = (
        lambda: evaluate_seeds(flock, learned, 16, range(10), STEPS),
        10 * STEPS,
    )
    batch = replace(crowd, follow=replace(follow, episodes=1, steps=1))
    runs["train trio + crowd, 10 seeds as one batch"] = (
        lambda: train_flock_seeds(batch, range(10)),
        10 * 3 * STEPS,  # per world-step; the follower's 1 step is negligible
    )
    v2 = replace(flock, features="flock-v2")
    v2_weights = train_flock(replace(v2, episodes=1), 0, follower=follower).weights_file(v2, 0)
    v2_learned = [make_flock_policy("q", v2, weights=v2_weights) for _ in range(10)]
    runs["evaluate flock-v2 256"] = (
        lambda: evaluate_flock(v2, v2_learned[0], 256, 0, STEPS // 4),
        STEPS // 4,
    )
    runs["evaluate flock-v2 256, 10 seeds as one batch"] = (
        lambda: evaluate_seeds(v2, v2_learned, 256, range(10), STEPS // 4),
        10 * (STEPS // 4),
    )
    runs["train maze, 10 seeds as one batch"] = (
        lambda: train_maze_seeds(maze, range(10)),
        10 * STEPS,
    )
    for name in ("q", "rules-walls"):
        policy = make_maze_policy(name, maze, weights=maze_weights)
        runs[f"evaluate maze {name}"] = (
            lambda p=policy: evaluate_maze(maze, test_maze, p, 0, 0, steps=STEPS),
            STEPS,
        )
        starts = [(s, r) for s in range(10) for r in range(5)]
        batch_policies = [make_maze_policy(name, maze, weights=maze_weights) for _ in starts]
        runs[f"evaluate maze {name}, 50 runs as one batch"] = (
            lambda p=batch_policies, st=starts: evaluate_maze_runs(
                maze, test_maze, p, st, steps=STEPS
            ),
            len(starts) * STEPS,
        )
    return runs


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    keep_headroom()  # as the reproduction's processes keep it
    runs = episodes()
    rows = []
    for name, (run, steps) in runs.items():
        run()  # compile, warm the caches
        fast_us = _best(run, steps, args.repeats)
        with backend.use_reference():
            reference_us = _best(run, steps, args.repeats)
        rows.append({"episode": name, "fast_us": fast_us, "reference_us": reference_us})
        print(
            f"{name:46s} {fast_us:8.0f} us/step   reference {reference_us:8.0f}"
            f"   x{reference_us / fast_us:5.1f}",
            flush=True,
        )
    info = machine()
    print(", ".join(f"{k} {v}" for k, v in info.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": info, "steps": STEPS, "episodes": rows}, f, indent=1)


if __name__ == "__main__":
    main()
