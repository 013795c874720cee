"""The one episode loop for a batch of worlds: B episodes of one kind flown in lockstep.

:func:`fly_batch` flies B setups (one a world: the same flock size, teams, task, world
and maze) as :func:`boidlab.sim.runner.run_episode` flies each alone, world ``w``'s
birds the rows ``w`` of arrays (B, N, ...). Each step every world draws from its own
streams, in the order its episode alone draws (the leader's turn, each team's
explorers, each sensor's noise); everything else is one call for all worlds: each
team's controls (its policies' batched form), the move, the walls, the rewards and
metrics (the task's batched form, :class:`boidlab.sim.runner.TaskBase`). So each
world flies, and each learner learns, the same, bit for bit, as alone (the tests hold
it to that), at a fraction of the cost: a step of a small world costs mostly calls,
and here B worlds share them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS, N_ACTIONS
from boidlab.core.batch import FlockBatch, collide_batch, integrate_batch
from boidlab.core.errors import BoidlabError
from boidlab.core.leaders import fly_as_one, one_flight
from boidlab.core.maze import Maze
from boidlab.core.world import FlockState, candidate_moves
from boidlab.features import BIAS_SUFFIX, fast, get_feature_set
from boidlab.features.base import Snapshot
from boidlab.features.maze import wall_closeness
from boidlab.policies import FollowerRulesPolicy, LinearQPolicy, Policy, RandomPolicy
from boidlab.policies.noisy import NoiseConfig, NoisyPolicy, Sensor, sense
from boidlab.policies.qlearning import exploration_draws
from boidlab.policies.wall_rules import WallAwareFollowerPolicy
from boidlab.sim.runner import Episode, Setup, Team

LEADER = 0
"""The leader's index in every world of a batch (``Setup.leader`` of every setup)."""


@dataclass
class _Senses:
    """The worlds of a team that sense through one noise model: which worlds (in batch
    order) and their sensors."""

    noise: NoiseConfig
    worlds: NDArray[np.intp]
    sensors: list[Sensor]

    @classmethod
    def of(cls, policies: list[NoisyPolicy]) -> list[_Senses]:
        """The worlds grouped by noise model, in the order the models first appear."""
        noises = list(dict.fromkeys(p.noise for p in policies))
        groups = []
        for noise in noises:
            worlds = [w for w, p in enumerate(policies) if p.noise == noise]
            groups.append(
                cls(noise, np.array(worlds, dtype=np.intp), [policies[w].sensor for w in worlds])
            )
        return groups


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
    td_sums: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    td_counts: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    senses: list[_Senses] = field(default_factory=list)
    maze: Maze | None = None
    bias: bool = False

    @classmethod
    def of(cls, teams: list[Team]) -> _BatchTeam:
        wrapped = [t.policy for t in teams]
        noisy = isinstance(wrapped[0], NoisyPolicy)
        policies: list[LinearQPolicy] = [p.base if noisy else p for p in wrapped]  # type: ignore[attr-defined,misc]
        first = policies[0]
        team = cls(
            teams[0].birds,
            policies,
            "perceived" if noisy else str(first.feature_set.kernel),
            first.learning,
            np.stack([p.weights_ for p in policies]),
        )
        team.n_updates = np.array([p.n_updates_ for p in policies], np.int64)
        team.td_sums = np.zeros(len(policies))  # |TD| summed update by update, as alone
        team.td_counts = np.zeros(len(policies), np.int64)
        if noisy:
            team.senses = _Senses.of(wrapped)  # type: ignore[arg-type]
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
        self.td_sums += np.abs(errors).sum(axis=1)
        self.td_counts += m

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        setups: list[Setup],
        world: Any,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Turns and speed changes (B, M) of the team's birds (:func:`team_actions`)."""
        actions = team_actions(self, batch, predicted, setups, world)
        return ACTION_TURNS[actions], ACTION_SPEED_CHANGES[actions]

    def observe(self, rewards: NDArray[np.float64]) -> None:
        """The rewards (B, M) of the last controls."""
        if self.learning:
            self.pending_rewards = rewards

    def finish(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        setups: list[Setup],
        world: Any,
    ) -> None:
        """Simulation.finish: learn from the final snapshot, then write back."""
        learns = self.learning and self.pending_rewards is not None
        if learns or self.kernel == "perceived":  # a sensor senses even to learn nothing
            phi = _features(self, batch, predicted, world)
        if learns:  # FeatureLearner.end_episode: (phi @ w).max over the actions
            self.learn(np.matmul(phi, self.weights[:, None, :, None])[..., 0].max(axis=2))
        self.write_back()

    def write_back(self) -> None:
        """Leave each policy as its episode alone would have left it (a team that does
        not learn changed nothing but its sensors' past)."""
        if self.learning:
            for w, p in enumerate(self.policies):
                p.weights_ = self.weights[w].copy()
                p.n_updates_ = int(self.n_updates[w])
                p._td_abs_sum, p._td_count = float(self.td_sums[w]), int(self.td_counts[w])
                p._pending_phi = p._pending_rewards = None
        for senses in self.senses:  # NoisyPolicy.end_episode
            for sensor in senses.sensors:
                sensor.reset()


