"""Follow the leader (Section 5.2.1): one follower, one leader; train, evaluate."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.config import check_fields, doc, require_choice, require_positive, to_dict
from boidlab.core.errors import BoidlabError, ConfigError
from boidlab.core.geometry import distances, heading_vectors
from boidlab.core.leaders import LeaderConfig, LeaderPath, make_leader_path
from boidlab.core.world import LEARNED_ROLES, FlockState, Role, WorldConfig, make_state, policy_role
from boidlab.features import feature_set_names
from boidlab.io.memo import remembered
from boidlab.io.weights import WeightsFile
from boidlab.metrics.follow import (
    COUNT_METRICS,
    FOLLOW_METRICS,
    FollowMetricsConfig,
    follow_step_metrics,
    summarize_follow,
)
from boidlab.policies import (
    FollowerRulesConfig,
    FollowerRulesPolicy,
    Policy,
    QConfig,
)
from boidlab.rewards.follow import FollowReward
from boidlab.sim.episode import Episode, Setup, TaskBase, Team
from boidlab.sim.learning import q_learn
from boidlab.sim.loop import run_episode
from boidlab.sim.seeding import Purpose, Streams, episode_streams
from boidlab.tasks.spec import TaskSpec

LEADER = 0
FOLLOWER = 1


@dataclass(frozen=True)
class FollowConfig:
    """Everything that defines a follow-the-leader run."""

    features: str = doc("Feature set of the learner: follow-v1 or follow-v2.", "follow-v2")
    episodes: int = doc("Training episodes.", 40)
    steps: int = doc("Steps per training episode.", 400)
    start_distance: float = doc(
        "Largest distance from the leader at which the follower starts (the smallest "
        "is the crash radius).",
        100.0,
    )
    start_spread: float = doc(
        "The follower starts behind the leader, within this many degrees either side "
        "of the leader's wake (180 places it anywhere around the leader).",
        180.0,
    )
    world: WorldConfig = doc("The world.", WorldConfig())
    leader: LeaderConfig = doc("The leader's flight.", LeaderConfig())
    q: QConfig = doc("The linear Q-learner.", QConfig())
    reward: FollowReward = doc("The follow reward.", FollowReward())
    metrics: FollowMetricsConfig = doc("Distances of the follow metrics.", FollowMetricsConfig())
    rules: FollowerRulesConfig = doc("The rule-based follower.", FollowerRulesConfig())

    @classmethod
    def small(cls, **fields: Any) -> FollowConfig:
        """A few short training episodes, for tests and quick looks; ``fields`` override."""
        return cls(**{"episodes": 2, "steps": 50, **fields})

    def __post_init__(self) -> None:
        check_fields(self, "follow")
        require_choice("follow", "features", self.features, feature_set_names("follow"))
        require_positive("follow", episodes=self.episodes, steps=self.steps)
        require_positive("follow", start_distance=self.start_distance)
        if not 0.0 <= self.start_spread <= 180.0:
            raise ConfigError(
                f"follow.start_spread must be between 0 and 180 degrees, got {self.start_spread!r}"
            )
        if self.start_distance <= self.world.crash_radius:
            raise ConfigError(
                f"follow.start_distance ({self.start_distance}) must exceed the crash radius "
                f"({self.world.crash_radius})"
            )


def _learned(metrics: FollowMetricsConfig, roles: NDArray[np.int8]) -> NDArray[np.bool_] | bool:
    """Which followers are learned, where the metrics ask (``learner_heading_offset``
    applies to them alone); else False for all (np.isin costs more than a step's metrics)."""
    return np.isin(roles, LEARNED_ROLES) if metrics.learner_heading_offset else False


class FollowTask(TaskBase):
    """Reward and metrics of following: every non-leader bird against the leader."""

    metric_names = tuple(FOLLOW_METRICS)

    def __init__(self, config: FollowConfig) -> None:
        self.config = config

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        d_before = distances(before.positions[birds], before.positions[LEADER])
        d_after = distances(after.positions[birds], after.positions[LEADER])
        return self.config.reward(
            d_before, d_after, self.config.world.crash_radius, self.config.metrics
        )

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        followers = np.flatnonzero(after.roles != Role.LEADER)
        values = follow_step_metrics(
            distances(before.positions[followers], before.positions[LEADER]),
            distances(after.positions[followers], after.positions[LEADER]),
            after.headings[followers],
            after.headings[LEADER],
            self.config.metrics,
            learned=_learned(self.config.metrics, after.roles[followers]),
        )
        # With several followers, counts add up and angles average.
        return {k: float(v.sum() if k in COUNT_METRICS else v.mean()) for k, v in values.items()}

    def reward_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        birds: NDArray[np.intp],
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`reward` (B, M) in every world, with its operations."""
        d_before = distances(before.positions[:, birds], before.positions[:, LEADER, None])
        d_after = distances(after.positions[:, birds], after.positions[:, LEADER, None])
        return self.config.reward(
            d_before, d_after, self.config.world.crash_radius, self.config.metrics
        )

    def metrics_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`step_metrics` in every world (B, metrics), with its operations."""
        followers = np.flatnonzero(roles != Role.LEADER)
        per_bird = follow_step_metrics(
            distances(before.positions[:, followers], before.positions[:, LEADER, None]),
            distances(after.positions[:, followers], after.positions[:, LEADER, None]),
            after.headings[:, followers],
            after.headings[:, LEADER, None],
            self.config.metrics,
            learned=_learned(self.config.metrics, roles[followers]),
        )
        return np.stack(
            [
                per_bird[k].sum(axis=1) if k in COUNT_METRICS else per_bird[k].mean(axis=1)
                for k in self.metric_names
            ],
            axis=1,
        )


def score_follow(episode: Episode, metrics: FollowMetricsConfig) -> dict[str, float]:
    """The follow table of a recorded episode by ``metrics``: any definition, the run's
    own or another (the authors', :data:`boidlab.metrics.follow.AUTHORS_FOLLOW_METRICS`).
    By the run's own definition it is ``summarize_follow(episode.metrics)``."""
    if episode.positions is None or episode.headings is None or episode.start is None:
        raise BoidlabError("scoring a follow run needs its track (record=True)")
    roles = episode.final.roles
    followers = np.flatnonzero(roles != Role.LEADER)
    positions = episode.positions
    before = np.concatenate([episode.start.positions[None], positions[:-1]])
    values = follow_step_metrics(
        distances(before[:, followers], before[:, LEADER, None]),
        distances(positions[:, followers], positions[:, LEADER, None]),
        episode.headings[:, followers],
        episode.headings[:, LEADER, None],
        metrics,
        learned=_learned(metrics, roles[followers]),
    )
    per_step = {
        k: v.sum(axis=1) if k in COUNT_METRICS else v.mean(axis=1) for k, v in values.items()
    }
    return summarize_follow(per_step)


def start_state(
    config: FollowConfig, streams: Streams, role: Role
) -> tuple[FlockState, LeaderPath]:
    """The leader at its path's start and one follower behind it, within ``start_distance``."""
    path = make_leader_path(config.leader, config.world)
    leader_pos, leader_heading = path.start(streams.leader)
    rng = streams.init
    bearing = leader_heading + 180.0 + rng.uniform(-config.start_spread, config.start_spread)
    gap = rng.uniform(config.world.crash_radius, config.start_distance)
    follower_pos = leader_pos + gap * heading_vectors(bearing)
    follower_heading = leader_heading + rng.uniform(-45.0, 45.0)
    state = make_state(
        [leader_pos, follower_pos],
        [leader_heading, follower_heading],
        [config.leader.speed, config.leader.speed],
        [Role.LEADER, role],
    )
    return state, path


def follow_setup(config: FollowConfig, policy: Policy, streams: Streams) -> Setup:
    """The start of a follow episode: leader, one follower flown by ``policy``."""
    role = policy_role(policy.name, Role.FOLLOWER)
    state, path = start_state(config, streams, role)
    team = Team(np.array([FOLLOWER]), policy)
    return Setup(state, path, LEADER, [team], FollowTask(config), config.world, streams)


def run_follow_episode(
    config: FollowConfig,
    policy: Policy,
    streams: Streams,
    steps: int,
    *,
    record: bool = False,
    metrics: bool = True,
) -> Episode:
    """One episode of ``policy`` following the leader."""
    return run_episode(follow_setup(config, policy, streams), steps, record=record, metrics=metrics)


@dataclass
class TrainResult:
    """A trained follower: its policy and learning curve (one row per episode)."""

    policy: Any
    episode_rewards: NDArray[np.float64]
    episode_td_errors: NDArray[np.float64]
    experiment: str = "follow"

    def weights_file(self, config: Any, seed: int) -> WeightsFile:
        """The policy as a weights file, with the configuration that trained it."""
        return WeightsFile(
            feature_set=self.policy.feature_set,
            weights=self.policy.weights_.copy(),
            n_updates=self.policy.n_updates_,
            seed=seed,
            config={"experiment": self.experiment, **to_dict(config)},
        )


def train_follow(
    config: FollowConfig,
    seed: int,
    progress: Callable[[int, float], None] | None = None,
    *,
    learner: Any = None,
) -> TrainResult:
    """Q-learn a follower over ``config.episodes`` episodes; ``progress(e, reward)`` per episode.

    ``learner``: a fresh learning policy to train instead of the linear one (a
    :class:`boidlab.policies.deep.DQNPolicy`). Returns the trained policy,
    greedy (epsilon 0) and no longer learning. The linear learner's result is shared
    inside a reproduction (:mod:`boidlab.io.memo`).
    """

    def train() -> TrainResult:
        policy, rewards, td = q_learn(
            config.features,
            config.q,
            config.episodes,
            seed,
            lambda p, streams: run_follow_episode(config, p, streams, config.steps, metrics=False),
            learner=learner,
            progress=progress,
        )
        return TrainResult(policy, rewards, td)

    if learner is not None or progress is not None:
        return train()
    return remembered("follow", config, seed, train)


def make_policy(
    name: str,
    config: FollowConfig,
    *,
    weights: WeightsFile | None = None,
    epsilon: float = 0.0,
) -> Policy:
    """The follower policy called ``name`` (q needs weights): :meth:`TaskSpec.make_policy`."""
    return SPEC.make_policy(name, config, weights=weights, epsilon=epsilon)


def evaluate_follow_seeds(
    config: FollowConfig,
    policies: Sequence[Policy],
    seeds: Sequence[int],
    steps: int,
    *,
    record: bool = False,
) -> list[Episode]:
    """``[evaluate_follow(config, p, s, steps) for p, s in ...]``, the same episodes, the
    seeds flown as one batch of worlds (linear followers through the batch kernels,
    rule-based ones in one array call, any other world by world:
    :func:`boidlab.training.batch.fly_batch`). ``record``: every seed's
    positions, headings and speeds too."""
    from boidlab.sim.loop import fly_evaluation

    if len(policies) != len(seeds):
        raise BoidlabError(f"{len(seeds)} seeds need as many policies, got {len(policies)}")
    setups = [
        follow_setup(config, p, episode_streams(seed, Purpose.EVAL, 1)[0])
        for p, seed in zip(policies, seeds, strict=True)
    ]
    return fly_evaluation(setups, policies, steps, record=record)


def evaluate_follow(
    config: FollowConfig, policy: Policy, seed: int, steps: int, *, record: bool = False
) -> Episode:
    """One evaluation episode of ``steps`` steps; the seed fixes the leader's flight."""
    (streams,) = episode_streams(seed, Purpose.EVAL, 1)
    return run_follow_episode(config, policy, streams, steps, record=record)


def _train(
    config: FollowConfig, seed: int, options: Any, progress: Any, learner: Any
) -> TrainResult:
    return train_follow(config, seed, progress, learner=learner)


def _setup(config: FollowConfig, policy: Policy, streams: Streams, options: Any) -> Setup:
    return follow_setup(config, policy, streams)


def _summarize(config: FollowConfig, episode: Episode, options: Any) -> dict[str, float]:
    return summarize_follow(episode.metrics)


def _adapt(config: FollowConfig, weights: WeightsFile, overrides: list[str]) -> FollowConfig:
    """A follower's features are those it was trained on."""
    return replace(config, features=weights.feature_set.name)


def _follower_rules(config: FollowConfig) -> Policy:
    return FollowerRulesPolicy(config.rules)


def _title(options: Any) -> str:
    return "follow"


SPEC = TaskSpec(
    name="follow",
    summary="learn to follow a leader",
    config=FollowConfig,
    rules={"rules": _follower_rules},
    setup=_setup,
    train=_train,
    summarize=_summarize,
    metrics=FOLLOW_METRICS,
    formats={m: ".0f" if m in COUNT_METRICS else ".2f" for m in FOLLOW_METRICS},
    default_metric="ideal_distance",
    eval_steps=5000,
    sweep_steps=1000,
    title=_title,
    adapt=_adapt,
)
"""The follow experiment, as the CLI, the sweeps, the viewer and the API see it."""
