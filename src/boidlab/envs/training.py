"""boidlab's linear Q-learner, trained through a Gymnasium environment."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.policies import LinearQPolicy, QConfig


def q_learn_env(
    env: Any, episodes: int, seed: int, q: QConfig | None = None
) -> tuple[LinearQPolicy, NDArray[np.float64]]:
    """Q-learn over ``episodes`` episodes of ``env`` (a boidlab Gymnasium env).

    The learner acts on ``info["features"]`` and explores with the
    environment's own generator (``env.unwrapped.np_random``, the episode's
    policy stream), so that ``reset(seed=seed)`` followed by plain ``reset()``
    replays exactly the episodes of ``boidlab train``: same seed, same weights.
    Returns the greedy policy and each episode's total reward. It turns the
    environment's ``info_features`` on: they are what the learner acts on.
    """
    base = env.unwrapped
    base.info_features = True
    q = q or base.config.q
    policy = LinearQPolicy(base.feature_set, epsilon=q.epsilon, config=q, learning=True)
    totals = np.zeros(episodes)
    for e in range(episodes):
        _, info = env.reset(seed=seed if e == 0 else None)
        done = False
        rewards: list[float] = []
        while not done:
            controls = policy.act_on_features(info["features"][None], base.np_random)
            assert controls.actions is not None
            _, reward, terminated, truncated, info = env.step(int(controls.actions[0]))
            policy.observe(np.array([reward]))
            rewards.append(reward)
            done = terminated or truncated
        totals[e] = np.sum(np.array(rewards))  # summed as boidlab's loop sums them
        policy.end_episode_on_features(info["features"][None])
    policy.learning = False
    policy.epsilon = 0.0
    return policy, totals


def q_learn_parallel_env(
    env: Any, episodes: int, seed: int, q: QConfig | None = None
) -> tuple[LinearQPolicy, NDArray[np.float64]]:
    """Q-learn one linear policy shared by every agent of the flock ParallelEnv.

    The agents act on their ``infos[agent]["features"]`` and explore with the
    environment's generator, like :func:`q_learn_env`: the same seed gives the
    same weights as boidlab's own loop over a flock of the same size. Returns
    the greedy policy and each episode's total reward over all agents (it turns the
    environment's ``info_features`` on).
    """
    env.info_features = True
    q = q or env.config.q
    policy = LinearQPolicy(env.feature_set, epsilon=q.epsilon, config=q, learning=True)
    totals = np.zeros(episodes)
    for e in range(episodes):
        _, infos = env.reset(seed=seed if e == 0 else None)
        agents = list(env.agents)
        step_totals: list[float] = []
        while env.agents:
            phi = np.stack([infos[a]["features"] for a in agents])
            controls = policy.act_on_features(phi, env.np_random)
            assert controls.actions is not None
            actions = dict(zip(agents, map(int, controls.actions), strict=True))
            _, rewards, _, _, infos = env.step(actions)
            r = np.array([rewards[a] for a in agents])
            policy.observe(r)
            step_totals.append(float(r.sum()))
        policy.end_episode_on_features(np.stack([infos[a]["features"] for a in agents]))
        totals[e] = np.sum(np.array(step_totals))
    policy.learning = False
    policy.epsilon = 0.0
    return policy, totals
