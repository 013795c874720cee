"""The follow-the-leader rewards: the paper's (Section 4.2.3's flocking reward with the
leader as the only other bird, docs/paper.md) and ``band``, one that pays what the
follow metrics measure (docs/envs.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_choice
from boidlab.core.errors import ConfigError

FOLLOW_REWARDS = ("paper", "band")


class Band(Protocol):
    """The follow metrics' distances, as a ``band`` reward reads them
    (:class:`boidlab.metrics.follow.FollowMetricsConfig`)."""

    crash_distance: float
    ideal_min: float
    ideal_max: float

    def in_band(self, distance: NDArray[np.float64]) -> NDArray[np.bool_]: ...


def band_gap(distance: NDArray[np.float64], low: float, high: float) -> NDArray[np.float64]:
    """How far each distance lies outside [low, high] (0 inside)."""
    d = np.asarray(distance, dtype=np.float64)
    return np.maximum(low - d, 0.0) + np.maximum(d - high, 0.0)


@dataclass(frozen=True)
class FollowReward:
    """Reward of a follower, from its distances to the leader before and after a step.

    ``kind='paper'``: a crash term (inside the world's crash radius) and a closer-or-not
    term. A learner can game it: a small step in and a large step out earn +5 - 1 for no
    progress, and the crash radius (30) is not the metric's (28).

    ``kind='band'``: pays what the follow metrics count. ``band`` for a step that ends in
    the metrics' ideal band, ``band_crash`` for one that ends closer than their crash
    distance, and potential-based shaping ``shaping * (gap(before) - discount *
    gap(after))`` on the distance ``gap`` to the band: over any loop back to the same
    distance the shaping sums to zero (with ``discount`` 1), so oscillating earns nothing
    and the best a learner can do is to be in the band (Ng, Harada and Russell 1999).
    """

    crash: float = doc("Added when the bird ends the step inside the crash radius.", -20.0)
    closer: float = doc("Added when the step took the bird closer to the leader.", 5.0)
    farther: float = doc("Added when it did not (same distance or farther).", -1.0)
    combine: str = doc(
        "'exclusive': the crash term replaces the closer-or-not term inside the crash "
        "radius (boidlab's reading of the text, 'A, B, otherwise C'; the authors' code "
        "too); 'sum': they add up, as the text of Section 4.2.3 sums the flocking terms.",
        "exclusive",
    )
    kind: str = doc(
        "'paper': the terms above (Section 4.2.3); 'band': pay the ideal band of the follow "
        "metrics, charge their crash distance, shape on the distance to the band.",
        "paper",
    )
    band: float = doc("'band' reward: paid for a step ending in the metrics' ideal band.", 1.0)
    band_crash: float = doc(
        "'band' reward: added for a step ending closer than the metrics' crash distance.", -2.0
    )
    shaping: float = doc(
        "'band' reward: reward per unit of distance gained toward the band (potential-based).",
        0.05,
    )
    discount: float = doc(
        "'band' reward: the discount of the shaping potential; 1 makes any loop worth "
        "exactly 0, your learner's gamma makes the shaping leave its optimal policy as is.",
        1.0,
    )

    def __post_init__(self) -> None:
        check_fields(self, "reward")
        require_choice("reward", "combine", self.combine, ("exclusive", "sum"))
        require_choice("reward", "kind", self.kind, FOLLOW_REWARDS)
        if not 0.0 < self.discount <= 1.0:
            raise ConfigError(f"reward.discount must be in (0, 1], got {self.discount!r}")

    def __call__(
        self,
        distance_before: NDArray[np.float64],
        distance_after: NDArray[np.float64],
        crash_radius: float,
        band: Band | None = None,
    ) -> NDArray[np.float64]:
        """Rewards (any shape) from distances to the leader before and after the step;
        ``band``: the follow metrics' distances (needed by ``kind='band'``)."""
        if self.kind == "band":
            if band is None:
                raise ConfigError("the 'band' follow reward needs the follow metrics' band")
            return self.band_reward(distance_before, distance_after, band)
        crashed = distance_after < crash_radius
        follow = np.where(distance_after < distance_before, self.closer, self.farther)
        if self.combine == "sum":
            return np.where(crashed, self.crash, 0.0) + follow
        return np.where(crashed, self.crash, follow)

    def band_reward(
        self,
        distance_before: NDArray[np.float64],
        distance_after: NDArray[np.float64],
        band: Band,
    ) -> NDArray[np.float64]:
        """The ``band`` reward (any shape): in band, crash and shaping terms, summed."""
        after = np.asarray(distance_after, dtype=np.float64)
        low, high = band.ideal_min, band.ideal_max
        shaped = self.shaping * (
            band_gap(distance_before, low, high) - self.discount * band_gap(after, low, high)
        )
        paid = np.where(band.in_band(after), self.band, 0.0)
        charged = np.where(after < band.crash_distance, self.band_crash, 0.0)
        return paid + charged + shaped
