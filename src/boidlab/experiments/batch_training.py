"""The flocking curriculum trained over many seeds at once, as one batch of worlds.

:func:`train_flock_seeds` trains the trio and the crowd stage of B seeds in
lockstep: world ``w`` is seed ``w``'s episode, its birds' arrays stacked
(B, N, ...). Each step every world draws from its own streams, world by world
and in the order its episode alone draws (the leader's turn, then each team's
explorers); everything else is one call for all worlds: the features, the
choices and the TD updates of every team (compiled kernels that loop over the
worlds around the per-world code, and NumPy's stacked matrix products, which
multiply world by world as the plain ones do), the move and the rewards. So
each seed learns the same weights, bit for bit, as :func:`train_flock` learns
alone (the tests hold it to that), in a fraction of the time: the cost of a
step of a small world is mostly the calls, and here B worlds share them.

It applies to the plain curriculum on the compiled path (the linear learner on
flock-v1 beside a linear follower on follow-v2, no walls); anything else is
trained seed by seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS
from boidlab.core.batch import FlockBatch, integrate_batch
from boidlab.core.geometry import distances
from boidlab.core.world import Role
from boidlab.experiments.flock import (
    LEADER,
    FlockConfig,
    FlockTask,
    FlockTrainResult,
    _setup,
    flock_setup,
    start_flock,
    train_flock,
)
from boidlab.experiments.follow import (
    FollowConfig,
    FollowTask,
    TrainResult,
    follow_setup,
    train_follow,
)
from boidlab.experiments.memo import keep, recall
from boidlab.experiments.runner import Setup, Team
from boidlab.experiments.seeding import Purpose, episode_stream
from boidlab.features import fast, get_feature_set
from boidlab.policies import LinearQPolicy
from boidlab.policies.qlearning import exploration_draws
from boidlab.rewards import kernels as reward_kernels

KERNELS = ("flock_v1", "follow_v2")
"""Feature sets a batched team may use."""


def batchable(config: FlockConfig) -> bool:
    """Whether :func:`train_flock_seeds` trains ``config`` as one batch here: the
    compiled path is on and usable, the learner is on flock-v1 and the follower on a
    feature set with a batch kernel."""
    learner = get_feature_set(config.features)
    follower = get_feature_set(config.follow_config.features)
    return (
        learner.kernel == "flock_v1"
        and follower.kernel in KERNELS
        and learner.fast is not None
        and follower.fast is not None
        and reward_kernels.usable()
    )


def train_flock_seeds(config: FlockConfig, seeds: Sequence[int]) -> list[FlockTrainResult]:
    """``[train_flock(config, s) for s in seeds]``, the same results, the seeds trained
    as one batch where :func:`batchable` (else seed by seed). Inside a reproduction
    each seed's result is shared as :func:`train_flock` shares it."""
    return _by_batch("flock", config, list(seeds), batchable, _flock_alone, _train_batch)


def _flock_alone(config: FlockConfig, seed: int) -> FlockTrainResult:
    return train_flock(config, seed)


def batchable_follow(config: FollowConfig) -> bool:
    """Whether :func:`train_follow_seeds` trains ``config`` as one batch here."""
    features = get_feature_set(config.features)
    return features.kernel == "follow_v2" and features.fast is not None


def train_follow_seeds(config: FollowConfig, seeds: Sequence[int]) -> list[TrainResult]:
    """``[train_follow(config, s) for s in seeds]``, the same results, the seeds trained
    as one batch where :func:`batchable_follow` (else seed by seed); shared inside a
    reproduction as :func:`train_follow` shares them."""
    return _by_batch("follow", config, list(seeds), batchable_follow, train_follow, _follow_batch)


