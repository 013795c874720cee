"""Standard environment APIs: Gymnasium and PettingZoo.

``import boidlab`` registers ``boidlab/FollowLeader-v0`` and ``boidlab/MazeFollow-v0``
with Gymnasium (this module does it, and imports nothing else of boidlab's); the flock is
the PettingZoo ``boidlab.envs.flock_v0.parallel_env``. :func:`q_learn_env` trains
boidlab's own linear Q-learner through a Gymnasium environment and gets, from the same
seed, the same weights as ``boidlab train``; :func:`q_learn_parallel_env` does the same
for the flock, one policy shared by every agent. docs/envs.md has the details.
"""

from __future__ import annotations

import importlib
from typing import Any

ENV_IDS = ("boidlab/FollowLeader-v0", "boidlab/MazeFollow-v0")

EPISODE_STEPS = {"boidlab/FollowLeader-v0": 400, "boidlab/MazeFollow-v0": 1200}
"""Each environment's registered ``max_episode_steps``: its training episode's length."""

_TASKS = {"boidlab/FollowLeader-v0": "follow", "boidlab/MazeFollow-v0": "maze"}

_ENTRY_POINTS = {
    "boidlab/FollowLeader-v0": "boidlab.envs.follow:FollowLeaderEnv",
    "boidlab/MazeFollow-v0": "boidlab.envs.follow:MazeFollowEnv",
}


def register() -> None:
    """Register boidlab's Gymnasium environments (once; ``import boidlab`` calls it)."""
    import gymnasium as gym

    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry_point,
                max_episode_steps=EPISODE_STEPS[env_id],
                disable_env_checker=True,
            )


register()

_LAZY = {"q_learn_env": "boidlab.envs.training", "q_learn_parallel_env": "boidlab.envs.training"}


def __getattr__(name: str) -> Any:
    """The learners and :data:`MONITOR_KEYS`, made when first used (registering stays
    light). ``MONITOR_KEYS``: the episode summary's keys in each environment's last
    ``info`` of an episode (its task's metrics, as ``boidlab eval`` prints them), for
    ``stable_baselines3.common.monitor.Monitor(env, info_keywords=MONITOR_KEYS[env_id])``."""
    if name == "MONITOR_KEYS":
        from boidlab.tasks.registry import TASKS

        return {env_id: tuple(TASKS[task].metrics) for env_id, task in _TASKS.items()}
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'boidlab.envs' has no attribute {name!r}")


__all__ = [
    "ENV_IDS",
    "EPISODE_STEPS",
    "MONITOR_KEYS",
    "q_learn_env",
    "q_learn_parallel_env",
    "register",
]
