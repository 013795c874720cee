"""Follow-the-leader metrics of Section 5.2.1, per step and over a run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import doc, require_positive
from boidlab.core.errors import ConfigError
from boidlab.metrics.angles import circular_heading_difference, paper_heading_difference

FOLLOW_METRICS: dict[str, str] = {
    "good_follows": "steps on which the follower got closer to the leader (more is better)",
    "ideal_distance": "steps ending at a distance in the ideal band (more is better)",
    "crashes": "steps ending closer than the crash distance (fewer is better)",
    "alignment": "mean heading difference, equation (8) with the fold of eq. (3), degrees",
    "alignment_circular": "mean smallest angle between the headings, degrees",
}
"""Metric names and what they count, in report order."""

HIGHER_IS_BETTER: dict[str, bool] = {
    "good_follows": True,
    "ideal_distance": True,
    "crashes": False,
    "alignment": False,
    "alignment_circular": False,
}
COUNT_METRICS = ("good_follows", "ideal_distance", "crashes")


@dataclass(frozen=True)
class FollowMetricsConfig:
    """Distances of the follow table (Section 5.2.1)."""

    crash_distance: float = doc("A step ending closer than this is a crash.", 28.0)
    ideal_min: float = doc("Lower end of the ideal following distance.", 28.0)
    ideal_max: float = doc("Upper end of the ideal following distance.", 40.0)

    def __post_init__(self) -> None:
        require_positive(
            "metrics",
            crash_distance=self.crash_distance,
            ideal_min=self.ideal_min,
            ideal_max=self.ideal_max,
        )
        if self.ideal_max < self.ideal_min:
            raise ConfigError(
                f"metrics.ideal_max ({self.ideal_max}) must not be below "
                f"metrics.ideal_min ({self.ideal_min})"
            )


def follow_step_metrics(
    distance_before: NDArray[np.float64],
    distance_after: NDArray[np.float64],
    follower_headings: NDArray[np.float64],
    leader_heading: float | NDArray[np.float64],
    config: FollowMetricsConfig = FollowMetricsConfig(),
) -> dict[str, NDArray[np.float64]]:
    """Per-follower values (M,) of every follow metric for one step.

    distance_before/after: (M,) distance to the leader before and after the
    step; headings after the step in degrees (paper convention). Counts are 0
    or 1; alignments are in degrees.
    """
    d = np.asarray(distance_after, dtype=np.float64)
    return {
        "good_follows": (d < np.asarray(distance_before)).astype(np.float64),
        "ideal_distance": ((d >= config.ideal_min) & (d <= config.ideal_max)).astype(np.float64),
        "crashes": (d < config.crash_distance).astype(np.float64),
        "alignment": paper_heading_difference(follower_headings, leader_heading),
        "alignment_circular": circular_heading_difference(follower_headings, leader_heading),
    }


def summarize_follow(per_step: dict[str, NDArray[np.float64]]) -> dict[str, float]:
    """Run totals from per-step arrays (T,): counts are summed, alignments averaged."""
    return {
        name: float(np.sum(per_step[name]) if name in COUNT_METRICS else np.mean(per_step[name]))
        for name in FOLLOW_METRICS
    }
