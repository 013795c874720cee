"""The flock as arrays, and the synchronous step that moves it.

Every bird decides from the same snapshot of the world, then all birds move at
once (:func:`integrate`); nothing is updated bird by bird.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS
from boidlab.core.config import check_fields, doc, require_choice, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors, wrap_degrees

PREDICTIONS = ("current", "extrapolate")


@dataclass(frozen=True)
class WorldConfig:
    """The world and the birds' physical limits."""

    width: float = doc("Width of the area the leader flies in, world units.", 1000.0)
    height: float = doc("Height of the area the leader flies in, world units.", 600.0)
    max_speed: float = doc("Upper bound of a bird's speed, world units per step.", 3.0)
    crash_radius: float = doc(
        "Distance below which two birds crash: the metrics, the follow task, the maze.", 30.0
    )
    too_close_factor: float = doc(
        "A flocking learner's 'too-close' radius (its Crash-bird features and its crash "
        "penalty, unless penalty_factor sets the penalty's) is crash_radius times this. "
        "The paper's is 1; the default keeps a margin for the error of predicting the "
        "others one step ahead, as the Reynolds flock's separation distance does (see "
        "docs/flocking.md).",
        1.25,
    )
    penalty_factor: float = doc(
        "A flocking learner's crash penalty counts the birds within crash_radius times "
        "this after its step, its Crash-bird features still those within the too-close "
        "radius; 0 (the default): the too-close factor, one radius for both, as every "
        "learner of boidlab trains (see docs/flock-v3.md).",
        0.0,
    )
    neighbour_radius: float = doc(
        "How far a bird sees the other birds' headings, world units (flock-v2 features and "
        "the Reynolds flock's alignment and cohesion): twice the crash radius.",
        60.0,
    )
    predict_others: str = doc(
        "How a bird places the others when it scores a move: 'current' takes their "
        "positions as they are, 'extrapolate' moves them one step along their velocity "
        "(they move in the same synchronous step).",
        "extrapolate",
    )

    def __post_init__(self) -> None:
        check_fields(self, "world")
        require_positive(
            "world",
            width=self.width,
            height=self.height,
            max_speed=self.max_speed,
            crash_radius=self.crash_radius,
            neighbour_radius=self.neighbour_radius,
        )
        if not self.too_close_factor >= 1.0:
            raise ConfigError(
                f"world.too_close_factor must be at least 1, got {self.too_close_factor!r}"
            )
        if self.penalty_factor != 0.0 and not self.penalty_factor >= 1.0:
            raise ConfigError(
                f"world.penalty_factor must be 0 (the too-close factor) or at least 1, "
                f"got {self.penalty_factor!r}"
            )
        require_choice("world", "predict_others", self.predict_others, PREDICTIONS)

    @property
    def too_close_radius(self) -> float:
        """Radius of a flocking learner's Crash-bird features (and of its crash penalty,
        unless ``penalty_factor`` sets that: :attr:`penalty_radius`)."""
        return self.crash_radius * self.too_close_factor

    @property
    def penalty_radius(self) -> float:
        """Radius of a flocking learner's crash penalty: the too-close radius unless
        ``penalty_factor`` sets its own."""
        return self.crash_radius * (self.penalty_factor or self.too_close_factor)


class Role(IntEnum):
    """What controls a bird."""

    LEADER = 0
    LEARNER = 1
    FOLLOWER = 2
    RULES = 3
    RANDOM = 4


LEARNED_ROLES: tuple[Role, ...] = (Role.LEARNER, Role.FOLLOWER)
"""Roles of birds flown by a learned policy (the linear learner, a trained follower, a
DQN): the birds a metric definition's learner heading offset applies to."""

_POLICY_ROLES = {"q": Role.LEARNER, "rules": Role.RULES, "rules-walls": Role.RULES}
_POLICY_ROLES["random"] = Role.RANDOM


def policy_role(name: str, default: Role) -> Role:
    """The role of a bird flown by the policy called ``name``: q a learner, the
    rule-based ones rules, random random; any other (a DQN) ``default``."""
    return _POLICY_ROLES.get(name, default)


