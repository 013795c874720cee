"""Standard environment APIs: Gymnasium and PettingZoo.

Importing this module registers ``boidlab/FollowLeader-v0`` and
``boidlab/MazeFollow-v0`` with Gymnasium; the flock is the PettingZoo
``boidlab.envs.flock_v0.parallel_env``. :func:`q_learn_env` trains boidlab's
own linear Q-learner through a Gymnasium environment and gets, from the same
seed, the same weights as ``boidlab train``; :func:`q_learn_parallel_env` does
the same for the flock, one policy shared by every agent.
"""

from __future__ import annotations

import gymnasium as gym

from boidlab.envs.training import q_learn_env, q_learn_parallel_env

ENV_IDS = ("boidlab/FollowLeader-v0", "boidlab/MazeFollow-v0")


def _register() -> None:
    entry = {
        "boidlab/FollowLeader-v0": "boidlab.envs.follow:FollowLeaderEnv",
        "boidlab/MazeFollow-v0": "boidlab.envs.follow:MazeFollowEnv",
    }
    for env_id, entry_point in entry.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, disable_env_checker=True)


_register()

__all__ = ["ENV_IDS", "q_learn_env", "q_learn_parallel_env"]
