"""The authors' birds: three leaders, the learning bird's move and their Reynolds bird.

Everything here runs B independent worlds at once (arrays with a leading axis B; one
world is a batch of one). Positions are world units (x east, y south) and headings
boidlab's (north 0, east 90: heading h moves along (sin h, -cos h)). The authors'
leaders keep an angle of their own that turns the other way (they move along
(-sin a, -cos a)), so their heading is -a; their heading jumps multiply that angle,
so it is kept as they kept it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from boidlab.authors.protocol import AuthorsProtocol
from boidlab.core.geometry import heading_vectors, vector_headings
from boidlab.core.world import moved


class JumpyLeaders:
    """The leaders of their follow and flock runs, one a world: a constant speed, a
    heading that jumps every ``jump_every`` steps (the angle times a factor in
    [jump_low, jump_high], drawn from each world's ``rngs``), and a 90-degree turn at
    each step that ends within ``edge_margin`` of an edge."""

    def __init__(
        self,
        protocol: AuthorsProtocol,
        start: tuple[float, float],
        rngs: Sequence[np.random.Generator],
    ) -> None:
        self.p = protocol
        self.rngs = list(rngs)
        b = len(self.rngs)
        self.position = np.tile(np.array(start, dtype=np.float64), (b, 1))
        self.angle = np.zeros(b)
        self.count = 0
        self.speed = protocol.leader_speed

    @property
    def heading(self) -> NDArray[np.float64]:
        """(B,) headings in boidlab's convention, degrees in [0, 360)."""
        return np.mod(-self.angle, 360.0)

    @property
    def reported_heading(self) -> NDArray[np.float64]:
        """(B,) the heading as their follow metric reads it: after an edge turn their
        angle is not yet wrapped (360 or more), and their fold of equation (3) then
        gives 540 - angle; a heading whose fold is that. Else :attr:`heading`."""
        return np.where(self.angle >= 360.0, 540.0 - self.angle, self.heading)

    @property
    def velocity(self) -> NDArray[np.float64]:
        """(B, 2) each leader's heading times its speed (what rule birds read)."""
        return self.speed * heading_vectors(self.heading)

    def move(self) -> None:
        """One step of every world."""
        p = self.p
        if self.count == p.jump_every - 1:
            factor = np.array([rng.uniform(p.jump_low, p.jump_high) for rng in self.rngs])
            self.count = 0
            self.angle = np.where(self.angle == 0, 20.0, self.angle)
        else:
            factor = np.ones(self.angle.shape)
            self.count += 1
        self.angle = np.mod(self.angle * factor, 360.0)
        self.position = self.position + self.speed * heading_vectors(self.heading)
        x, y = self.position[:, 0], self.position[:, 1]
        m = p.edge_margin
        self.angle = self.angle + 90.0 * ((x <= m) | (x >= p.width - m))
        self.angle = self.angle + 90.0 * ((y <= m) | (y >= p.height - m))


class CirclingLeaders:
    """The follow trainer's leaders: a constant speed and turn, round and round."""

    def __init__(self, protocol: AuthorsProtocol, start: tuple[float, float], b: int) -> None:
        self.position = np.tile(np.array(start, dtype=np.float64), (b, 1))
        self.angle = np.zeros(b)
        self.speed = protocol.circle_speed
        self.turn = protocol.circle_turn

    @property
    def heading(self) -> NDArray[np.float64]:
        """(B,) headings in boidlab's convention, degrees in [0, 360)."""
        return np.mod(-self.angle, 360.0)

    def move(self) -> None:
        """One step (draws nothing)."""
        self.angle = np.mod(self.angle + self.turn, 360.0)
        self.position = self.position + self.speed * heading_vectors(self.heading)


class PlannedLeaders:
    """The maze leaders: each jumps 3 pixels along the plan a step and stops at its end
    (the plan is the maze's, so every world's leader is at the same place)."""

    speed = 3

    def __init__(self, path: NDArray[np.float64], start: tuple[int, int], b: int) -> None:
        self.path = path
        self.position = np.tile(np.array(start, dtype=np.float64), (b, 1))
        self.index = 0

    def move(self) -> None:
        """One step along the plan (draws nothing)."""
        if self.index < len(self.path):
            self.position = np.tile(self.path[self.index], (self.position.shape[0], 1))
            self.index += self.speed


def learner_move(
    position: NDArray[np.float64],
    heading: NDArray[np.float64],
    speed: NDArray[np.float64],
    turn: NDArray[np.float64],
    speed_change: NDArray[np.float64],
    protocol: AuthorsProtocol,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Learning birds' moves (B birds, one a world): turn, change speed (kept in
    [0, max_speed]), fly. Positions (B, 2), the others (B,)."""
    return moved(position, heading, speed, turn, speed_change, protocol.max_speed)


def learner_velocity(
    heading: NDArray[np.float64], speed: NDArray[np.float64], protocol: AuthorsProtocol
) -> NDArray[np.float64]:
    """(B, 2) learning birds' velocities as a rule bird reads them (mirrored in x: a
    bug, ``mirrored_learner_velocity``)."""
    v = speed[..., None] * heading_vectors(heading)
    if protocol.mirrored_learner_velocity:
        v[..., 0] = -v[..., 0]
    return v


def rules_velocity(
    position: NDArray[np.float64],
    velocity: NDArray[np.float64],
    others: NDArray[np.float64],
    others_velocity: NDArray[np.float64],
    protocol: AuthorsProtocol,
    cap: float | None = None,
) -> NDArray[np.float64]:
    """Their Reynolds birds' new velocities (B, 2), one bird a world, from every other
    bird it is given (B, K, 2): cohesion, velocity matching and separation added to the
    old velocity, then each component bounded by ``cap`` (``max_speed``; the vector
    scaled down as a whole).

    Cohesion adds the mean offset to the others (a bird at its very position left out
    of the sum, not of the count) over ``rules_cohesion``; matching adds their mean
    velocity over ``rules_alignment``; separation subtracts, over ``rules_separation``,
    the sum over birds within ``crash_radius`` of (sqrt(R) - |dx|) sign(dx) per axis.
    """
    p = protocol
    v = np.array(velocity, dtype=np.float64)
    if others.shape[-2]:
        offsets = position[..., None, :] - others  # (B, K, 2)
        same = (offsets[..., 0] == 0) & (offsets[..., 1] == 0)
        k = others.shape[-2]
        v -= np.where(same[..., None], 0.0, offsets).sum(axis=-2) / k / p.rules_cohesion
        v += others_velocity.mean(axis=-2) / p.rules_alignment
        d = np.sqrt(offsets[..., 0] ** 2 + offsets[..., 1] ** 2)
        root = math.sqrt(p.crash_radius)
        push = np.where(offsets >= 0, root - offsets, -root - offsets)
        close = (d < p.crash_radius)[..., None]
        v -= np.where(close, push, 0.0).sum(axis=-2) / p.rules_separation
    return bounded(v, p.max_speed if cap is None else cap)


def bounded(v: NDArray[np.float64], cap: float) -> NDArray[np.float64]:
    """Velocities (..., 2) scaled down where a component exceeds ``cap`` (their bound)."""
    biggest = np.abs(v).max(axis=-1, keepdims=True)
    return np.where(biggest > cap, v * (cap / np.maximum(biggest, cap)), v)


def velocity_heading(velocity: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rule birds' headings (...), boidlab's convention (their velocities' direction)."""
    return vector_headings(velocity)
