"""Reynolds flock: the rule-based baseline of Section 5.2.2.

Each bird's desired velocity adds Reynolds' three urges over the birds within
the neighbourhood radius (``WorldConfig.neighbour_radius``): *separation*
from those closer than a separation distance a little beyond the crash
radius, *alignment* with their mean velocity, *cohesion* towards their
centroid. To these it adds the rule-based follower's urge towards the leader
(its velocity, plus a capped seek term in proportion to the gap beyond the
following distance). Turns and speed changes are limited as the learner's
actions are (with ``paper_actions``, each is rounded to the nearest of them).

What a bird senses is no more than a learner senses: the other birds' places
and motion (a learner extrapolates them by their velocity) and the leader's;
the rules use them only within the neighbourhood radius, the learner's
centroid feature uses every bird.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.actions import MAX_SPEED_CHANGE, MAX_TURN, decode, nearest_actions
from boidlab.core.batch import FlockBatch, integrate_batch
from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors, vector_headings
from boidlab.core.maze import Maze
from boidlab.core.neighbours import pairs_within, topological_pairs
from boidlab.core.world import FlockState, WorldConfig, integrate
from boidlab.features.base import MIN_DISTANCE, Snapshot
from boidlab.policies.base import BatchTeam, Controls, Policy, WorldByWorld
from boidlab.policies.rules import limited_controls


@dataclass(frozen=True)
class FlockRulesConfig:
    """Parameters of the Reynolds flock."""

    follow_distance: float = doc(
        "Gap to the leader below which a bird stops closing in, world units: the "
        "follower's 34 plus room for the birds in between.",
        50.0,
    )
    seek_gain: float = doc("Velocity towards the leader per unit of gap beyond that.", 0.05)
    seek_max: float = doc(
        "Cap on that velocity, world units per step, so that the birds at the back of a "
        "large flock do not crush the ones in front.",
        1.0,
    )
    leader_weight: float = doc("Weight of the leader's velocity in the desired one.", 0.6)
    alignment_weight: float = doc("Weight of the neighbours' mean velocity.", 0.4)
    cohesion_gain: float = doc("Velocity towards the neighbours' centroid per unit away.", 0.01)
    separation_distance: float = doc(
        "Separation acts on neighbours closer than this, world units: a margin beyond "
        "the crash radius of 30, so that the flock settles with its gaps outside it.",
        45.0,
    )
    separation_weight: float = doc(
        "Separation: speed away from a neighbour closer than the separation distance D, "
        "times (D / d - 1), which is 0 at D and grows without bound as d shrinks.",
        3.0,
    )
    topological: int = doc(
        "0: a bird flocks with every bird within the neighbourhood radius (metric, "
        "Reynolds); k > 0: with its k nearest birds, whatever their distance "
        "(topological, as Ballerini et al. 2008 found starlings do, about 7).",
        0,
    )
    paper_actions: bool = doc(
        "False: any turn within 45 degrees and any speed change within 0.3 a step; "
        "True: each rounded to the nearest of the learner's 13 turns and 7 speed "
        "changes, so that the rules fly the paper's 91 actions as the learner does.",
        False,
    )

    def __post_init__(self) -> None:
        check_fields(self, "flock_rules")
        if self.topological < 0:
            raise ConfigError(
                f"flock_rules.topological must be 0 (metric) or more, got {self.topological}"
            )
        require_positive(
            "flock_rules",
            follow_distance=self.follow_distance,
            seek_gain=self.seek_gain,
            seek_max=self.seek_max,
            leader_weight=self.leader_weight,
            alignment_weight=self.alignment_weight,
            cohesion_gain=self.cohesion_gain,
            separation_distance=self.separation_distance,
            separation_weight=self.separation_weight,
        )


def _fast_enabled() -> bool:
    """Whether the compiled step runs (:func:`boidlab.core.backend.fast_path`)."""
    from boidlab.core import backend

    return backend.fast_path()


def desired_velocity(
    cfg: FlockRulesConfig,
    own: NDArray[np.float64],
    count: NDArray[np.float64],
    velocity_sum: NDArray[np.float64],
    position_sum: NDArray[np.float64],
    separation: NDArray[np.float64],
    to_leader: NDArray[np.float64],
    leader_velocity: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The rule itself: each bird's desired velocity (M, 2) from what it knows of its
    flock, however it came to know it (every neighbour exactly, or a sensed view).

    own: (M, 2) where the bird is taken to be; count: (M,) its flockmates within the
    neighbour radius (the leader not among them); velocity_sum, position_sum: (M, 2)
    their summed velocities and positions; separation: (M, 2) the summed push from
    neighbours inside the separation distance; to_leader: (M, 2) the leader's offset;
    leader_velocity: the leader's velocity (M, 2) or (1, 2).
    """
    has = count[:, None] > 0
    safe = np.maximum(count, 1.0)[:, None]
    mean_vel = np.where(has, velocity_sum / safe, 0.0)
    centroid = position_sum / safe
    cohesion = np.where(has, cfg.cohesion_gain * (centroid - own), 0.0)
    gap = np.maximum(np.linalg.norm(to_leader, axis=1), MIN_DISTANCE)
    pull = np.minimum(cfg.seek_gain * np.maximum(gap - cfg.follow_distance, 0.0), cfg.seek_max)
    seek = (pull / gap)[:, None]
    # Without neighbours a bird gives the leader the weight alignment would have had.
    lead_w = np.where(has[:, 0], cfg.leader_weight, cfg.leader_weight + cfg.alignment_weight)
    return (
        lead_w[:, None] * leader_velocity
        + seek * to_leader
        + cfg.alignment_weight * mean_vel
        + cohesion
        + separation
    )


