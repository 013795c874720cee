"""The authors' episodes: their starts, their leaders and their update order.

Their birds move one after another in a fixed order and each sees the birds that
have already moved (in boidlab every bird decides from one snapshot). The orders,
as their scripts run them:

- follow training: the learner acts and moves, then the circling leader moves;
- follow evaluation: the leader moves, then the follower acts on what it saw
  before the leader moved, and moves;
- flock training: the follower acts and moves, the leader moves, then the
  learner acts on where both now are, and moves;
- flock evaluation: the leader moves, the follower acts on its old view and
  moves, then each flock bird in turn acts on where every bird now is, and moves;
- maze: the learner acts and moves, then the leader jumps along its plan.

Each function flies one run per seed, the seeds as one batch of worlds (arrays with a
leading axis; one seed is a batch of one, and a seed flies the same in any batch).
Each world draws from its seed's streams (:mod:`boidlab.sim.seeding`): starts
from ``init``, the leader's jumps from ``leader``, exploration from ``policy`` (each
step, each learner in turn draws for the birds it moves, :func:`exploration_draws`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.authors.birds import (
    CirclingLeaders,
    JumpyLeaders,
    PlannedLeaders,
    bounded,
    learner_move,
    learner_velocity,
    rules_velocity,
    velocity_heading,
)
from boidlab.authors.features import (
    FLOCK_FEATURES,
    FOLLOW_ACTIONS,
    FOLLOW_FEATURES,
    MAZE_ACTIONS,
    MAZE_FEATURES,
    flock_features,
    follow_features,
    maze_features,
)
from boidlab.authors.learner import AuthorsLearners
from boidlab.authors.mazes import authors_maze
from boidlab.authors.protocol import AuthorsProtocol
from boidlab.authors.rewards import flock_reward, follow_reward, maze_reward
from boidlab.core.errors import BoidlabError
from boidlab.core.geometry import distances
from boidlab.core.world import Role
from boidlab.metrics.flock import FlockMetricsDefinition, flock_metrics_over
from boidlab.metrics.follow import FollowMetricsConfig, follow_step_metrics, summarize_follow
from boidlab.sim.seeding import Purpose, Streams, episode_streams

Weights = Mapping[str, float]
Progress = Callable[[int, float], None]

CENTRE = (500.0, 300.0)
"""Where their follow and flock leaders start (heading north)."""
FOLLOW_TRAIN_START = (460.0, 300.0)
"""Follow training: the learner's start, 40 units from the circling leader (heading east)."""
FOLLOW_EVAL_START = {"q": (450.0, 300.0), "rules": (550.0, 400.0)}
"""Follow evaluation: the follower's start; a learned one heads east."""
FLOCK_TRAIN_LEARNER = (100.0, 100.0)
"""Flock training: the learner's start, about 450 units from the leader."""
FLOCK_FOLLOWER = (450.0, 300.0)
EAST = 90.0

FLOCK_BIRDS = {"3": 1, "16": 15}
"""The authors' flocks: the leader, the follower and this many flock birds (their
"flock of 16" is 17 birds, measured over the 16 that are not the leader)."""


@dataclass
class TrainedAuthors:
    """A learner trained under the protocol and its reward per training episode."""

    weights: dict[str, float]
    episode_rewards: NDArray[np.float64]


@dataclass
class FlockTrack:
    """An authors' flock run, every step: positions (T, N, 2), headings (T, N) in
    boidlab's convention, roles (N,) (the leader first, the follower second)."""

    positions: NDArray[np.float64]
    headings: NDArray[np.float64]
    roles: NDArray[np.int8]

    def metrics(self, definition: FlockMetricsDefinition) -> dict[str, float]:
        """The run's mean of every flock metric by ``definition``."""
        per_step = flock_metrics_over(self.positions, self.headings, self.roles, definition)
        return {name: float(np.mean(v)) for name, v in per_step.items()}


@dataclass
class FollowTrack:
    """An authors' follow run, every step: the distance to the leader before and after
    it, the follower's and the leader's headings after it (the leader's also as their
    metric reads it: :attr:`JumpyLeaders.reported_heading`), and whether it is learned."""

    distance_before: NDArray[np.float64]
    distance_after: NDArray[np.float64]
    follower_headings: NDArray[np.float64]
    leader_headings: NDArray[np.float64]
    leader_reported: NDArray[np.float64]
    learned: bool

    def metrics(self, definition: FollowMetricsConfig) -> dict[str, float]:
        """The run's follow table by ``definition`` (counts summed, angles averaged)."""
        per_step = follow_step_metrics(
            self.distance_before,
            self.distance_after,
            self.follower_headings,
            self.leader_headings,
            definition,
            learned=self.learned,
            leader_reported=self.leader_reported,
        )
        return summarize_follow(per_step)