def _by_batch(
    kind: str,
    config: Any,
    seeds: list[int],
    can_batch: Callable[[Any], bool],
    alone: Callable[[Any, int], Any],
    together: Callable[[Any, list[int]], list[Any]],
) -> list[Any]:
    """Each seed's result: kept in the reproduction's cache, or trained (one batch for
    the missing seeds where ``can_batch``, else ``alone``), then kept."""
    if not can_batch(config) or len(seeds) < 2:
        return [alone(config, s) for s in seeds]
    done = {s: recall(kind, config, s) for s in seeds}
    missing = [s for s in seeds if done[s] is None]
    if len(missing) == 1:
        done[missing[0]] = alone(config, missing[0])
    elif missing:
        for s, result in zip(missing, together(config, missing), strict=True):
            keep(kind, config, s, result)
            done[s] = result
    return [done[s] for s in seeds]


def _follow_batch(config: FollowConfig, seeds: list[int]) -> list[TrainResult]:
    """q_learn's loop for every seed's follower, in lockstep."""
    q = config.q
    learners = [
        LinearQPolicy(get_feature_set(config.features), epsilon=q.epsilon, config=q, learning=True)
        for _ in seeds
    ]
    rewards, td = np.empty((len(seeds), config.episodes)), np.empty((len(seeds), config.episodes))
    for e in range(config.episodes):
        setups = [
            follow_setup(config, learners[w], episode_stream(s, Purpose.TRAIN, e))
            for w, s in enumerate(seeds)
        ]
        rewards[:, e], td[:, e] = _episode(setups, config.steps)
    for learner in learners:
        learner.learning, learner.epsilon = False, 0.0
    return [TrainResult(learners[w], rewards[w], td[w]) for w in range(len(seeds))]


def _train_batch(config: FlockConfig, seeds: list[int]) -> list[FlockTrainResult]:
    """The curriculum of :func:`boidlab.experiments.flock.train_flock` for every seed,
    trio and crowd stage in lockstep."""
    b = len(seeds)
    followers = train_follow_seeds(config.follow_config, seeds)
    follower_files = [
        f.weights_file(config.follow_config, s) for f, s in zip(followers, seeds, strict=True)
    ]
    q = config.q
    learners = [
        LinearQPolicy(get_feature_set(config.features), epsilon=q.epsilon, config=q, learning=True)
        for _ in seeds
    ]
    flyers = [LinearQPolicy(f.feature_set, f.weights) for f in follower_files]
    total = config.training_episodes
    rewards, td = np.empty((b, total)), np.empty((b, total))
    for e in range(config.episodes):  # the trio (q_learn's loop)
        setups = [
            flock_setup(
                config,
                learners[w],
                3,
                episode_stream(s, Purpose.TRAIN, e),
                follower=flyers[w],
            )
            for w, s in enumerate(seeds)
        ]
        rewards[:, e], td[:, e] = _episode(setups, config.steps)
    for learner in learners:
        learner.learning, learner.epsilon = False, 0.0
    if config.crowd_episodes:
        for learner in learners:  # crowd_stage's loop
            learner.learning, learner.epsilon = True, config.crowd_epsilon
        learner_bird = np.array([1])
        copies_birds = np.arange(2, config.crowd_size)
        roles = [Role.LEARNER] * (config.crowd_size - 1)
        for e in range(config.crowd_episodes):
            index = config.episodes + e
            setups = []
            for w, s in enumerate(seeds):
                streams = episode_stream(s, Purpose.TRAIN, index)
                state, path = start_flock(config, streams, roles)
                teams = [
                    Team(copies_birds, learners[w].frozen_copy()),
                    Team(learner_bird, learners[w]),
                ]
                setups.append(_setup(config, state, path, teams, streams, None))
            rewards[:, index], td[:, index] = _episode(setups, config.steps)
        for learner in learners:
            learner.learning, learner.epsilon = False, 0.0
    return [
        FlockTrainResult(
            learners[w], follower_files[w], rewards[w], td[w], followers[w].episode_rewards
        )
        for w in range(b)
    ]


