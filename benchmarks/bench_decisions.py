"""Agent-decisions per second of the NumPy linear Q step: features for all 91 actions,
epsilon-greedy choice and the TD update, for N = 16, 256 and 4096 learners.

    python benchmarks/bench_decisions.py [--sizes 16 256 4096] [--seconds 2] [--json FILE]

Every learner follows one leader (follow-v2 features); one decision is one
bird choosing one action and updating the shared weights. Figures are printed,
never asserted: compare ratios taken in one run, as these machines are noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from boidlab.core.heap import keep_headroom
from boidlab.core.leaders import LeaderConfig, make_leader_path
from boidlab.core.world import Role, WorldConfig, integrate, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.policies import LinearQPolicy
from boidlab.rewards import FollowReward
from boidlab.sim.seeding import Purpose, episode_streams


def bench_q_step(n: int, seconds: float, features: str = "follow-v2") -> dict[str, float]:
    """Time the full learning step for ``n`` learners; returns decisions and steps per second."""
    world = WorldConfig()
    (streams,) = episode_streams(0, Purpose.EVAL, 1)
    path = make_leader_path(LeaderConfig(), world)
    leader_pos, _ = path.start(streams.leader)
    rng = streams.init
    spread = np.sqrt(n) * 15.0  # about 10 birds within 30 units of each other
    positions = np.vstack([leader_pos, leader_pos + rng.normal(0, spread, (n, 2))])
    state = make_state(
        positions,
        rng.uniform(0, 360, n + 1),
        np.full(n + 1, 2.0),
        [Role.LEADER] + [Role.LEARNER] * n,
    )
    birds = np.arange(1, n + 1)
    policy = LinearQPolicy(get_feature_set(features), epsilon=0.2, learning=True)
    reward = FollowReward()
    steps = 0
    start = time.perf_counter()
    while True:
        snap = Snapshot.of(state, world)
        controls = policy.act(snap, birds, streams.policy)
        turns = np.zeros(n + 1)
        dspeed = np.zeros(n + 1)
        turns[0], dspeed[0] = path.control(
            state.positions[0], state.headings[0], 2.0, streams.leader
        )
        turns[birds], dspeed[birds] = controls.turns, controls.speed_changes
        after = integrate(state, turns, dspeed, world.max_speed)
        d0 = np.linalg.norm(state.positions[birds] - state.positions[0], axis=1)
        d1 = np.linalg.norm(after.positions[birds] - after.positions[0], axis=1)
        policy.observe(reward(d0, d1, world.crash_radius))
        state = after
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and steps >= 3:
            break
    return {
        "n": n,
        "steps": steps,
        "seconds": elapsed,
        "decisions_per_s": n * steps / elapsed,
        "steps_per_s": steps / elapsed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 256, 4096])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per size")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    keep_headroom()  # as boidlab bench keeps it
    rows = [bench_q_step(n, args.seconds) for n in args.sizes]
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"Python {platform.python_version()}, NumPy {np.__version__}"
    )
    print(f"{'learners':>9} {'steps/s':>10} {'decisions/s':>13}")
    for r in rows:
        print(f"{r['n']:>9} {r['steps_per_s']:>10.0f} {r['decisions_per_s']:>13.0f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"implementation": "numpy", "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
