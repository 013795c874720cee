"""The one episode loop: B episodes of one kind flown in lockstep, a step at a time
(:class:`Flight`), one world alone (:class:`Simulation`, :func:`run_episode`) or a batch
(:func:`fly_batch`).

Each step: the leaders' controls, each team's controls, one move (in a maze one wall
check), the rewards of the teams that take them, and the task's metrics. World ``w``'s
birds are the rows ``w`` of arrays (B, N, ...), and every world draws from its own
streams in the order its episode alone draws (the leader's turn, each team's explorers,
each sensor's noise). The two ways differ only in who computes:

- alone (``batched=False``): each team's policy acts on its world's snapshot
  (:meth:`boidlab.policies.Policy.act`), and the task scores it with its one-world
  :meth:`~boidlab.sim.episode.Task.reward` and ``step_metrics``: the references;
- batched: each team acts as its policies' batched form (:meth:`Policy.batched`: the
  linear learners' batched features and updates, the rule-based followers in one array
  call, anything else world by world) and the task scores every world at once
  (``reward_batch``, ``metrics_batch``).

Each batched form does its reference's operations, so each world flies, and each learner
learns, the same, bit for bit, as alone (the tests hold them to that), at a fraction of
the cost: a step of a small world costs mostly calls, and here B worlds share them. One
form is faster and not exact: the Reynolds flock alone in a world
(:meth:`FlockRulesPolicy.step_batch`, one compiled step) sums each bird's neighbours
over all pairs where a world alone goes over its cells, so chaos parts its runs from the
world alone after some steps: the same flocks, not the same last digits.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch, collide_batch, integrate_batch
from boidlab.core.errors import BoidlabError
from boidlab.core.leaders import fly_as_one, one_flight
from boidlab.core.maze import Maze
from boidlab.core.world import FlockState, WorldConfig
from boidlab.features.base import Snapshot
from boidlab.policies import Policy
from boidlab.policies.base import BatchTeam, WorldByWorld
from boidlab.sim.episode import (
    Episode,
    Setup,
    Team,
    metrics_world_by_world,
    rewards_world_by_world,
)


class Flight:
    """B episodes of one kind (``setups``, one a world: the same flock size, leader,
    teams, task, world and maze) flown in lockstep, a step at a time.

    ``batched``: each team as its policies' batched form and the task's batched scores
    (else the policies and the task world by world: the references). ``rewarded``: the
    teams whose rewards are taken and reported each step (default all; a team that
    learns always takes its own).
    """

    def __init__(
        self,
        setups: Sequence[Setup],
        *,
        batched: bool = True,
        rewarded: Sequence[int] | None = None,
    ) -> None:
        if not setups:
            raise BoidlabError("a batch of episodes needs at least one setup")
        first = setups[0]
        for su in setups[1:]:
            if (
                su.state.n != first.state.n
                or len(su.teams) != len(first.teams)
                or su.leader != first.leader
            ):
                raise BoidlabError(
                    "the worlds of a batch need the same flock size, leader and teams, got "
                    f"{first.state.n} birds in {len(first.teams)} teams and "
                    f"{su.state.n} in {len(su.teams)}"
                )
        self.setups = list(setups)
        self.batched = batched
        self.world, self.maze, self.task = first.world, first.maze, first.task
        self.roles = first.state.roles
        teams = [[su.teams[k] for su in setups] for k in range(len(first.teams))]
        if batched:
            self.teams = [batch_team(t, self.roles, self.maze) for t in teams]
            self._reward: Callable[..., NDArray[np.float64]] = self.task.reward_batch
            self._metrics: Callable[..., NDArray[np.float64]] = self.task.metrics_batch
        else:
            self.teams = [
                WorldByWorld(
                    t[0].birds, [x.policy for x in t], self.roles, self.maze, views=self._views
                )
                for t in teams
            ]
            self._reward = self._reward_alone
            self._metrics = self._metrics_alone
        self.rewarded = frozenset(range(len(teams)) if rewarded is None else rewarded)
        self.rngs = [su.streams.policy for su in setups]
        self.leaders = _Leaders(self.setups, first.leader)
        self.batch = FlockBatch.stack([su.state for su in setups], leader=first.leader)
        self.touched: NDArray[np.bool_] | None = None
        self._now: list[FlockState] | None = None  # the worlds now, made once a step
        self._snapshots: list[Snapshot] | None = None
        self._next: tuple[FlockBatch, list[FlockState]] | None = None
        self.t = 0
        self._extrapolate = self.world.predict_others != "current"
        mover = getattr(self.teams[0], "step", None) if len(self.teams) == 1 else None
        self._mover = mover if self.maze is None and self._controls_all() else None

    def _worlds(self) -> list[FlockState]:
        """Every world now as a :class:`FlockState` (the same objects all step long)."""
        if self._now is None:
            self._now = self.batch.states(self.roles, self.touched)
        return self._now

    def _views(self, batch: FlockBatch, world: WorldConfig) -> list[Snapshot]:
        """Every world's snapshot now, made once a step for all the teams."""
        assert batch is self.batch, "a flight's snapshots are of its worlds now"
        if self._snapshots is None:
            self._snapshots = [Snapshot.of(s, world, self.maze) for s in self._worlds()]
        return self._snapshots

    def _after(self, after: FlockBatch, touched: NDArray[np.bool_] | None) -> list[FlockState]:
        if self._next is None or self._next[0] is not after:
            self._next = (after, after.states(self.roles, touched))
        return self._next[1]

    def _reward_alone(
        self,
        before: FlockBatch,
        after: FlockBatch,
        birds: NDArray[np.intp],
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        return rewards_world_by_world(self.task, self._worlds(), self._after(after, touched), birds)

    def _metrics_alone(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        return metrics_world_by_world(self.task, self._worlds(), self._after(after, touched))

    def _controls_all(self) -> bool:
        """Whether the one team flies every bird but the leader."""
        n, leader = self.batch.shape[1], self.batch.leader
        others = np.delete(np.arange(n), leader)
        return np.array_equal(np.sort(self.teams[0].birds), others)

    def _predicted(self) -> NDArray[np.float64]:
        """Where every deciding bird places the others after the step (B, N, 2), as
        ``predicted_positions`` places them."""
        batch = self.batch
        return batch.positions + batch.velocities if self._extrapolate else batch.positions

    def step(self, metrics: bool = True) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """Advance every world one step; returns each world's rewarded teams' summed
        rewards (B, teams; 0 for a team not rewarded) and, with ``metrics``, the task's
        metrics (B, metrics)."""
        batch = self.batch
        # alone, each policy's snapshot places the others itself (Snapshot.of)
        predicted = self._predicted() if self.batched else batch.positions
        turns = np.zeros(batch.shape)
        speed_changes = np.zeros(batch.shape)
        lead = batch.leader
        turns[:, lead], speed_changes[:, lead] = self.leaders.controls(batch)
        if self._mover is not None:  # one compiled step decides and moves them all
            after = self._mover(batch, self.world, turns[:, lead], speed_changes[:, lead])
        else:
            for team in self.teams:
                turns[:, team.birds], speed_changes[:, team.birds] = team.controls(
                    batch, predicted, self.rngs, self.world
                )
            after = integrate_batch(batch, turns, speed_changes, self.world.max_speed)
        touched = None
        if self.maze is not None:
            exempt = self.setups[0].wall_exempt
            after, touched = collide_batch(batch, after, self.maze, exempt)
        rewards = np.zeros((batch.shape[0], len(self.teams)))
        for k, team in enumerate(self.teams):
            if team.learning or k in self.rewarded:
                r = self._reward(batch, after, team.birds, touched, self.roles)
                team.observe(r)
                rewards[:, k] = r.sum(axis=1)
        values = self._metrics(batch, after, touched, self.roles) if metrics else None
        self.batch, self.touched = after, touched
        self._now = self._next[1] if self._next is not None and self._next[0] is after else None
        self._snapshots = self._next = None
        self.t += 1
        return rewards, values

    def finish(self) -> None:
        """Let the teams close every world's episode from its final state."""
        predicted = self._predicted() if self.batched else self.batch.positions
        for team in self.teams:
            team.finish(self.batch, predicted, self.world)

    def state(self, w: int = 0) -> FlockState:
        """World ``w`` now, as a :class:`FlockState` (its roles; who touched a wall)."""
        return self._worlds()[w]


@dataclass
class _Flown:
    """What :func:`_fly` collected: rewards (B, T, teams), metrics (B, T, K) and, when
    recorded, positions (T, B, N, 2), headings and speeds (T, B, N)."""

    rewards: NDArray[np.float64]
    metrics: dict[str, NDArray[np.float64]]
    positions: NDArray[np.float64] | None = None
    headings: NDArray[np.float64] | None = None
    speeds: NDArray[np.float64] | None = None


def _fly(flight: Flight, steps: int, *, metrics: bool, record: bool) -> _Flown:
    """Fly ``steps`` steps of ``flight`` and close it, collecting what happened."""
    b, n = flight.batch.shape
    rewards = np.empty((b, steps, len(flight.teams)))
    names = tuple(flight.task.metric_names) if metrics else ()
    values = np.empty((b, steps, len(names)))
    if record:
        positions, headings, speeds = (
            np.empty((steps, b, n, 2)),
            np.empty((steps, b, n)),
            np.empty((steps, b, n)),
        )
    for t in range(steps):
        rewards[:, t], step_values = flight.step(metrics)
        if step_values is not None:
            values[:, t] = step_values
        if record:
            after = flight.batch
            positions[t], headings[t], speeds[t] = after.positions, after.headings, after.speeds
    flight.finish()
    # Each world's series contiguous, as an episode's: its sums run in the same order.
    flown = _Flown(
        rewards, {name: np.ascontiguousarray(values[..., k]) for k, name in enumerate(names)}
    )
    if record:
        flown.positions, flown.headings, flown.speeds = positions, headings, speeds
    return flown


class Simulation:
    """One episode, advanced a step at a time (the viewer and the environments drive
    it; so does :func:`run_episode`): a :class:`Flight` of one world, alone (each team's
    policy acts on the world's snapshot, the task scores every team).

    ``state``: the world now; ``t``: the steps flown; ``setup``: what it started from.
    ``batched``: fly it as a batch of one world (the policies' batched forms, the task's
    batched scores: the same episode, bit for bit, with fewer calls a step).
    """

    def __init__(self, setup: Setup, *, batched: bool = False) -> None:
        self.setup = setup
        self.flight = Flight([setup], batched=batched)

    @property
    def state(self) -> FlockState:
        """The world now."""
        return self.flight.state(0)

    @property
    def t(self) -> int:
        """Steps flown so far."""
        return self.flight.t

    def step(self, metrics: bool = True) -> tuple[NDArray[np.float64], dict[str, float]]:
        """Advance one step; return each team's summed reward (teams,) and the step's metrics."""
        rewards, values = self.flight.step(metrics)
        names = self.setup.task.metric_names
        return rewards[0], {} if values is None else dict(
            zip(names, values[0].tolist(), strict=True)
        )

    def finish(self) -> None:
        """Let the learners close the episode from its final snapshot."""
        self.flight.finish()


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
    scored: bool = True,
) -> BatchEpisode:
    """The episodes of ``setups`` (one a world: the same flock size, teams, task, world
    and maze) flown in lockstep as one batched :class:`Flight`, each world as
    :func:`run_episode` flies it alone (but for the Reynolds flock's one compiled step;
    see the module's text).

    The rewards reported are the scored teams' (the last team, or every team with
    ``score_all``; none where not ``scored``, and the rewards are then 0); the teams that
    learn take theirs. ``metrics``: the task's metrics each step; ``record``: every
    world's birds after each step.
    """
    if not setups:
        raise BoidlabError("a batch of episodes needs at least one setup")
    k = len(setups[0].teams)
    teams = list(range(k)) if score_all else [k - 1]
    flight = Flight(setups, rewarded=teams if scored else [])
    flown = _fly(flight, steps, metrics=metrics, record=record)
    out = BatchEpisode(
        flown.rewards[:, :, teams].sum(axis=2),
        flown.metrics,
        flight.batch,
        [su.state for su in setups],
    )
    out.positions, out.headings, out.speeds = flown.positions, flown.headings, flown.speeds
    return out


def run_episode(setup: Setup, steps: int, *, record: bool = False, metrics: bool = True) -> Episode:
    """Fly ``steps`` synchronous steps of one world alone (a :class:`Flight` of one, as
    :class:`Simulation` flies it) and collect what happened; ``metrics=False`` skips the
    task's metrics (training needs only rewards)."""
    flight = Flight([setup], batched=False)
    flown = _fly(flight, steps, metrics=metrics, record=record)
    team_rewards = flown.rewards[0]
    step_rewards = team_rewards.sum(axis=1)
    episode = Episode(
        float(step_rewards.sum()),
        {name: values[0] for name, values in flown.metrics.items()},
        flight.state(0),
        rewards=step_rewards,
        team_rewards=team_rewards,
        start=setup.state,
    )
    if record:
        assert flown.positions is not None and flown.headings is not None
        assert flown.speeds is not None
        episode.positions = flown.positions[:, 0]
        episode.headings = flown.headings[:, 0]
        episode.speeds = flown.speeds[:, 0]
    return episode


class _Leaders:
    """Every world's leader control, each step: from its own path and stream, or one
    control for all while the worlds fly one maze plan from the same state."""

    def __init__(self, setups: list[Setup], leader: int = 0) -> None:
        self.setups = setups
        self.leader = leader
        self.paths = [su.leader_path for su in setups]
        self.shared = one_flight(self.paths)

    def controls(self, batch: FlockBatch) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Turns and speed changes (B,) of the leaders of ``batch``."""
        pos = batch.positions[:, self.leader]
        head = batch.headings[:, self.leader]
        speed = batch.speeds[:, self.leader]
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
