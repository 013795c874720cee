"""The training loop every experiment shares: episodes of online linear Q-learning."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.errors import TrainingDiverged
from boidlab.policies import LinearQPolicy, QConfig
from boidlab.sim.episode import Episode
from boidlab.sim.seeding import Purpose, Streams, episode_streams

EpisodeRunner = Callable[[Any, Streams], Episode]


def check_converging(policy: Any, reward: float, episode: int, where: str = "") -> None:
    """Raise TrainingDiverged if, after training episode ``episode`` (from 0), the
    learner's weights (a linear one's), its TD errors or the episode's total reward are
    not finite; ``where`` names the run (a seed) in the message.

    Every training loop calls it after each episode, so that nothing non-finite is
    ever written to a weights file.
    """
    weights = getattr(policy, "weights_", None)
    if weights is not None and not np.isfinite(weights).all():
        what = "weights"
    elif not getattr(policy, "td_finite", True):
        what = "TD errors"
    elif not np.isfinite(reward):
        what = "episode reward"
    else:
        return
    eta0 = getattr(getattr(policy, "config", None), "eta0", None)
    step = f" (q.eta0 = {eta0:g})" if eta0 is not None else ""
    raise TrainingDiverged(
        f"training diverged in episode {episode + 1}{where}: the learner's {what} are no "
        f"longer finite; the step size{step} is likely too large for the rewards' scale, "
        "or a reward term too large"
    )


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
    policy = learner if learner is not None else LinearQPolicy.fresh(features, q)
    rewards = np.empty(episodes)
    td = np.empty(episodes)
    for e, streams in enumerate(episode_streams(seed, Purpose.TRAIN, episodes)):
        policy.reset_td_stats()
        episode = run(policy, streams)
        rewards[e] = episode.team_rewards[:, learner_team].sum()
        td[e] = policy.mean_abs_td
        check_converging(policy, rewards[e], e)
        if progress is not None:
            progress(e, float(rewards[e]))
    policy.learning = False
    policy.epsilon = 0.0  # the trained policy is greedy; evaluation sets its own epsilon
    return policy, rewards, td