@dataclass
class BatchEpisode:
    """What :func:`fly_batch` flew: per world and step the scored teams' summed reward
    (B, T) and the task's metrics (name -> (B, T)); when recorded, every world's birds
    after each step (positions (T, B, N, 2), headings and speeds (T, B, N)); the worlds
    at the start (one :class:`FlockState` a world) and the last batch."""

    rewards: NDArray[np.float64]
    metrics: dict[str, NDArray[np.float64]]
    final: FlockBatch
    starts: list[FlockState] = field(default_factory=list)
    positions: NDArray[np.float64] | None = None
    headings: NDArray[np.float64] | None = None
    speeds: NDArray[np.float64] | None = None

    def episodes(self, roles: NDArray[np.int8]) -> list[Episode]:
        """Each world's :class:`Episode` as ``run_episode`` reports it (one team scored;
        its start, and its track when recorded); ``roles``: the birds' roles."""
        out = []
        for w in range(self.rewards.shape[0]):
            episode = Episode(
                float(self.rewards[w].sum()),
                {name: values[w] for name, values in self.metrics.items()},
                self.final.world(w, roles),
                rewards=self.rewards[w],
                team_rewards=self.rewards[w][:, None],
                start=self.starts[w] if self.starts else None,
            )
            if self.positions is not None:
                assert self.headings is not None and self.speeds is not None
                episode.positions = self.positions[:, w]
                episode.headings = self.headings[:, w]
                episode.speeds = self.speeds[:, w]
            out.append(episode)
        return out


def fly_evaluation(
    setups: list[Setup], policies: Sequence[Policy], steps: int, *, record: bool = False
) -> list[Episode]:
    """The evaluation episodes of ``setups`` (their ``policies`` must not learn) as one
    batch: every team scored, each world's :class:`Episode` (see :func:`fly_batch`)."""
    if any(getattr(p, "learning", False) for p in policies):
        raise BoidlabError("a batch of evaluation runs flies policies that do not learn")
    if not setups:
        return []
    flown = fly_batch(setups, steps, metrics=True, record=record, score_all=True)
    return flown.episodes(setups[0].state.roles)