@dataclass
class _BatchTeam:
    """One team of every world: its birds, each world's policy, and the state of the
    learning the policies would keep (weights (B, F), the pending transition)."""

    birds: NDArray[np.intp]
    policies: list[LinearQPolicy]
    kernel: str
    learning: bool
    weights: NDArray[np.float64]
    pending_phi: NDArray[np.float64] | None = None
    pending_rewards: NDArray[np.float64] | None = None
    n_updates: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    td_sums: list[float] = field(default_factory=list)
    td_counts: list[int] = field(default_factory=list)

    @classmethod
    def of(cls, teams: list[Team]) -> _BatchTeam:
        policies: list[LinearQPolicy] = [t.policy for t in teams]  # type: ignore[misc]
        first = policies[0]
        team = cls(
            teams[0].birds,
            policies,
            str(first.feature_set.kernel),
            first.learning,
            np.stack([p.weights_ for p in policies]),
        )
        team.n_updates = np.array([p.n_updates_ for p in policies], np.int64)
        team.td_sums = [0.0] * len(policies)
        team.td_counts = [0] * len(policies)
        return team

    def learn(self, next_values: NDArray[np.float64]) -> None:
        """:meth:`LinearQPolicy._learn` in every world (next values (B, M))."""
        assert self.pending_phi is not None and self.pending_rewards is not None
        m = next_values.shape[1]
        t = self.n_updates[:, None] + 1 + np.arange(m)
        cfg = self.policies[0].config
        steps = cfg.eta0 / np.sqrt(t)
        phi = self.pending_phi
        # boidlab.policies.qlearning.td_update, each world with its own weights
        errors = np.matmul(phi, self.weights[:, :, None])[..., 0] - (
            self.pending_rewards + cfg.gamma * next_values
        )
        self.weights = self.weights - np.matmul((steps * errors)[:, None, :], phi)[:, 0, :]
        self.n_updates += m
        for w in range(len(self.policies)):
            self.td_sums[w] += float(np.abs(errors[w]).sum())
            self.td_counts[w] += m

    def write_back(self) -> None:
        """Leave each policy as its episode alone would have left it."""
        for w, p in enumerate(self.policies):
            p.weights_ = self.weights[w].copy()
            p.n_updates_ = int(self.n_updates[w])
            if self.learning:
                p._td_abs_sum, p._td_count = self.td_sums[w], self.td_counts[w]
            p._pending_phi = p._pending_rewards = None


def _episode(setups: list[Setup], steps: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every world's episode, in lockstep (see the module's text); returns per world the
    last team's summed reward and its mean |TD error|, as q_learn records them."""
    b = len(setups)
    world = setups[0].world
    teams = [_BatchTeam.of([su.teams[k] for su in setups]) for k in range(len(setups[0].teams))]
    task: FlockTask | FollowTask = setups[0].task  # type: ignore[assignment]
    batch = FlockBatch.stack([su.state for su in setups], leader=LEADER)
    for p in teams[-1].policies:
        p.reset_td_stats()
    scored = np.zeros((b, steps))
    extrapolate = world.predict_others != "current"
    for t in range(steps):
        predicted = batch.positions + batch.velocities if extrapolate else batch.positions
        turns = np.zeros(batch.shape)
        speed_changes = np.zeros(batch.shape)
        for w, su in enumerate(setups):  # each world's leader, from its own stream
            turns[w, LEADER], speed_changes[w, LEADER] = su.leader_path.control(
                batch.positions[w, LEADER],
                batch.headings[w, LEADER],
                batch.speeds[w, LEADER],
                su.streams.leader,
            )
        for team in teams:
            actions = _act(team, batch, predicted, setups, world)
            turns[:, team.birds] = ACTION_TURNS[actions]
            speed_changes[:, team.birds] = ACTION_SPEED_CHANGES[actions]
        after = integrate_batch(batch, turns, speed_changes, world.max_speed)
        for k, team in enumerate(teams):
            if team.learning or k == len(teams) - 1:
                r = _rewards(task, batch, after, team.birds)
                if team.learning:
                    team.pending_rewards = r
                if k == len(teams) - 1:
                    scored[:, t] = r.sum(axis=1)
        batch = after
    predicted = batch.positions + batch.velocities if extrapolate else batch.positions
    for team in teams:  # Simulation.finish: learn from the final snapshot
        if team.learning and team.pending_rewards is not None:
            args = (batch.positions, batch.headings, batch.speeds, predicted, team.birds, LEADER)
            if team.kernel == "flock_v1":
                none = np.full((b, team.birds.shape[0]), -1, np.intp)
                kept = fast.batch_flock_v1_decide(*args, world, team.weights, none, keep=True)[3]
                phi = np.ascontiguousarray(kept.transpose(0, 1, 3, 2))  # as flock_v1_features
            else:
                phi = fast.batch_follow_v2_features(*args, world)
            # FeatureLearner.end_episode: (phi @ w).max over the actions, phi (M, 91, F)
            team.learn(np.matmul(phi, team.weights[:, None, :, None])[..., 0].max(axis=2))
        team.write_back()
    last = teams[-1].policies
    td = np.array([p.mean_abs_td for p in last])
    return scored.sum(axis=1), td


