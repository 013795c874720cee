"""A flock with no leader, migrating towards a distant goal (beyond the paper).

Reynolds' flocks have no leader: each bird keeps apart from, aligns with and closes in on
its neighbours, and a *migratory urge* gives the flock somewhere to go. Here that goal is
a beacon far ahead (``goal_distance`` units, in the direction ``goal_heading``), standing
still in the leader's place (bird 0): the rule-based flock's seek towards its leader
becomes the migratory urge (capped at ``rules.seek_max``), and the leader's own velocity,
zero, adds nothing. A learned flock (``q``, trained by the flock experiment) reads the
beacon as it reads a leader: its change of distance to it.

The metrics are those of the flock without the beacon (cohesion, separation, alignment,
polarization, groups), and the reward is the learner's crash penalty alone, for
evaluation; the task trains nothing of its own.

This module is also the worked example of docs/architecture.md's recipe for a new
experiment: a configuration, a task (rewards and metrics), a setup, a spec; plus one line
in :mod:`boidlab.tasks.registry` and a test.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.geometry import heading_vectors
from boidlab.core.leaders import LeaderConfig, LeaderPath
from boidlab.core.neighbours import count_within
from boidlab.core.world import FlockState, Role, WorldConfig, make_state, policy_role
from boidlab.metrics.flock import FLOCK_METRICS, flock_step_metrics
from boidlab.policies import Policy
from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy
from boidlab.sim.episode import Episode, Setup, TaskBase, Team
from boidlab.sim.seeding import Streams
from boidlab.tasks.flock import check_size, trained_too_close
from boidlab.tasks.spec import Option, TaskSpec

BEACON = 0
"""The beacon's index: the leader's place in the arrays."""

METRICS = {
    name: FLOCK_METRICS[name]
    for name in ("cohesion", "separation", "alignment", "polarization", "groups")
}


@dataclass(frozen=True)
class LeaderlessConfig:
    """Everything that defines a leader-less migrating flock."""

    goal_distance: float = doc("How far ahead of the flock the goal stands, world units.", 1e5)
    goal_heading: float = doc("The goal's direction from the flock, degrees (east 90).", 90.0)
    spacing: float = doc("Typical gap between birds at the start, world units.", 40.0)
    speed: float = doc("Every bird's speed at the start, units per step.", 2.0)
    heading_spread: float = doc(
        "Start headings are the goal's direction plus a uniform draw within this, degrees.",
        180.0,
    )
    group_radius: float = doc("Birds closer than this are in one group (metrics).", 60.0)
    world: WorldConfig = doc("The world.", WorldConfig())
    rules: FlockRulesConfig = doc(
        "The Reynolds flock (its leader urge: the goal).", FlockRulesConfig()
    )

    def __post_init__(self) -> None:
        check_fields(self, "leaderless")
        require_positive(
            "leaderless",
            goal_distance=self.goal_distance,
            spacing=self.spacing,
            speed=self.speed,
            group_radius=self.group_radius,
        )


class Beacon(LeaderPath):
    """The goal, standing still where :meth:`start` put it."""

    def __init__(self, position: NDArray[np.float64], heading: float, world: WorldConfig):
        super().__init__(LeaderConfig(), world)
        self.position, self.heading = position, heading

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        return self.position.copy(), self.heading

    def control(
        self, position: np.ndarray, heading: float, speed: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        return 0.0, 0.0


class LeaderlessTask(TaskBase):
    """The learner's crash penalty, and the flock's metrics without the beacon."""

    metric_names = tuple(METRICS)

    def __init__(self, config: LeaderlessConfig) -> None:
        self.config = config

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        radius = self.config.world.penalty_radius
        return -count_within(after.positions[birds], after.positions, birds, radius).astype(
            np.float64
        )

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        flock = after.roles != Role.LEADER
        anyone = np.zeros(int(flock.sum()), dtype=bool)
        anyone[0] = True  # only leader_distance reads who leads, and it is not reported
        values = flock_step_metrics(
            after.positions[flock],
            after.headings[flock],
            anyone,
            self.config.world.crash_radius,
            self.config.group_radius,
        )
        return {name: values[name] for name in METRICS}


def leaderless_setup(
    config: LeaderlessConfig, policy: Policy, size: int, streams: Streams
) -> Setup:
    """``size - 1`` birds in a disc round the origin, heading roughly for the goal, all
    flown by ``policy``; the goal in the leader's place."""
    check_size(size)
    n = size - 1
    rng = streams.init
    radius = max(config.spacing, config.spacing * np.sqrt(n) / 1.8)
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    theta = rng.uniform(0.0, 360.0, n)
    birds = r[:, None] * heading_vectors(theta)
    spread = config.heading_spread / 2.0
    headings = (config.goal_heading + rng.uniform(-spread, spread, n)) % 360.0
    goal = config.goal_distance * heading_vectors(np.array([config.goal_heading]))[0]
    role = policy_role(policy.name, Role.LEARNER)
    state = make_state(
        np.vstack([goal, birds]),
        np.concatenate([[config.goal_heading], headings]),
        np.concatenate([[0.0], np.full(n, config.speed)]),
        [Role.LEADER, *([role] * n)],
    )
    path = Beacon(goal, config.goal_heading, config.world)
    team = Team(np.arange(1, size), policy)
    return Setup(state, path, BEACON, [team], LeaderlessTask(config), config.world, streams)


def _setup(config: LeaderlessConfig, policy: Policy, streams: Streams, options: Any) -> Setup:
    return leaderless_setup(config, policy, options["size"], streams)


def _summarize(config: LeaderlessConfig, episode: Episode, options: Any) -> dict[str, float]:
    return {name: float(episode.metrics[name].mean()) for name in METRICS}


def _rules(config: LeaderlessConfig) -> Policy:
    return FlockRulesPolicy(config.rules)


def _title(options: Any) -> str:
    return f"leader-less flock of {options['size'] - 1}"


SPEC = TaskSpec(
    name="leaderless",
    summary="a flock with no leader, migrating towards a distant goal",
    config=LeaderlessConfig,
    rules={"rules": _rules},
    setup=_setup,
    train=None,
    summarize=_summarize,
    metrics=METRICS,
    formats=dict.fromkeys(METRICS, ".3f"),
    default_metric="separation",
    eval_steps=1000,
    title=_title,
    options=(
        Option(
            "size",
            int,
            "birds, the goal's place included (17: a flock of 16)",
            17,
            check=check_size,
        ),
    ),
    deep=False,
    weights_task="flock",
    adapt=trained_too_close,
)
"""The leader-less flock, as the CLI, the sweeps, the viewer and the API see it."""
