"""Stable-Baselines3 on boidlab/FollowLeader-v0, scored on boidlab's own metrics.

    pip install 'boidlab[rl]'          # stable-baselines3 (needs PyTorch: docs/envs.md)
    python examples/sb3_follow.py --algo ppo --reward band --steps 200000

Trains PPO or DQN on the follow task with the paper's reward (``--reward paper``) or the
band reward (``--reward band``: pays the ideal band the metrics count), then flies the
trained agent on the evaluation runs of ``boidlab eval follow`` (``purpose="eval"``: seed
s is ``boidlab eval follow --seed s``), and boidlab flies the same runs with a random
bird, its linear Q-learner (the shipped weights of ``boidlab train follow``, paper
reward; and one trained here on the band reward) and its rule-based follower; the follow
metrics of each are printed side by side. Its figures are in docs/envs.md.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np

import boidlab
from boidlab.envs import MONITOR_KEYS

ENV_ID = "boidlab/FollowLeader-v0"
EVAL_STEPS = 5000


def make_env(reward: str, **kwargs: Any) -> gym.Env:
    """The follow environment with the paper's (``paper``) or the band (``band``) reward."""
    return gym.make(ENV_ID, settings=[f"reward.kind={reward}"], **kwargs)


def train(
    algo: str, reward: str, steps: int, seed: int, n_envs: int = 4, rollout: int = 2048
) -> Any:
    """An SB3 ``algo`` (ppo or dqn) trained ``steps`` steps on ``n_envs`` environments
    (``rollout``: PPO's steps a rollout and environment)."""
    import torch
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    vec = make_vec_env(
        lambda: make_env(reward),
        n_envs=n_envs,
        seed=seed,
        monitor_kwargs={"info_keywords": MONITOR_KEYS[ENV_ID]},  # boidlab's metrics logged
    )
    if algo == "ppo":
        model = PPO(
            "MlpPolicy", vec, seed=seed, verbose=0, device="cpu", n_steps=rollout, batch_size=64
        )
    elif algo == "dqn":
        # The RL Baselines3 Zoo's tuned settings for CartPole-v1 (a small discrete task).
        model = DQN(
            "MlpPolicy",
            vec,
            seed=seed,
            verbose=0,
            device="cpu",
            learning_rate=2.3e-3,
            batch_size=64,
            buffer_size=100_000,
            learning_starts=min(1000, steps // 10),
            gamma=0.99,
            target_update_interval=10,
            train_freq=256,
            gradient_steps=128,
            exploration_fraction=0.16,
            exploration_final_eps=0.04,
            policy_kwargs={"net_arch": [256, 256]},
        )
    else:
        raise SystemExit(f"--algo must be ppo or dqn, got {algo!r}")
    model.set_logger(Logger(None, []))  # no log folder (SB3's default makes one in /tmp)
    model.learn(total_timesteps=steps)
    return model


def evaluate(act: Any, seeds: list[int], steps: int = EVAL_STEPS) -> dict[str, list[float]]:
    """boidlab's follow metrics of ``act(obs, info) -> action`` on ``boidlab eval
    follow``'s runs of ``seeds``, one summary a seed (the env's last ``info``)."""
    out: dict[str, list[float]] = {}
    env = make_env("paper", purpose="eval", max_steps=steps, max_episode_steps=steps)
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        truncated = False
        while not truncated:
            obs, _, _, truncated, info = env.step(act(obs, info))
        for name, value in info["episode_metrics"].items():
            out.setdefault(name, []).append(value)
    env.close()
    return out


def table(rows: dict[str, dict[str, list[float]]], steps: int) -> str:
    """The follow metrics of each policy: mean over the evaluation seeds."""
    names = ["ideal_distance", "good_follows", "crashes", "alignment_circular"]
    lines = [
        f"{'policy':32} {'in band':>9} {'good follows':>13} {'crashes':>9} {'heading diff':>13}"
    ]
    for label, scores in rows.items():
        mean = {n: float(np.mean(scores[n])) for n in names}
        lines.append(
            f"{label:32} {mean['ideal_distance'] / steps:>9.1%} {mean['good_follows']:>13.0f} "
            f"{mean['crashes']:>9.0f} {mean['alignment_circular']:>12.1f}°"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, dict[str, list[float]]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algo", default="ppo", choices=["ppo", "dqn"])
    parser.add_argument("--reward", default="band", choices=["paper", "band"])
    parser.add_argument("--steps", type=int, default=200_000, help="training steps (200000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, default=3, help="evaluation runs (3)")
    parser.add_argument("--eval-steps", type=int, default=EVAL_STEPS, help="steps a run (5000)")
    parser.add_argument("--rollout", type=int, default=2048, help="PPO n_steps per env (2048)")
    parser.add_argument(
        "--q-episodes", type=int, default=40, help="linear Q's training episodes, band reward"
    )
    parser.add_argument("--no-baselines", action="store_true", help="skip random and linear Q")
    args = parser.parse_args(argv)
    seeds = list(range(args.eval_seeds))

    start = time.perf_counter()
    model = train(args.algo, args.reward, args.steps, args.seed, rollout=args.rollout)
    wall = time.perf_counter() - start
    print(f"trained {args.algo} on the {args.reward} reward: {args.steps} steps in {wall:.0f} s")

    def agent(obs: Any, info: Any) -> int:
        return int(model.predict(obs, deterministic=True)[0])

    rows = {
        f"SB3 {args.algo.upper()} ({args.reward} reward)": evaluate(agent, seeds, args.eval_steps)
    }
    if not args.no_baselines:  # the same runs, flown by boidlab itself
        common = {"seeds": seeds, "steps": args.eval_steps}
        rows["random"] = boidlab.evaluate("follow", "random", **common)
        rows["boidlab linear Q (paper reward)"] = boidlab.evaluate("follow", "q", **common)
        banded = boidlab.train(
            "follow", seed=args.seed, episodes=args.q_episodes, reward__kind="band"
        )
        rows["boidlab linear Q (band reward)"] = boidlab.evaluate(
            "follow", "q", weights=banded.weights, **common
        )
        rows["rule-based follower"] = boidlab.evaluate("follow", "rules", **common)
    print(f"boidlab eval follow, {len(seeds)} runs of {args.eval_steps} steps:")
    print(table(rows, args.eval_steps))
    return rows


if __name__ == "__main__":
    main()