def _streams(seeds: Sequence[int], purpose: Purpose, episodes: int) -> list[list[Streams]]:
    """Each seed's streams, episode by episode: [episode][world]."""
    if not seeds:
        raise BoidlabError("the authors' runs need at least one seed")
    per_seed = [episode_streams(s, purpose, episodes) for s in seeds]
    return [list(worlds) for worlds in zip(*per_seed, strict=True)]


def _learned(name: str) -> bool:
    if name not in ("q", "rules"):
        raise BoidlabError(f"the authors' policies are q and rules, got {name!r}")
    return name == "q"


def _check_weights(policy: str, weights: Sequence[Weights | None], seeds: Sequence[int]) -> None:
    if len(weights) != len(seeds):
        raise BoidlabError(f"{len(seeds)} seeds need as many weights, got {len(weights)}")
    if policy == "q" and any(w is None for w in weights):
        raise BoidlabError("the authors' learned birds need weights")


def _start(point: tuple[float, float], b: int) -> NDArray[np.float64]:
    return np.tile(np.array(point, dtype=np.float64), (b, 1))


def train_follow(
    protocol: AuthorsProtocol, seeds: Sequence[int], progress: Progress | None = None
) -> list[TrainedAuthors]:
    """Their follow training, one learner a seed: ``follow_episodes`` of
    ``follow_steps`` on the circling leader, the learner starting 40 units from it."""
    p = protocol
    b = len(seeds)
    learner = AuthorsLearners(
        FOLLOW_FEATURES,
        [None] * b,
        epsilon=p.train_epsilon,
        gamma=p.follow_gamma,
        eta0=p.follow_eta0,
    )
    turns, changes = FOLLOW_ACTIONS
    rewards = np.empty((b, p.follow_episodes))
    for e, worlds in enumerate(_streams(seeds, Purpose.TRAIN, p.follow_episodes)):
        rngs = [w.policy for w in worlds]
        leader = CirclingLeaders(p, CENTRE, b)
        pos, heading, speed = (
            _start(FOLLOW_TRAIN_START, b),
            np.full(b, EAST),
            np.full(b, p.start_speed),
        )
        phi = follow_features(pos, heading, leader.position, leader.speed, p)
        total = np.zeros(b)
        for _ in range(p.follow_steps):
            a = learner.choose(phi, *(d[:, 0] for d in learner.draws(rngs, 1, turns.size)))
            before = distances(pos, leader.position)
            pos, heading, speed = learner_move(pos, heading, speed, turns[a], changes[a], p)
            leader.move()
            reward = follow_reward(before, distances(pos, leader.position), p)
            next_phi = follow_features(pos, heading, leader.position, leader.speed, p)
            learner.update(phi[np.arange(b), a], reward, next_phi)
            phi = next_phi
            total += reward
        rewards[:, e] = total
        if progress is not None:
            progress(e, float(total.mean()))
    return [TrainedAuthors(learner.weights_of(w), rewards[w]) for w in range(b)]


