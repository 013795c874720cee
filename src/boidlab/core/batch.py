"""Many independent worlds at once: B flocks of N birds as arrays (B, N, ...).

A batch is stepped by one call (:func:`integrate_batch`; the Reynolds flock's
controls for all worlds come from ``FlockRulesPolicy.act_batch``). World ``w``
of a batch moves exactly as the same flock alone would: the arithmetic is
elementwise and the same as :func:`boidlab.core.world.integrate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.geometry import heading_vectors
from boidlab.core.maze import Maze, collide
from boidlab.core.world import Candidates, FlockState, Role, integrate, make_state, moves_of


@dataclass(frozen=True)
class FlockBatch:
    """B flocks of N birds: positions (B, N, 2), headings (B, N), speeds (B, N);
    bird ``leader`` of every world is its leader."""

    positions: NDArray[np.float64]
    headings: NDArray[np.float64]
    speeds: NDArray[np.float64]
    leader: int = 0

    def __post_init__(self) -> None:
        b, n = self.headings.shape
        if self.positions.shape != (b, n, 2) or self.speeds.shape != (b, n):
            raise ValueError(
                f"a batch needs positions (B, N, 2), headings and speeds (B, N); got "
                f"{self.positions.shape}, {self.headings.shape}, {self.speeds.shape}"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """(B, N)."""
        return self.headings.shape  # type: ignore[return-value]

    @property
    def velocities(self) -> NDArray[np.float64]:
        """(B, N, 2) displacement of each bird in one step."""
        return self.speeds[..., None] * heading_vectors(self.headings)

    def world(self, w: int, roles: ArrayLike | None = None) -> FlockState:
        """World ``w`` as a :class:`FlockState` (the leader, the others RULES unless given)."""
        n = self.shape[1]
        if roles is None:
            roles = [Role.RULES] * n
            roles[self.leader] = Role.LEADER
        return make_state(self.positions[w], self.headings[w], self.speeds[w], roles)

    def states(
        self, roles: NDArray[np.int8], touched: NDArray[np.bool_] | None = None
    ) -> list[FlockState]:
        """Every world as a :class:`FlockState` (its rows of the batch's arrays, not
        copies; ``roles`` (N,) the birds' roles, ``touched`` (B, N) who a wall stopped)."""
        return [
            FlockState(
                self.positions[w],
                self.headings[w],
                self.speeds[w],
                roles,
                None if touched is None else touched[w],
            )
            for w in range(self.shape[0])
        ]

    def flat(self) -> FlockState:
        """Every bird of every world as one flock of B N birds (roles unset), for the
        steps that treat each bird alone (moving, the walls, candidate moves)."""
        b, n = self.shape
        return FlockState(
            self.positions.reshape(b * n, 2),
            self.headings.reshape(b * n),
            self.speeds.reshape(b * n),
            np.zeros(b * n, dtype=np.int8),
        )

    def candidates(self, birds: NDArray[np.intp], max_speed: float) -> Candidates:
        """The outcome of every action for ``birds`` (M,) of every world: positions
        (B, M, 91, 2), headings and speeds (B, M, 91), as ``candidate_moves`` gives them
        world by world."""
        b = self.headings[:, birds]
        return moves_of(self.positions[:, birds], b, self.speeds[:, birds], max_speed)

    @classmethod
    def stack(cls, states: list[FlockState], leader: int = 0) -> FlockBatch:
        """A batch of flocks of the same size."""
        return cls(
            np.stack([s.positions for s in states]),
            np.stack([s.headings for s in states]),
            np.stack([s.speeds for s in states]),
            leader,
        )


def integrate_batch(
    batch: FlockBatch, turns: ArrayLike, speed_changes: ArrayLike, max_speed: float
) -> FlockBatch:
    """Every world's step at once; turns and speed changes (B, N)."""
    b, n = batch.shape
    moved = integrate(
        batch.flat(),
        np.asarray(turns, dtype=np.float64).reshape(b * n),
        np.asarray(speed_changes, dtype=np.float64).reshape(b * n),
        max_speed,
    )
    return FlockBatch(
        moved.positions.reshape(b, n, 2),
        moved.headings.reshape(b, n),
        moved.speeds.reshape(b, n),
        batch.leader,
    )


def collide_batch(
    before: FlockBatch, after: FlockBatch, maze: Maze, exempt: tuple[int, ...] = ()
) -> tuple[FlockBatch, NDArray[np.bool_]]:
    """:func:`boidlab.core.maze.collide` in every world (the same walls; ``exempt``: the
    birds of each world the walls do not stop); returns the batch and who touched a
    wall (B, N). Each move is checked alone, so each world comes out as it would alone."""
    b, n = before.shape
    exempt_all = tuple(int(w * n + e) for w in range(b) for e in exempt)
    moved = collide(before.flat(), after.flat(), maze, exempt=exempt_all)
    assert moved.touched is not None
    return (
        FlockBatch(
            moved.positions.reshape(b, n, 2),
            moved.headings.reshape(b, n),
            moved.speeds.reshape(b, n),
            before.leader,
        ),
        moved.touched.reshape(b, n),
    )
