"""The training loop every experiment shares: episodes of online linear Q-learning."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.features import get_feature_set
from boidlab.policies import LinearQPolicy, QConfig
from boidlab.sim.episode import Episode
from boidlab.sim.seeding import Purpose, Streams, episode_streams

EpisodeRunner = Callable[[Any, Streams], Episode]


def q_learn(
    features: str,
    q: QConfig,
    episodes: int,
    seed: int,
    run: EpisodeRunner,
    *,
    learner_team: int = -1,
    learner: Any = None,
    progress: Callable[[int, float], None] | None = None,
) -> tuple[Any, NDArray[np.float64], NDArray[np.float64]]:
    """Train a fresh learner over ``episodes`` episodes of ``run(policy, streams)``.

    The learner is a linear Q-learner over ``features`` with the settings ``q``
    unless ``learner`` is given: any policy that learns as it acts (learning,
    epsilon, reset_td_stats and mean_abs_td, as :class:`LinearQPolicy` and
    :class:`boidlab.policies.deep.DQNPolicy` have). Each episode gets its own
    streams from ``seed``. Returns the policy, greedy (epsilon 0) and no longer
    learning, and per episode the learner's total reward (its team,
    ``learner_team``, alone) and mean |TD error|.
    """
    policy = learner
    if policy is None:
        policy = LinearQPolicy(
            get_feature_set(features), epsilon=q.epsilon, config=q, learning=True
        )
    rewards = np.empty(episodes)
    td = np.empty(episodes)
    for e, streams in enumerate(episode_streams(seed, Purpose.TRAIN, episodes)):
        policy.reset_td_stats()
        episode = run(policy, streams)
        rewards[e] = episode.team_rewards[:, learner_team].sum()
        td[e] = policy.mean_abs_td
        if progress is not None:
            progress(e, float(rewards[e]))
    policy.learning = False
    policy.epsilon = 0.0  # the trained policy is greedy; evaluation sets its own epsilon
    return policy, rewards, td