def evaluate_follow(
    protocol: AuthorsProtocol,
    policy: str,
    seeds: Sequence[int],
    weights: Sequence[Weights | None] | None = None,
) -> list[FollowTrack]:
    """Their follow evaluation, a run a seed: ``eval_steps`` behind the jumping leader;
    ``policy`` is ``q`` (each seed's ``weights``, exploring at ``eval_epsilon``) or
    ``rules``."""
    p = protocol
    b = len(seeds)
    learned = _learned(policy)
    weights = list(weights) if weights is not None else [None] * b
    _check_weights(policy, weights, seeds)
    (worlds,) = _streams(seeds, Purpose.EVAL, 1)
    leader = JumpyLeaders(p, CENTRE, [w.leader for w in worlds])
    rngs = [w.policy for w in worlds]
    pos = _start(FOLLOW_EVAL_START[policy], b)
    heading, speed = np.full(b, EAST), np.full(b, p.start_speed)
    if learned:
        learner = AuthorsLearners(FOLLOW_FEATURES, weights, epsilon=p.eval_epsilon)
    else:
        velocity = np.array([w.init.integers(1, 11, size=2) / 10.0 for w in worlds])
    turns, changes = FOLLOW_ACTIONS
    steps = p.eval_steps
    out = {k: np.empty((steps, b)) for k in ("before", "after", "heading", "leader", "reported")}
    seen_pos, seen_leader = pos.copy(), leader.position.copy()
    for t in range(steps):
        leader.move()
        if learned:  # acts on what it saw before the leader moved
            phi = follow_features(seen_pos, heading, seen_leader, leader.speed, p)
            a = learner.choose(phi, *(d[:, 0] for d in learner.draws(rngs, 1, turns.size)))
            pos, heading, speed = learner_move(pos, heading, speed, turns[a], changes[a], p)
        else:  # reads the leader where it now is
            velocity = rules_velocity(
                pos, velocity, leader.position[:, None, :], leader.velocity[:, None, :], p
            )
            pos = pos + velocity
            heading = velocity_heading(velocity)
        out["before"][t] = distances(seen_pos, seen_leader)
        out["after"][t] = distances(pos, leader.position)
        out["heading"][t] = heading
        out["leader"][t] = leader.heading
        out["reported"][t] = leader.reported_heading
        seen_pos, seen_leader = pos.copy(), leader.position.copy()
    return [
        FollowTrack(
            out["before"][:, w],
            out["after"][:, w],
            out["heading"][:, w],
            out["leader"][:, w],
            out["reported"][:, w],
            learned,
        )
        for w in range(b)
    ]


def train_flock(
    protocol: AuthorsProtocol,
    followers: Sequence[Weights],
    seeds: Sequence[int],
    progress: Progress | None = None,
) -> list[TrainedAuthors]:
    """Their flock training, one learner a seed: ``flock_episodes`` of ``flock_steps``,
    the leader from the centre, the follower (each seed's ``followers`` weights,
    exploring) beside it, the learner from (100, 100). With
    ``update_with_next_features`` the update scores the action taken by its features
    from the next state (their bug)."""
    p = protocol
    b = len(seeds)
    if len(followers) != b:
        raise BoidlabError(f"{b} seeds need as many followers, got {len(followers)}")
    learner = AuthorsLearners(
        FLOCK_FEATURES,
        [None] * b,
        epsilon=p.train_epsilon,
        gamma=p.flock_gamma,
        eta0=p.flock_eta0,
    )
    guide = AuthorsLearners(FOLLOW_FEATURES, followers, epsilon=p.train_epsilon)
    turns, changes = FOLLOW_ACTIONS
    rows = np.arange(b)
    rewards = np.empty((b, p.flock_episodes))
    for e, worlds in enumerate(_streams(seeds, Purpose.TRAIN, p.flock_episodes)):
        rngs = [w.policy for w in worlds]
        leader = JumpyLeaders(p, CENTRE, [w.leader for w in worlds])
        f_pos, f_heading = _start(FLOCK_FOLLOWER, b), np.full(b, EAST)
        pos, heading = _start(FLOCK_TRAIN_LEARNER, b), np.full(b, EAST)
        f_speed, speed = np.full(b, p.start_speed), np.full(b, p.start_speed)
        total = np.zeros(b)
        for _ in range(p.flock_steps):
            flock_before = np.stack([leader.position, f_pos], axis=1)
            before = pos
            phi_f = follow_features(f_pos, f_heading, leader.position, leader.speed, p)
            c = guide.choose(phi_f, *(d[:, 0] for d in guide.draws(rngs, 1, turns.size)))
            f_pos, f_heading, f_speed = learner_move(
                f_pos, f_heading, f_speed, turns[c], changes[c], p
            )
            leader.move()
            phi = flock_features(pos, heading, leader.position, f_pos[:, None, :], p)
            a = learner.choose(phi, *(d[:, 0] for d in learner.draws(rngs, 1, turns.size)))
            pos, heading, speed = learner_move(pos, heading, speed, turns[a], changes[a], p)
            flock_after = np.stack([leader.position, f_pos], axis=1)
            reward = flock_reward(before, flock_before, pos, flock_after, p)
            next_phi = flock_features(pos, heading, leader.position, f_pos[:, None, :], p)
            scored = next_phi[rows, a] if p.update_with_next_features else phi[rows, a]
            learner.update(scored, reward, next_phi)
            total += reward
        rewards[:, e] = total
        if progress is not None:
            progress(e, float(total.mean()))
    return [TrainedAuthors(learner.weights_of(w), rewards[w]) for w in range(b)]


