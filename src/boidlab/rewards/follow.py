"""The follow-the-leader reward (docs/paper.md): Section 4.2.3's flocking reward with the
leader as the only other bird."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_choice


@dataclass(frozen=True)
class FollowReward:
    """Reward terms, summed: a crash term plus a closer-or-not term."""

    crash: float = doc("Added when the bird ends the step inside the crash radius.", -20.0)
    closer: float = doc("Added when the step took the bird closer to the leader.", 5.0)
    farther: float = doc("Added when it did not (same distance or farther).", -1.0)
    combine: str = doc(
        "'exclusive': the crash term replaces the closer-or-not term inside the crash "
        "radius (boidlab's reading of the text, 'A, B, otherwise C'; the authors' code "
        "too); 'sum': they add up, as the text of Section 4.2.3 sums the flocking terms.",
        "exclusive",
    )

    def __post_init__(self) -> None:
        check_fields(self, "reward")
        require_choice("reward", "combine", self.combine, ("exclusive", "sum"))

    def __call__(
        self,
        distance_before: NDArray[np.float64],
        distance_after: NDArray[np.float64],
        crash_radius: float,
    ) -> NDArray[np.float64]:
        """Rewards (M,) from distances to the leader before and after the step (M,)."""
        crashed = distance_after < crash_radius
        follow = np.where(distance_after < distance_before, self.closer, self.farther)
        if self.combine == "sum":
            return np.where(crashed, self.crash, 0.0) + follow
        return np.where(crashed, self.crash, follow)
