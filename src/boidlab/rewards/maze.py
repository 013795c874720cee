"""The maze reward of Section 4.2.3 (docs/paper.md): walls, crowding and following."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc


@dataclass(frozen=True)
class MazeReward:
    """Reward of a follower in a maze; dist is the distance to the leader after the step.

    The wall term is added to one of three leader terms: inside the crash
    radius ``too_close / dist``; else after a step away ``away * dist``; else
    (closer or the same distance) ``closer * dist``.
    """

    wall: float = doc("Added when the bird's move was stopped by a wall.", -1000.0)
    too_close: float = doc("Times 1 / dist, inside the crash radius of the leader.", -2.0)
    away: float = doc("Times dist, after a step away from the leader.", -0.5)
    closer: float = doc("Times dist, after a step closer or at the same distance.", 0.125)

    def __post_init__(self) -> None:
        check_fields(self, "reward")

    def __call__(
        self,
        touched: NDArray[np.bool_],
        distance_before: NDArray[np.float64],
        distance_after: NDArray[np.float64],
        crash_radius: float,
    ) -> NDArray[np.float64]:
        """Rewards (M,) from wall touches and distances to the leader before/after (M,)."""
        d = np.maximum(distance_after, 1e-9)
        follow = np.where(
            d < crash_radius,
            self.too_close / d,
            np.where(distance_after > distance_before, self.away * d, self.closer * d),
        )
        return np.where(touched, self.wall, 0.0) + follow