def evaluate_flock(
    protocol: AuthorsProtocol,
    size: str,
    policy: str,
    followers: Sequence[Weights],
    seeds: Sequence[int],
    weights: Sequence[Weights | None] | None = None,
) -> list[FlockTrack]:
    """Their flock evaluation, a run a seed: the leader, the follower (each seed's
    ``followers`` weights) and ``FLOCK_BIRDS[size]`` flock birds flown by ``policy``
    (``q`` with each seed's ``weights``, or ``rules``), scattered over the whole area
    (learned ones heading north), ``eval_steps`` steps, everyone exploring at
    ``eval_epsilon``."""
    p = protocol
    if size not in FLOCK_BIRDS:
        raise BoidlabError(f"the authors' flocks are of {', '.join(FLOCK_BIRDS)}, got {size!r}")
    b = len(seeds)
    learned = _learned(policy)
    weights = list(weights) if weights is not None else [None] * b
    _check_weights(policy, weights, seeds)
    if len(followers) != b:
        raise BoidlabError(f"{b} seeds need as many followers, got {len(followers)}")
    k = FLOCK_BIRDS[size]
    n = k + 2
    (worlds,) = _streams(seeds, Purpose.EVAL, 1)
    rngs = [w.policy for w in worlds]
    leader = JumpyLeaders(p, CENTRE, [w.leader for w in worlds])
    guide = AuthorsLearners(FOLLOW_FEATURES, followers, epsilon=p.eval_epsilon)
    pos = np.empty((b, n, 2))
    heading = np.zeros((b, n))
    speed = np.full((b, n), p.start_speed)
    velocity = np.zeros((b, n, 2))
    pos[:, 0] = leader.position
    pos[:, 1], heading[:, 1] = FLOCK_FOLLOWER, EAST
    for w, streams in enumerate(worlds):  # their randint(0, width): both ends included
        for i in range(2, n):
            pos[w, i] = (
                streams.init.integers(0, int(p.width) + 1),
                streams.init.integers(0, int(p.height) + 1),
            )
            if not learned:
                velocity[w, i] = streams.init.integers(1, 11, size=2) / 10.0
    if learned:
        flocker = AuthorsLearners(FLOCK_FEATURES, weights, epsilon=p.eval_epsilon)
    flock_role = Role.LEARNER if learned else Role.RULES
    roles = np.array([Role.LEADER, Role.FOLLOWER] + [flock_role] * k, dtype=np.int8)
    turns, changes = FOLLOW_ACTIONS
    steps = p.eval_steps
    positions = np.empty((steps, b, n, 2))
    headings = np.empty((steps, b, n))
    seen_follower, seen_leader = pos[:, 1].copy(), leader.position.copy()
    everyone = np.arange(n)
    for t in range(steps):
        leader.move()
        pos[:, 0], heading[:, 0] = leader.position, leader.heading
        phi_f = follow_features(seen_follower, heading[:, 1], seen_leader, leader.speed, p)
        c = guide.choose(phi_f, *(d[:, 0] for d in guide.draws(rngs, 1, turns.size)))
        pos[:, 1], heading[:, 1], speed[:, 1] = learner_move(
            pos[:, 1], heading[:, 1], speed[:, 1], turns[c], changes[c], p
        )
        if learned:
            explore, uniform = flocker.draws(rngs, k, turns.size)
        else:
            velocity[:, 0] = leader.velocity
            velocity[:, 1] = learner_velocity(heading[:, 1], speed[:, 1], p)
        for i in range(2, n):  # one after another: bird i sees birds 2..i-1 moved
            if learned:
                others = everyone[(everyone != i) & (everyone != 0)]
                phi = flock_features(pos[:, i], heading[:, i], pos[:, 0], pos[:, others], p)
                a = flocker.choose(phi, explore[:, i - 2], uniform[:, i - 2])
                pos[:, i], heading[:, i], speed[:, i] = learner_move(
                    pos[:, i], heading[:, i], speed[:, i], turns[a], changes[a], p
                )
            else:
                seen = everyone[everyone != i]
                velocity[:, i] = rules_velocity(
                    pos[:, i], velocity[:, i], pos[:, seen], velocity[:, seen], p
                )
                pos[:, i] = pos[:, i] + velocity[:, i]
                heading[:, i] = velocity_heading(velocity[:, i])
        seen_follower, seen_leader = pos[:, 1].copy(), pos[:, 0].copy()
        positions[t] = pos
        headings[t] = heading
    return [FlockTrack(positions[:, w], headings[:, w], roles) for w in range(b)]