def fly_batch(
    setups: list[Setup],
    steps: int,
    *,
    metrics: bool = False,
    record: bool = False,
    score_all: bool = False,
) -> BatchEpisode:
    """The episodes of ``setups`` (one a world: the same flock size, teams, task, world
    and maze) flown in lockstep, each world as :func:`boidlab.sim.runner.run_episode`
    flies it alone.

    Each step: the leaders' controls (from each world's path and stream, or once for all
    where they fly one maze plan: :func:`boidlab.planning.leader.one_flight`), each team's
    controls for every world (linear Q-learners through the batch kernels, rule-based
    followers in one array call, anything else world by world), one move, in a maze one
    wall check, then the rewards of the teams that learn and of the scored ones (the last
    team, or every team with ``score_all``) and, with ``metrics``, the task's metrics.
    """
    if not setups:
        raise BoidlabError("a batch of episodes needs at least one setup")
    b = len(setups)
    first = setups[0]
    for su in setups[1:]:
        if su.state.n != first.state.n or len(su.teams) != len(first.teams):
            raise BoidlabError(
                "the worlds of a batch need the same flock size and teams, got "
                f"{first.state.n} birds in {len(first.teams)} teams and "
                f"{su.state.n} in {len(su.teams)}"
            )
    world, maze, task = first.world, first.maze, first.task
    teams = [
        any_batch_team([su.teams[k] for su in setups], first.state.n, maze)
        for k in range(len(first.teams))
    ]
    scored = range(len(teams)) if score_all else (len(teams) - 1,)
    roles = first.state.roles
    leaders = _Leaders(setups)
    batch = FlockBatch.stack([su.state for su in setups], leader=LEADER)
    rewards = np.zeros((b, steps))
    names = tuple(task.metric_names) if metrics else ()
    values = np.empty((b, steps, len(names)))
    if record:
        track = np.empty((steps, b, first.state.n, 2)), np.empty((steps, b, first.state.n))
        track_speeds = np.empty((steps, b, first.state.n))
    extrapolate = world.predict_others != "current"
    touched = None
    for t in range(steps):
        predicted = batch.positions + batch.velocities if extrapolate else batch.positions
        turns = np.zeros(batch.shape)
        speed_changes = np.zeros(batch.shape)
        turns[:, LEADER], speed_changes[:, LEADER] = leaders.controls(batch)
        for team in teams:
            turns[:, team.birds], speed_changes[:, team.birds] = team.controls(
                batch, predicted, setups, world
            )
        after = integrate_batch(batch, turns, speed_changes, world.max_speed)
        if maze is not None:
            after, touched = collide_batch(batch, after, maze, first.wall_exempt)
        for k, team in enumerate(teams):
            if team.learning or k in scored:
                r = task.reward_batch(batch, after, team.birds, touched, roles)
                team.observe(r)
                if k in scored:
                    rewards[:, t] += r.sum(axis=1)
        if metrics:
            values[:, t] = task.metrics_batch(batch, after, touched, roles)
        if record:
            track[0][t], track[1][t], track_speeds[t] = (
                after.positions,
                after.headings,
                after.speeds,
            )
        batch = after
    predicted = batch.positions + batch.velocities if extrapolate else batch.positions
    for team in teams:  # Simulation.finish: the learners close the episode
        team.finish(batch, predicted, setups, world)
    # Each world's series contiguous, as an episode's: its sums run in the same order.
    flown = BatchEpisode(
        rewards,
        {name: np.ascontiguousarray(values[..., k]) for k, name in enumerate(names)},
        batch,
        [su.state for su in setups],
    )
    if record:
        flown.positions, flown.headings, flown.speeds = track[0], track[1], track_speeds
    return flown


