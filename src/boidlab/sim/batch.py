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

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch, collide_batch, integrate_batch
from boidlab.core.errors import BoidlabError
from boidlab.core.leaders import fly_as_one, one_flight
from boidlab.core.maze import Maze
from boidlab.core.world import FlockState
from boidlab.policies import Policy
from boidlab.policies.base import BatchTeam
from boidlab.sim.runner import Episode, Setup, Team

LEADER = 0
"""The leader's index in every world of a batch (``Setup.leader`` of every setup)."""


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
    controls for every world (its policies' :meth:`Policy.batched` team: linear Q-learners
    through their batched features, rule-based followers in one array call, anything else
    world by world), one move, in a maze one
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
    roles = first.state.roles
    teams = [
        batch_team([su.teams[k] for su in setups], roles, maze) for k in range(len(first.teams))
    ]
    scored = range(len(teams)) if score_all else (len(teams) - 1,)
    rngs = [su.streams.policy for su in setups]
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
                batch, predicted, rngs, world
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
        team.finish(batch, predicted, world)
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


def batch_team(teams: Sequence[Team], roles: NDArray[np.int8], maze: Maze | None) -> BatchTeam:
    """Team ``k`` of every world (``teams``, one a world) as one :class:`BatchTeam`: its
    first policy's class decides how they act together (:meth:`Policy.batched`: in one
    array call where they can, else world by world)."""
    policies = [t.policy for t in teams]
    return type(policies[0]).batched(policies, teams[0].birds, roles, maze)