def train_maze(
    protocol: AuthorsProtocol, seeds: Sequence[int], progress: Progress | None = None
) -> list[TrainedAuthors]:
    """Their maze training, one learner a seed: ``maze_episodes`` trials of
    ``maze_steps`` on the train maze, the learner starting where the leader does."""
    p = protocol
    b = len(seeds)
    maze = authors_maze("train")
    learner = AuthorsLearners(
        MAZE_FEATURES,
        [None] * b,
        epsilon=p.maze_train_epsilon,
        gamma=p.maze_gamma,
        eta0=p.maze_eta0,
    )
    turns, changes = MAZE_ACTIONS
    rewards = np.empty((b, p.maze_episodes))
    for e, worlds in enumerate(_streams(seeds, Purpose.TRAIN, p.maze_episodes)):
        rngs = [w.policy for w in worlds]
        leader = PlannedLeaders(maze.path, maze.start, b)
        pos = _start(maze.start, b)
        heading, speed = np.full(b, EAST), np.full(b, p.start_speed)
        phi = maze_features(pos, heading, leader.position, leader.speed, maze, p)
        total = np.zeros(b)
        for _ in range(p.maze_steps):
            a = learner.choose(phi, *(d[:, 0] for d in learner.draws(rngs, 1, turns.size)))
            before = distances(pos, leader.position)
            pos, heading, speed = learner_move(pos, heading, speed, turns[a], changes[a], p)
            leader.move()
            reward = maze_reward(before, distances(pos, leader.position), maze.box_clear(pos), p)
            next_phi = maze_features(pos, heading, leader.position, leader.speed, maze, p)
            learner.update(phi[np.arange(b), a], reward, next_phi)
            phi = next_phi
            total += reward
        rewards[:, e] = total
        if progress is not None:
            progress(e, float(total.mean()))
    return [TrainedAuthors(learner.weights_of(w), rewards[w]) for w in range(b)]


def evaluate_maze(
    protocol: AuthorsProtocol,
    maze_name: str,
    policy: str,
    seeds: Sequence[int],
    weights: Sequence[Weights | None] | None = None,
) -> list[dict[str, float]]:
    """``maze_runs`` runs of ``maze_steps`` a seed on the authors' ``maze_name`` maze,
    all as one batch: each seed's mean total reward, steps charged for a wall and
    distance to the leader over its runs.

    ``q`` flies each seed's ``weights`` (at ``maze_eval_epsilon``); ``rules`` is their
    maze baseline, a bird that never steers: it keeps the random velocity it starts
    with.
    """
    p = protocol
    maze = authors_maze(maze_name)
    learned = _learned(policy)
    weights = list(weights) if weights is not None else [None] * len(seeds)
    _check_weights(policy, weights, seeds)
    runs = p.maze_runs
    streams = [s for seed in seeds for s in episode_streams(seed, Purpose.EVAL, runs)]
    b = len(streams)
    rngs = [s.policy for s in streams]
    leader = PlannedLeaders(maze.path, maze.start, b)
    pos = _start(maze.start, b)
    if learned:
        learner = AuthorsLearners(
            MAZE_FEATURES, [w for w in weights for _ in range(runs)], epsilon=p.maze_eval_epsilon
        )
        heading, speed = np.full(b, EAST), np.full(b, p.start_speed)
    else:
        velocity = np.array([s.init.integers(1, 11, size=2) / 10.0 for s in streams])
        velocity = bounded(velocity, p.maze_rules_cap)
    turns, changes = MAZE_ACTIONS
    reward, walls, gap = np.zeros(b), np.zeros(b), np.zeros(b)
    for _ in range(p.maze_steps):
        before = distances(pos, leader.position)
        if learned:
            phi = maze_features(pos, heading, leader.position, leader.speed, maze, p)
            a = learner.choose(phi, *(d[:, 0] for d in learner.draws(rngs, 1, turns.size)))
            pos, heading, speed = learner_move(pos, heading, speed, turns[a], changes[a], p)
        else:
            pos = pos + velocity
        leader.move()
        after = distances(pos, leader.position)
        clear = maze.box_clear(pos)
        reward += maze_reward(before, after, clear, p)
        walls += ~clear
        gap += after
    per_run = np.stack([reward, walls, gap / p.maze_steps], axis=1).reshape(len(seeds), runs, 3)
    means = per_run.mean(axis=1)
    return [
        {"total_reward": float(m[0]), "wall_steps": float(m[1]), "leader_distance": float(m[2])}
        for m in means
    ]
