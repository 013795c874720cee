"""Greedy decisions per second of the obstacle course's learners' features: flock-walls-v4
(flock-v4 and the wall feature), flock-sight-v4 (its leader seen by line of sight and
the way round), flock-sight-v9 and flock-sight-v10 (their looks), one world of N birds
strung out behind the obstacle of the split course.

    python benchmarks/bench_split_features.py [--sizes 16 64 256] [--features NAME ...]
        [--seconds 1] [--json FILE]

One decision is one bird's features for all 91 actions and its greedy choice. The flock
stands before the obstacle, its leader beyond it, so most birds have the leader hidden
and look for the way round, as on the course's worst steps. Each size is timed on the
path boidlab takes here (compiled where numba works) and on the NumPy reference; figures
are printed, never asserted: compare ratios taken in one run, as these machines are noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from contextlib import nullcontext

import numpy as np

from bench_flock_features import seconds_per_decision_step  # beside this file
from boidlab.core import backend
from boidlab.core.world import Role, WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.io.atomic import write_text
from boidlab.tasks.split import SplitConfig, obstacle_course

FEATURE_SETS = ("flock-walls-v4", "flock-sight-v4", "flock-sight-v9", "flock-sight-v10")


def course_snapshot(n: int) -> Snapshot:
    """A flock of ``n`` (the leader first) before the course's obstacle, the leader past it."""
    config = SplitConfig()
    maze = obstacle_course(config.course)
    ox, oy, r = config.course.obstacles[0]
    rng = np.random.default_rng(0)
    depth = 20.0 * np.sqrt(n)  # birds about 20 apart
    behind = np.column_stack(
        [ox - r - 10.0 - rng.uniform(0, depth, n - 1), oy + rng.uniform(-depth, depth, n - 1) / 2]
    )
    positions = np.vstack([[ox + r + 120.0, oy], behind])
    headings = np.concatenate([[90.0], rng.uniform(45, 135, n - 1)])  # eastward
    roles = [Role.LEADER] + [Role.LEARNER] * (n - 1)
    state = make_state(positions, headings, rng.uniform(1, 3, n), roles)
    return Snapshot.of(state, WorldConfig(), maze)


def bench_features(name: str, n: int, seconds: float) -> dict[str, float]:
    """Decisions per second of ``name`` for the N - 1 followers of a flock of N."""
    snapshot = course_snapshot(n)
    fs = get_feature_set(name)
    weights = np.random.default_rng(1).normal(size=fs.n_features)
    best = seconds_per_decision_step(fs, snapshot, weights, seconds)
    return {"features": name, "n": n, "seconds_per_step": best, "decisions_per_s": (n - 1) / best}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256])
    parser.add_argument("--features", nargs="+", default=list(FEATURE_SETS), choices=FEATURE_SETS)
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    rows = []
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"Python {platform.python_version()}, NumPy {np.__version__}"
    )
    print(f"{'features':<16} {'N':>5} {'path':>9} {'decisions/s':>13}")
    for name in args.features:
        for n in args.sizes:
            for path in ("fast", "reference"):
                on_path = backend.use_reference() if path == "reference" else nullcontext()
                with on_path:
                    row = bench_features(name, n, args.seconds)
                row["path"] = path if backend.numba_usable() else "reference"
                rows.append(row)
                print(f"{name:<16} {n:>5} {row['path']:>9} {row['decisions_per_s']:>13,.0f}")
    if args.json:
        meta = {"python": platform.python_version(), "cpus": os.cpu_count()}
        write_text(args.json, json.dumps({"machine": meta, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