def neighbour_pairs(
    positions: NDArray[np.float64], radius: float, topological: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Whom each bird flocks with, as directed pairs (src, dst, distance): every bird
    within ``radius`` (``topological`` 0), else its ``topological`` nearest."""
    if topological:
        return topological_pairs(positions, topological)
    i, j, d = pairs_within(positions, radius)
    return np.concatenate([i, j]), np.concatenate([j, i]), np.concatenate([d, d])


def rules_controls(
    state: FlockState, birds: NDArray[np.intp], desired: NDArray[np.float64], world: WorldConfig
) -> Controls:
    """Turn towards the desired velocity (M, 2) and change speed towards its length,
    within the learner's limits."""
    speed = np.minimum(np.linalg.norm(desired, axis=1), world.max_speed)
    return limited_controls(
        state.headings[birds], state.speeds[birds], vector_headings(desired), speed
    )


class FlockRulesPolicy(Policy):
    """Separation, alignment, cohesion and leader following, for every bird at once."""

    name = "rules"

    def __init__(self, config: FlockRulesConfig | None = None) -> None:
        self.config = config or FlockRulesConfig()

    def on_actions(self, controls: Controls) -> Controls:
        """``controls`` as the configuration flies them: unchanged, or with
        ``paper_actions`` the nearest of the 91 actions (their indices too)."""
        if not self.config.paper_actions:
            return controls
        actions = nearest_actions(controls.turns, controls.speed_changes)
        return Controls(*decode(actions), actions)

    def kernel_params(self) -> NDArray[np.float64]:
        """The configuration as the compiled kernels take it."""
        cfg = self.config
        return np.array(
            [
                cfg.follow_distance,
                cfg.seek_gain,
                cfg.seek_max,
                cfg.leader_weight,
                cfg.alignment_weight,
                cfg.cohesion_gain,
                cfg.separation_distance,
                cfg.separation_weight,
            ]
        )

    def act_batch(
        self, batch: FlockBatch, world: WorldConfig
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Turns and speed changes (B, N) of every bird but the leader in every world
        of ``batch``, in one call (0 for the leaders). Without numba, world by world."""
        b, n = batch.shape
        birds = np.array([i for i in range(n) if i != batch.leader], dtype=np.intp)
        if _fast_enabled():
            from boidlab.policies.fast import batch_rules_controls

            velocities = batch.velocities
            predicted = batch.positions
            if world.predict_others != "current":
                predicted = predicted + velocities  # as predicted_positions places them
            turns, dspeeds = batch_rules_controls(
                predicted,
                velocities,
                batch.headings,
                batch.speeds,
                batch.leader,
                world.neighbour_radius,
                world.max_speed,
                self.kernel_params(),
                self.config.topological,
                MAX_TURN,
                MAX_SPEED_CHANGE,
            )
            limited = self.on_actions(Controls(turns, dspeeds))  # the leaders' 0 stays 0
            return limited.turns, limited.speed_changes
        turns, dspeeds = np.zeros((b, n)), np.zeros((b, n))
        rng = np.random.default_rng(0)  # unused: the rules draw nothing
        for w in range(b):
            c = self.act(Snapshot.of(batch.world(w), world), birds, rng)
            turns[w, birds], dspeeds[w, birds] = c.turns, c.speed_changes
        return turns, dspeeds

    def step(
        self,
        state: FlockState,
        world: WorldConfig,
        leader_turn: float = 0.0,
        leader_speed_change: float = 0.0,
    ) -> FlockState:
        """The next state of a flock where every bird but the leader follows these rules
        and the leader turns and changes speed as given: one compiled call (decide and
        move) on the fast path, :meth:`act` then ``integrate`` on the reference and
        with ``paper_actions``."""
        leader = Snapshot.leader_of(state)
        if _fast_enabled() and not self.config.paper_actions:
            from boidlab.policies.fast import rules_step

            return rules_step(
                state,
                world,
                leader,
                self.kernel_params(),
                self.config.topological,
                MAX_TURN,
                MAX_SPEED_CHANGE,
                leader_turn,
                leader_speed_change,
            )
        birds = np.flatnonzero(np.arange(state.n) != leader)
        controls = self.act(Snapshot.of(state, world), birds, np.random.default_rng(0))
        turns, dspeeds = np.zeros(state.n), np.zeros(state.n)
        turns[birds], dspeeds[birds] = controls.turns, controls.speed_changes
        turns[leader], dspeeds[leader] = leader_turn, leader_speed_change
        return integrate(state, turns, dspeeds, world.max_speed)

    def step_batch(
        self,
        batch: FlockBatch,
        world: WorldConfig,
        leader_turns: ArrayLike | None = None,
        leader_speed_changes: ArrayLike | None = None,
    ) -> FlockBatch:
        """The next state of every world of ``batch``, each leader turning and changing
        speed as given (B,) (default: straight on at its speed): one compiled call on the
        fast path, :meth:`act_batch` then ``integrate_batch`` else (and with
        ``paper_actions``)."""
        b = batch.shape[0]
        lt = np.zeros(b) if leader_turns is None else np.asarray(leader_turns, np.float64)
        ls = np.zeros(b) if leader_speed_changes is None else np.asarray(leader_speed_changes)
        if _fast_enabled() and not self.config.paper_actions:
            from boidlab.policies.fast import batch_rules_step

            return batch_rules_step(
                batch,
                world,
                self.kernel_params(),
                self.config.topological,
                MAX_TURN,
                MAX_SPEED_CHANGE,
                lt,
                ls,
            )
        turns, dspeeds = self.act_batch(batch, world)
        turns[:, batch.leader], dspeeds[:, batch.leader] = lt, ls
        return integrate_batch(batch, turns, dspeeds, world.max_speed)

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """One flock rule in every world as a :class:`FlockRulesTeam`; else world by
        world."""
        first = policies[0]
        if all(type(p) is FlockRulesPolicy and p.config == first.config for p in policies):  # type: ignore[attr-defined]
            return FlockRulesTeam(birds, list(policies), roles, maze)
        return super().batched(policies, birds, roles, maze)

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        cfg = self.config
        state, world = snapshot.state, snapshot.world
        if _fast_enabled():
            from boidlab.policies.fast import flock_rules_controls

            turns, dspeeds = flock_rules_controls(
                snapshot,
                birds,
                self.kernel_params(),
                cfg.topological,
                MAX_TURN,
                MAX_SPEED_CHANGE,
            )
            return self.on_actions(Controls(turns, dspeeds))
        n = state.n
        pos = snapshot.predicted
        vel = state.velocities
        src, dst, d = neighbour_pairs(pos, world.neighbour_radius, cfg.topological)
        dist = np.maximum(d, MIN_DISTANCE)
        not_leader = dst != snapshot.leader  # the leader is followed, not flocked with
        count = np.bincount(src[not_leader], minlength=n).astype(np.float64)

        def neighbour_sum(values: NDArray[np.float64], mask: NDArray[np.bool_]) -> np.ndarray:
            return np.stack(
                [np.bincount(src[mask], weights=values[mask, k], minlength=n) for k in range(2)],
                axis=1,
            )

        crowd = dist < cfg.separation_distance
        away = (pos[src] - pos[dst]) / dist[:, None]
        push = (cfg.separation_weight * (cfg.separation_distance / dist - 1.0))[:, None]
        leader = snapshot.leader
        leader_vel = state.speeds[leader] * heading_vectors(state.headings[leader])
        desired = desired_velocity(
            cfg,
            pos,
            count,
            neighbour_sum(vel[dst], not_leader),
            neighbour_sum(pos[dst], not_leader),
            neighbour_sum(away * push, crowd),
            pos[leader] - pos,
            leader_vel[None, :],
        )[birds]
        return self.on_actions(rules_controls(state, birds, desired, world))


@dataclass
class FlockRulesTeam(WorldByWorld):
    """One Reynolds flock in every world of a batch: controls world by world (exactly
    as alone); and where it flies every bird but the leader, in no maze, the batch loop
    takes :meth:`step`, one compiled step for all worlds (:meth:`FlockRulesPolicy.step_batch`:
    the same flocks, not the same last digits; see :mod:`boidlab.sim.loop`)."""

    learning: bool = False

    def step(
        self,
        batch: FlockBatch,
        world: WorldConfig,
        leader_turns: NDArray[np.float64],
        leader_speed_changes: NDArray[np.float64],
    ) -> FlockBatch:
        """Every world's next state, each leader turning and changing speed as given."""
        policy = self.policies[0]
        assert isinstance(policy, FlockRulesPolicy)
        return policy.step_batch(batch, world, leader_turns, leader_speed_changes)
