"""The flocking reward of Section 4.2.3: crash, centroid and leader terms, summed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_choice


@dataclass(frozen=True)
class FlockReward:
    """Reward terms of a flocking bird: a crash term, a centroid term and a leader term.

    The paper sums them. Summed, a bird inside another's radius still earns
    +5 for pressing toward the leader and -1 for backing away, which teaches
    the copies of a flock to crowd; ``combine='exclusive'`` (the default)
    lets a crash replace the other two terms, as the follow reward does.
    """

    crash_one: float = doc("Added when the bird ends the step within R of one other bird.", -20.0)
    crash_many: float = doc("Added instead when it is within R of two or more.", -40.0)
    centroid: float = doc("Added when the step took it closer to the flock's centroid.", 2.0)
    closer: float = doc("Added when the step took it closer to the leader.", 5.0)
    farther: float = doc("Added when it did not.", -1.0)
    wall: float = doc(
        "Added when the bird touches a wall or obstacle, or ends the step within the wall "
        "radius of one (only where there are walls: obstacle courses).",
        -20.0,
    )
    combine: str = doc(
        "'exclusive': a crash term replaces the centroid and leader terms; 'sum': all "
        "three add up, as Section 4.2.3 writes.",
        "exclusive",
    )

    def __post_init__(self) -> None:
        check_fields(self, "reward")
        require_choice("reward", "combine", self.combine, ("exclusive", "sum"))

    def __call__(
        self,
        crashes: NDArray[np.intp],
        centroid_before: NDArray[np.float64],
        centroid_after: NDArray[np.float64],
        leader_before: NDArray[np.float64],
        leader_after: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Rewards (M,) from each bird's number of crashes after the step (M,) and its
        distances to the centroid and to the leader before and after the step (M,)."""
        crash = np.where(crashes >= 2, self.crash_many, np.where(crashes == 1, self.crash_one, 0.0))
        centre = np.where(centroid_after < centroid_before, self.centroid, 0.0)
        lead = np.where(leader_after < leader_before, self.closer, self.farther)
        if self.combine == "sum":
            return crash + centre + lead
        return np.where(crashes > 0, crash, centre + lead)