def _act(
    team: _BatchTeam,
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    setups: list[Setup],
    world: object,
) -> NDArray[np.intp]:
    """The team's actions (B, M) in every world: LinearQPolicy.act world by world."""
    b, m = batch.shape[0], team.birds.shape[0]
    explore = np.empty((b, m), bool)
    uniform = np.empty((b, m), np.intp)
    for w, (p, su) in enumerate(zip(team.policies, setups, strict=True)):
        explore[w], uniform[w] = exploration_draws(m, p.epsilon, su.streams.policy)
    override = np.where(explore, uniform, -1)
    args = (batch.positions, batch.headings, batch.speeds, predicted, team.birds, LEADER, world)
    if team.kernel == "flock_v1":
        if not team.learning:
            return np.where(
                explore, uniform, fast.batch_flock_v1_actions(*args, team.weights, override)
            )  # type: ignore[arg-type]
        if team.pending_rewards is not None:
            _, _, best, kept = fast.batch_flock_v1_decide(*args, team.weights, override, keep=True)  # type: ignore[arg-type]
            team.learn(best)
            greedy, chosen, _ = fast.batch_decide_again(kept, team.weights, override)
        else:
            greedy, chosen, _, _ = fast.batch_flock_v1_decide(*args, team.weights, override)  # type: ignore[arg-type]
        team.pending_phi, team.pending_rewards = chosen, None
        return np.where(explore, uniform, greedy)
    # follow-v2: FeatureLearner.act_on_features on the (M, 91, F) features
    phi = fast.batch_follow_v2_features(*args)  # type: ignore[arg-type]
    values = np.matmul(phi, team.weights[:, None, :, None])[..., 0]
    if team.learning and team.pending_rewards is not None:
        team.learn(values.max(axis=2))
        values = np.matmul(phi, team.weights[:, None, :, None])[..., 0]
    actions = np.where(explore, uniform, np.argmax(values, axis=-1))
    if team.learning:
        rows = np.arange(b)[:, None], np.arange(m)[None, :]
        team.pending_phi, team.pending_rewards = phi[rows[0], rows[1], actions], None
    return actions


def _rewards(
    task: FlockTask | FollowTask, before: FlockBatch, after: FlockBatch, birds: NDArray[np.intp]
) -> NDArray[np.float64]:
    """``task.reward`` (B, M) in every world."""
    if isinstance(task, FollowTask):
        config = task.config
        d_before = distances(before.positions[:, birds], before.positions[:, LEADER, None])
        d_after = distances(after.positions[:, birds], after.positions[:, LEADER, None])
        return config.reward(d_before, d_after, config.world.crash_radius)
    crashes, cb, ca, lb, la = reward_kernels.batch_flock_terms(
        before.positions, after.positions, birds, LEADER, task.config.world.too_close_radius
    )
    return task.config.reward(crashes, cb, ca, lb, la)
