"""One Stable-Baselines3 PPO policy shared by every bird of flock_v0, through SuperSuit.

    pip install 'boidlab[rl]'          # stable-baselines3 and supersuit (PyTorch: docs/envs.md)
    python examples/supersuit_flock.py --reward cohesive --steps 300000

SuperSuit turns the PettingZoo flock into a vector of single-agent environments (one a
bird), so one PPO policy learns from every bird's experience. The trained flock, a
random one and boidlab's linear Q-learner (the shipped weights of ``boidlab train
flock``) then fly the evaluation runs of ``boidlab eval flock`` (``purpose="eval"``) and
the flock metrics of each are printed side by side. Figures: docs/envs.md.

Seeding: with SB3 2.x, ``PPO(..., seed=s)`` on SuperSuit's vector fails
(``'ConcatVecEnv' object has no attribute 'seed'``, a SuperSuit bug). The workaround
used here: ``seed=None``, seed PyTorch yourself, and reset SuperSuit's vector with the
seed once before learning.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import boidlab
from boidlab.envs import flock_v0

METRICS = ("cohesion", "separation", "alignment_circular", "polarization", "groups")


def make_vec(n_birds: int, reward: str, n_envs: int, seed: int) -> Any:
    """SuperSuit's vector of ``n_envs`` flocks, one environment a bird, for SB3."""
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor

    env = flock_v0.parallel_env(n_birds=n_birds, settings=[f"reward.kind={reward}"])
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, n_envs, num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=seed)  # the workaround: seed SuperSuit's vector itself
    return VecMonitor(vec, info_keywords=METRICS)


def train(n_birds: int, reward: str, steps: int, seed: int, n_envs: int = 2, **ppo: Any) -> Any:
    """A shared PPO policy trained ``steps`` agent-steps (every bird's steps count)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    torch.manual_seed(seed)  # PPO(seed=...) fails on SuperSuit's vector (see above)
    vec = make_vec(n_birds, reward, n_envs, seed)
    rollout = ppo.pop("n_steps", 256)
    batch = max(rollout * vec.num_envs // 4, 2)  # four minibatches a rollout
    model = PPO(
        "MlpPolicy", vec, seed=None, verbose=0, device="cpu", n_steps=rollout, batch_size=batch
    )
    model.set_logger(Logger(None, []))  # no log folder (SB3's default makes one in /tmp)
    model.learn(total_timesteps=steps)
    return model


def evaluate_model(model: Any, n_birds: int, seeds: list[int], steps: int) -> dict:
    """The flock metrics of the shared policy on ``boidlab eval flock``'s runs."""
    out: dict[str, list[float]] = {}
    env = flock_v0.parallel_env(n_birds=n_birds, purpose="eval", max_cycles=steps)
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        infos: dict[str, Any] = {}
        while env.agents:
            agents = list(env.agents)
            actions, _ = model.predict(np.stack([obs[a] for a in agents]), deterministic=True)
            obs, _, _, _, infos = env.step(dict(zip(agents, map(int, actions), strict=True)))
        for name, value in infos["bird_1"]["episode_metrics"].items():
            out.setdefault(name, []).append(value)
    return out


def table(rows: dict[str, dict[str, list[float]]]) -> str:
    """Each policy's flock metrics, mean over the evaluation runs."""
    head = f"{'policy':34}" + "".join(f"{m:>20}" for m in METRICS)
    lines = [head]
    for label, scores in rows.items():
        lines.append(f"{label:34}" + "".join(f"{np.mean(scores[m]):>20.3f}" for m in METRICS))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, dict[str, list[float]]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--birds", type=int, default=16, help="flock size, leader included")
    parser.add_argument("--reward", default="cohesive", choices=["paper", "cohesive"])
    parser.add_argument("--steps", type=int, default=300_000, help="agent-steps (300000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, default=3, help="evaluation runs (3)")
    parser.add_argument("--eval-steps", type=int, default=1000, help="steps a run (1000)")
    parser.add_argument("--rollout", type=int, default=256, help="PPO n_steps per env (256)")
    parser.add_argument("--no-baselines", action="store_true", help="skip random and linear Q")
    args = parser.parse_args(argv)
    seeds = list(range(args.eval_seeds))

    start = time.perf_counter()
    model = train(args.birds, args.reward, args.steps, args.seed, n_steps=args.rollout)
    wall = time.perf_counter() - start
    print(f"trained shared PPO ({args.reward} reward): {args.steps} agent-steps in {wall:.0f} s")
    rows = {
        f"SB3 PPO, shared ({args.reward} reward)": evaluate_model(
            model, args.birds, seeds, args.eval_steps
        )
    }
    if not args.no_baselines:
        common = {"seeds": seeds, "steps": args.eval_steps, "size": args.birds}
        rows["random"] = boidlab.evaluate("flock", "random", **common)
        rows["boidlab linear Q (shipped weights)"] = boidlab.evaluate("flock", "q", **common)
        rows["Reynolds rules"] = boidlab.evaluate("flock", "rules", **common)
    print(f"boidlab eval flock --size {args.birds}, {len(seeds)} runs of {args.eval_steps} steps:")
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