@dataclass(frozen=True)
class FlockState:
    """The whole flock at one instant (structure of arrays).

    positions: (N, 2) float, world units (x east, y south).
    headings: (N,) float, degrees in [0, 360), north 0, east 90.
    speeds: (N,) float, world units per step, in [0, max_speed].
    roles: (N,) int8, values of :class:`Role`.
    touched: (N,) bool, True for birds whose last move was stopped by a wall,
    or None in a world without walls.
    """

    positions: NDArray[np.float64]
    headings: NDArray[np.float64]
    speeds: NDArray[np.float64]
    roles: NDArray[np.int8]
    touched: NDArray[np.bool_] | None = None

    @property
    def n(self) -> int:
        """Number of birds."""
        return int(self.headings.shape[0])

    @property
    def velocities(self) -> NDArray[np.float64]:
        """(N, 2) displacement of each bird in one step at its current heading and speed."""
        return self.speeds[:, None] * heading_vectors(self.headings)

    @property
    def is_leader(self) -> NDArray[np.bool_]:
        """(N,) bool, True for leader birds."""
        return self.roles == Role.LEADER


def make_state(
    positions: ArrayLike, headings: ArrayLike, speeds: ArrayLike, roles: ArrayLike
) -> FlockState:
    """A FlockState from array-likes, with shapes checked and headings wrapped."""
    pos = np.array(positions, dtype=np.float64).reshape(-1, 2)
    n = pos.shape[0]
    head = wrap_degrees(np.array(headings, dtype=np.float64).reshape(n))
    spd = np.array(speeds, dtype=np.float64).reshape(n)
    rol = np.array(roles, dtype=np.int8).reshape(n)
    return FlockState(pos, head, spd, rol)


def moved(
    positions: ArrayLike,
    headings: ArrayLike,
    speeds: ArrayLike,
    turns: ArrayLike,
    speed_changes: ArrayLike,
    max_speed: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Where birds end up after a turn and a speed change: the move of every bird,
    broadcast over any leading axes.

    positions (..., 2) world units; headings, speeds, turns (degrees) and
    speed_changes (...). The new speed is clamped to [0, max_speed]; each bird moves
    by its new speed along its new heading. Returns the new positions (..., 2),
    headings in [0, 360) and speeds (...).
    """
    new_headings = wrap_degrees(np.asarray(headings) + np.asarray(turns, dtype=np.float64))
    new_speeds = np.clip(
        np.asarray(speeds) + np.asarray(speed_changes, dtype=np.float64), 0.0, max_speed
    )
    new_positions = np.asarray(positions) + new_speeds[..., None] * heading_vectors(new_headings)
    return new_positions, new_headings, new_speeds


def integrate(
    state: FlockState, turns: ArrayLike, speed_changes: ArrayLike, max_speed: float
) -> FlockState:
    """Apply every bird's turn and speed change, then move all birds at once.

    turns: (N,) degrees; speed_changes: (N,) units per step (:func:`moved`).
    Returns a new state; ``state`` is unchanged.
    """
    positions, headings, speeds = moved(
        state.positions, state.headings, state.speeds, turns, speed_changes, max_speed
    )
    return FlockState(positions, headings, speeds, state.roles)


@dataclass(frozen=True)
class Candidates:
    """Where each deciding bird would be after each of the 91 actions.

    positions: (..., M, 91, 2); headings: (..., M, 91) degrees; speeds: (..., M, 91),
    the leading axes those of the birds asked about (none for one world).
    """

    positions: NDArray[np.float64]
    headings: NDArray[np.float64]
    speeds: NDArray[np.float64]


def candidate_moves(state: FlockState, birds: NDArray[np.intp], max_speed: float) -> Candidates:
    """The outcome of every action for every bird in ``birds`` (M,), in one array op."""
    return moves_of(state.positions[birds], state.headings[birds], state.speeds[birds], max_speed)


def moves_of(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    max_speed: float,
) -> Candidates:
    """The outcome of every action for birds at ``positions`` (..., 2) with ``headings``
    and ``speeds`` (...), any leading axes (a batch's (B, M), a view's), in one array op:
    :func:`candidate_moves` of arrays rather than of a state."""
    moves = moved(
        positions[..., None, :],
        headings[..., None],
        speeds[..., None],
        ACTION_TURNS,
        ACTION_SPEED_CHANGES,
        max_speed,
    )
    return Candidates(*moves)


def predicted_positions(state: FlockState, how: str) -> NDArray[np.float64]:
    """(N, 2) where a deciding bird assumes the others will be after this step."""
    if how == "current":
        return state.positions
    return state.positions + state.velocities
