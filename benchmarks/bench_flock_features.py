"""Greedy decisions per second of the flock learners' features: flock-v1 (the paper's),
flock-v3, flock-v4 (its neighbourhood the 7 nearest birds), flock-v5 (flock-v4 and its
leader's closeness), flock-v7 (flock-v5, its crash features to the others moved by the
local flow), flock-v8 (flock-v7's, its closeness features soft) and flock-v9 (flock-v8's,
its pull to the leader grown with the distance), one world of N birds.

    python benchmarks/bench_flock_features.py [--sizes 16 256 4096] [--seconds 1] [--json FILE]

One decision is one bird's features for all 91 actions and its greedy choice (a dot
product and an argmax), on the path boidlab takes here (compiled where numba works).
The flock is a disc of birds 20 apart on average, random headings; it does not move,
so every repeat times the same work. Figures are printed, never asserted: compare
ratios taken in one run, as these machines are noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from boidlab.core.world import Role, WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import FeatureSet, Snapshot

FEATURE_SETS = (
    "flock-v1",
    "flock-v3",
    "flock-v4",
    "flock-v5",
    "flock-v7",
    "flock-v8",
    "flock-v9",
)


def bench_features(name: str, n: int, seconds: float) -> dict[str, float]:
    """Decisions per second of ``name`` for the N - 1 followers of a flock of N."""
    rng = np.random.default_rng(0)
    radius = 20.0 * np.sqrt(n / np.pi)
    angle, r = rng.uniform(0, 2 * np.pi, n), radius * np.sqrt(rng.uniform(0, 1, n))
    positions = np.stack([r * np.cos(angle), r * np.sin(angle)], axis=1)
    roles = [Role.LEADER] + [Role.LEARNER] * (n - 1)
    state = make_state(positions, rng.uniform(0, 360, n), rng.uniform(1, 3, n), roles)
    snapshot = Snapshot.of(state, WorldConfig())
    fs = get_feature_set(name)
    weights = rng.normal(size=fs.n_features)
    best = seconds_per_decision_step(fs, snapshot, weights, seconds)
    return {"features": name, "n": n, "seconds_per_step": best, "decisions_per_s": (n - 1) / best}


def seconds_per_decision_step(
    fs: FeatureSet, snapshot: Snapshot, weights: np.ndarray, seconds: float
) -> float:
    """The best of 3 timings (a third of ``seconds`` each) of every follower's greedy
    decision on ``fs``'s features in ``snapshot`` (bird 0 leads), after a warm-up."""
    birds = np.arange(1, snapshot.state.positions.shape[0])
    np.argmax(fs(snapshot, birds) @ weights, axis=1)  # warm-up (compilation)
    best = np.inf
    for _ in range(3):
        repeats, start = 0, time.perf_counter()
        while True:
            np.argmax(fs(snapshot, birds) @ weights, axis=1)
            repeats += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds / 3 and repeats >= 2:
                break
        best = min(best, elapsed / repeats)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 256, 4096])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    rows = [bench_features(f, n, args.seconds) for n in args.sizes for f in FEATURE_SETS]
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"Python {platform.python_version()}, NumPy {np.__version__}"
    )
    print(f"{'birds':>6} " + " ".join(f"{f:>12}" for f in FEATURE_SETS) + "   (decisions/s)")
    for n in args.sizes:
        cells = [r["decisions_per_s"] for r in rows if r["n"] == n]
        print(f"{n:>6} " + " ".join(f"{c:>12.0f}" for c in cells))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