class _Leaders:
    """Every world's leader control, each step: from its own path and stream, or one
    control for all while the worlds fly one maze plan from the same state."""

    def __init__(self, setups: list[Setup]) -> None:
        self.setups = setups
        self.paths = [su.leader_path for su in setups]
        self.shared = one_flight(self.paths)

    def controls(self, batch: FlockBatch) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Turns and speed changes (B,) of the leaders of ``batch``."""
        pos = batch.positions[:, LEADER]
        head = batch.headings[:, LEADER]
        speed = batch.speeds[:, LEADER]
        b = len(self.setups)
        if (
            self.shared
            and (pos == pos[0]).all()
            and (head == head[0]).all()
            and (speed == speed[0]).all()
        ):
            rng = self.setups[0].streams.leader
            turn, change = fly_as_one(self.paths, pos[0], head[0], speed[0], rng)
            return np.full(b, turn), np.full(b, change)
        self.shared = False
        turns, changes = np.empty(b), np.empty(b)
        for w, su in enumerate(self.setups):  # each world's leader, from its own stream
            turns[w], changes[w] = su.leader_path.control(
                pos[w], head[w], speed[w], su.streams.leader
            )
        return turns, changes


def any_batch_team(teams: list[Team], size: int, maze: Maze | None) -> Any:
    """Team ``k`` of every world as one team of :func:`fly_batch`: batched linear
    learners (:func:`batch_team`), rule-based followers, random birds, or else the
    policies world by world."""
    return (
        batch_team(teams, size, maze)
        or _RulesTeam.of(teams, maze)
        or _RandomTeam.of(teams)
        or _WorldTeam(teams[0].birds, [t.policy for t in teams], maze)
    )


class _Unlearning:
    """A batch team whose policies learn nothing: no rewards to take, nothing to close."""

    learning = False

    def observe(self, rewards: NDArray[np.float64]) -> None:
        """Nothing learns."""

    def finish(self, *args: Any) -> None:
        """Nothing to close."""


@dataclass
class _RulesTeam(_Unlearning):
    """Rule-based followers in every world (one follower rule, with the wall urge or
    without), decided in one array call: ``FollowerRulesPolicy.controls``."""

    birds: NDArray[np.intp]
    policy: FollowerRulesPolicy | WallAwareFollowerPolicy
    maze: Maze | None

    @classmethod
    def of(cls, teams: list[Team], maze: Maze | None) -> _RulesTeam | None:
        first = teams[0].policy

        def same(p: Any) -> bool:
            if type(p) is not type(first):
                return False
            if isinstance(p, FollowerRulesPolicy):
                return p.config == first.config  # type: ignore[attr-defined]
            return (
                isinstance(p, WallAwareFollowerPolicy)
                and type(p.follower) is FollowerRulesPolicy
                and p.follower.config == first.follower.config  # type: ignore[attr-defined]
                and p.walls == first.walls  # type: ignore[attr-defined]
            )

        if isinstance(first, FollowerRulesPolicy | WallAwareFollowerPolicy) and all(
            same(t.policy) for t in teams
        ):
            return cls(teams[0].birds, first, maze)
        return None

    def controls(
        self, batch: FlockBatch, predicted: NDArray[np.float64], setups: list[Setup], world: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        b, m = batch.shape[0], self.birds.shape[0]
        pos = batch.positions[:, self.birds].reshape(b * m, 2)
        head = batch.headings[:, self.birds].reshape(b * m)
        speed = batch.speeds[:, self.birds].reshape(b * m)
        leader = (
            np.repeat(predicted[:, LEADER], m, axis=0),
            np.repeat(batch.headings[:, LEADER], m),
            np.repeat(batch.speeds[:, LEADER], m),
        )
        if isinstance(self.policy, WallAwareFollowerPolicy):
            base = self.policy.follower.controls(world, pos, head, speed, *leader)  # type: ignore[attr-defined]
            c = self.policy.away_from_walls(world, self.maze, pos, head, speed, base)
        else:
            c = self.policy.controls(world, pos, head, speed, *leader)
        return c.turns.reshape(b, m), c.speed_changes.reshape(b, m)


@dataclass
class _RandomTeam(_Unlearning):
    """Birds taking uniform actions in every world, each world's from its own stream."""

    birds: NDArray[np.intp]

    @classmethod
    def of(cls, teams: list[Team]) -> _RandomTeam | None:
        if all(type(t.policy) is RandomPolicy for t in teams):
            return cls(teams[0].birds)
        return None

    def controls(
        self, batch: FlockBatch, predicted: NDArray[np.float64], setups: list[Setup], world: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = self.birds.shape[0]
        actions = np.empty((len(setups), m), np.intp)
        for w, su in enumerate(setups):  # RandomPolicy.act's draws
            actions[w] = su.streams.policy.integers(0, N_ACTIONS, size=m)
        return ACTION_TURNS[actions], ACTION_SPEED_CHANGES[actions]


@dataclass
class _WorldTeam:
    """Any other policies: each world's acts on its own snapshot, as in the world alone."""

    birds: NDArray[np.intp]
    policies: list[Policy]
    maze: Maze | None
    learning: bool = True  # its policies observe every reward, as the runner gives them

    def _snapshot(self, batch: FlockBatch, setups: list[Setup], w: int, world: Any) -> Snapshot:
        return Snapshot.of(batch.world(w, setups[w].state.roles), world, self.maze)

    def controls(
        self, batch: FlockBatch, predicted: NDArray[np.float64], setups: list[Setup], world: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        b, m = batch.shape[0], self.birds.shape[0]
        turns, speed_changes = np.empty((b, m)), np.empty((b, m))
        for w, (p, su) in enumerate(zip(self.policies, setups, strict=True)):
            c = p.act(self._snapshot(batch, setups, w, world), self.birds, su.streams.policy)
            turns[w], speed_changes[w] = c.turns, c.speed_changes
        return turns, speed_changes

    def observe(self, rewards: NDArray[np.float64]) -> None:
        for p, r in zip(self.policies, rewards, strict=True):
            p.observe(r)

    def finish(
        self, batch: FlockBatch, predicted: NDArray[np.float64], setups: list[Setup], world: Any
    ) -> None:
        for w, p in enumerate(self.policies):
            p.end_episode(self._snapshot(batch, setups, w, world), self.birds)


def batch_team(teams: list[Team], size: int, maze: Maze | None = None) -> _BatchTeam | None:
    """Team ``k`` of every world (``teams``, one a world, flocks of ``size``, in ``maze``
    if any) as one batched team, when its policies can act as one: linear Q-learners on
    one feature set with a batch kernel (follow-v2, flock-v1, flock-v2 up to
    ``BRUTE_LIMIT`` birds, maze-v1: follow-v2's kernel and the walls sensed for every
    action at once), or such learners on flock-v1 behind noise models (any mix, each
    world its own); else None."""
    wrapped = [t.policy for t in teams]
    noisy = isinstance(wrapped[0], NoisyPolicy)
    if noisy:
        if not all(isinstance(p, NoisyPolicy) for p in wrapped):
            return None
        bases = [p.base for p in wrapped]  # type: ignore[attr-defined]
    else:
        bases = wrapped
    if not all(isinstance(p, LinearQPolicy) for p in bases):
        return None
    features = bases[0].feature_set  # type: ignore[attr-defined]
    if any(p.feature_set.name != features.name for p in bases):  # type: ignore[attr-defined]
        return None
    plain = features.name.removesuffix(BIAS_SUFFIX)
    derived = {  # feature sets computed from another's kernel: (kind, the kernel's set)
        "follow-v1": ("follow_v1", "follow-v2"),
        "maze-v1": ("maze", "follow-v2"),
        "flock-walls-v1": ("flock_walls", "flock-v1"),
    }
    if not noisy and plain in derived and get_feature_set(derived[plain][1]).fast is not None:
        team = _BatchTeam.of(teams)
        team.kernel, team.maze, team.bias = derived[plain][0], maze, plain != features.name
        return team
    if features.fast is None:
        return None
    kernel = "perceived" if noisy else features.kernel
    if kernel in ("flock_v1", "flock_v2", "follow_v2", "perceived"):
        return _BatchTeam.of(teams)
    return None


def team_actions(
    team: _BatchTeam,
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    setups: list[Setup],
    world: Any,
) -> NDArray[np.intp]:
    """The actions (B, M) of a :func:`batch_team` in every world, each world's draws from
    its own streams, learning as it goes where its policies learn: LinearQPolicy.act
    world by world."""
    b, m = batch.shape[0], team.birds.shape[0]
    explore = np.empty((b, m), bool)
    uniform = np.empty((b, m), np.intp)
    for w, (p, su) in enumerate(zip(team.policies, setups, strict=True)):
        exploration_draws(m, p.epsilon, su.streams.policy, out=(explore[w], uniform[w]))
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
    # FeatureLearner.act_on_features on the (M, 91, F) features
    phi = _features(team, batch, predicted, world)
    values = np.matmul(phi, team.weights[:, None, :, None])[..., 0]
    if team.learning and team.pending_rewards is not None:
        team.learn(values.max(axis=2))
        values = np.matmul(phi, team.weights[:, None, :, None])[..., 0]
    actions = np.where(explore, uniform, np.argmax(values, axis=-1))
    if team.learning:
        rows = np.arange(b)[:, None], np.arange(m)[None, :]
        team.pending_phi, team.pending_rewards = phi[rows[0], rows[1], actions], None
    return actions


def _features(
    team: _BatchTeam, batch: FlockBatch, predicted: NDArray[np.float64], world: Any
) -> NDArray[np.float64]:
    """The team's features (B, M, 91, F): follow-v2, or flock-v1 through its sensors
    (:class:`boidlab.policies.noisy.NoisyPolicy`), or plain flock-v1 (kept features)."""
    args = (batch.positions, batch.headings, batch.speeds)
    if team.kernel == "follow_v2":
        return fast.batch_follow_v2_features(*args, predicted, team.birds, LEADER, world)
    if team.kernel == "follow_v1":  # follow-v2's change of distance, and inside the radius
        v2 = fast.batch_follow_v2_features(*args, predicted, team.birds, LEADER, world)
        phi = np.stack([v2[..., 0], (v2[..., 2] > 0.0).astype(np.float64)], axis=-1)
        if team.bias:
            phi = np.concatenate([phi, np.ones((*phi.shape[:-1], 1))], axis=-1)
        return phi
    if team.kernel == "flock_v2":
        return fast.batch_flock_v2_features(*args, predicted, team.birds, LEADER, world)
    if team.kernel in ("maze", "flock_walls"):
        # maze-v1 (follow-v2) or flock-walls-v1 (flock-v1), the walls after each action,
        # the bias
        if team.kernel == "maze":
            base = fast.batch_follow_v2_features(*args, predicted, team.birds, LEADER, world)
        else:
            base = _flock_v1_features(team, batch, predicted, world)
        parts = [base, _wall_closeness(team, batch, world)[..., None]]
        if team.bias:
            parts.append(np.ones((*base.shape[:-1], 1)))
        return np.concatenate(parts, axis=-1)
    if team.kernel == "perceived":
        seen_pos, seen_pred, seen = _view(team, batch, world)
        return fast.batch_perceived_flock_v1(
            *args, team.birds, seen_pos, seen_pred, seen, LEADER, world
        )
    return _flock_v1_features(team, batch, predicted, world)


def _flock_v1_features(
    team: _BatchTeam, batch: FlockBatch, predicted: NDArray[np.float64], world: Any
) -> NDArray[np.float64]:
    """flock-v1 (B, M, 91, 4) of the team's birds: the batch decision kernel's kept
    features, as ``flock_v1_features`` answers them."""
    none = np.full((batch.shape[0], team.birds.shape[0]), -1, np.intp)
    weights = np.zeros((batch.shape[0], 4))  # the choice is not wanted, only the features
    kept = fast.batch_flock_v1_decide(
        batch.positions,
        batch.headings,
        batch.speeds,
        predicted,
        team.birds,
        LEADER,
        world,
        weights,
        none,
        keep=True,
    )[3]
    return np.ascontiguousarray(kept.transpose(0, 1, 3, 2))  # as flock_v1_features


def _wall_closeness(team: _BatchTeam, batch: FlockBatch, world: Any) -> NDArray[np.float64]:
    """maze-v1's wall feature (B, M, 91): where each action takes each bird, as
    ``candidate_moves`` places it (every bird of every world as one flock)."""
    b, n = batch.shape
    m = team.birds.shape[0]
    if team.maze is None:
        return np.zeros((b, m, N_ACTIONS))
    birds = (np.arange(b)[:, None] * n + team.birds[None, :]).ravel()
    moves = candidate_moves(batch.flat(), birds, world.max_speed)
    return wall_closeness(team.maze, moves.positions).reshape(b, m, N_ACTIONS)


def _view(
    team: _BatchTeam, batch: FlockBatch, world: Any
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Every world's view (:func:`boidlab.policies.noisy.sense`), each world's draws from
    its own sensor: where each observer sees the others now and one step on (B, M, N, 2)
    and which it sees (B, M, N). Worlds of different noise models are sensed model by
    model."""
    (b, n), m = batch.shape, team.birds.shape[0]
    if len(team.senses) == 1:
        v = sense(team.senses[0].sensors, *_worlds(batch), team.birds, LEADER, world)
        return v.positions, v.predicted, v.seen
    positions, predicted = np.empty((b, m, n, 2)), np.empty((b, m, n, 2))
    seen = np.empty((b, m, n), dtype=bool)
    for senses in team.senses:
        w = senses.worlds
        v = sense(senses.sensors, *_worlds(batch, w), team.birds, LEADER, world)
        positions[w], predicted[w], seen[w] = v.positions, v.predicted, v.seen
    return positions, predicted, seen


def _worlds(batch: FlockBatch, worlds: NDArray[np.intp] | None = None) -> tuple[Any, ...]:
    """Positions, headings and speeds of the batch's worlds (``worlds`` of them)."""
    if worlds is None:
        return batch.positions, batch.headings, batch.speeds
    return batch.positions[worlds], batch.headings[worlds], batch.speeds[worlds]
