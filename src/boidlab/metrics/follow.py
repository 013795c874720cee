"""Follow-the-leader metrics of Section 5.2.1, per step and over a run."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.angles import circular_heading_difference, paper_heading_difference
from boidlab.core.config import check_fields, doc, require_choice, require_positive
from boidlab.core.errors import ConfigError
from boidlab.metrics import catalog

FOLLOW_METRICS: dict[str, str] = catalog.descriptions(catalog.FOLLOW)
"""Metric names and what they count, in report order (:data:`boidlab.metrics.catalog.FOLLOW`)."""

HIGHER_IS_BETTER: dict[str, bool] = catalog.directions(catalog.FOLLOW)
COUNT_METRICS = ("good_follows", "ideal_distance", "crashes")


GOOD_FOLLOWS = ("closer", "not_farther")


@dataclass(frozen=True)
class FollowMetricsConfig:
    """How the follow table (Section 5.2.1) is measured: its distances and definitions.

    boidlab's defaults read the paper's text; :data:`AUTHORS_FOLLOW_METRICS` is how the
    authors' code measured (docs/paper.md).
    """

    crash_distance: float = doc("A step ending closer than this is a crash.", 28.0)
    ideal_min: float = doc("Lower end of the ideal following distance.", 28.0)
    ideal_max: float = doc("Upper end of the ideal following distance (inside the band).", 40.0)
    ideal_min_inside: bool = doc(
        "Whether a step ending exactly at ideal_min is inside the band: true reads the "
        "paper's 'within 28 and 40'; the authors' code took (28, 40].",
        True,
    )
    good_follow: str = doc(
        "What counts as a good follow: 'closer' (the distance to the leader shrank, the "
        "paper's 'a step closer') or 'not_farther' (it did not grow: the authors' code).",
        "closer",
    )
    learner_heading_offset: float = doc(
        "Degrees added to a learned follower's heading before its alignment (equation 8) "
        "is taken: 0 is the paper's definition; the authors' shipped code adds 90, and "
        "their table's 24.1 is reproduced without it.",
        0.0,
    )

    def __post_init__(self) -> None:
        check_fields(self, "metrics")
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
        require_choice("metrics", "good_follow", self.good_follow, GOOD_FOLLOWS)
        if not isinstance(self.ideal_min_inside, bool):
            raise ConfigError(
                f"metrics.ideal_min_inside must be true or false, got {self.ideal_min_inside!r}"
            )
        if not (
            isinstance(self.learner_heading_offset, int | float)
            and math.isfinite(self.learner_heading_offset)
        ):
            raise ConfigError(
                "metrics.learner_heading_offset must be a finite number of degrees, got "
                f"{self.learner_heading_offset!r}"
            )

    def in_band(self, distance: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each distance (any shape) lies in the ideal band."""
        d = np.asarray(distance, dtype=np.float64)
        above = d >= self.ideal_min if self.ideal_min_inside else d > self.ideal_min
        return above & (d <= self.ideal_max)

    def good(
        self, distance_before: NDArray[np.float64], distance_after: NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        """Whether each step (any shape) was a good follow."""
        if self.good_follow == "closer":
            return np.asarray(distance_after) < np.asarray(distance_before)
        return np.asarray(distance_after) <= np.asarray(distance_before)


AUTHORS_FOLLOW_METRICS = FollowMetricsConfig(ideal_min_inside=False, good_follow="not_farther")
"""The follow metrics as the authors' code took them: the band (28, 40], a good follow
"not farther", and the alignment without the shipped +90 (the table's 24.1 is
reproduced only without it; ``boidlab.authors`` has it as a switch)."""


def follow_step_metrics(
    distance_before: NDArray[np.float64],
    distance_after: NDArray[np.float64],
    follower_headings: NDArray[np.float64],
    leader_heading: float | NDArray[np.float64],
    config: FollowMetricsConfig = FollowMetricsConfig(),
    learned: bool | NDArray[np.bool_] = False,
    leader_reported: float | NDArray[np.float64] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Per-follower values (M,) of every follow metric for one step (or (T,) over the
    steps of one follower, or any shape: the arguments broadcast).

    distance_before/after: distance to the leader before and after the step;
    headings after the step in degrees (paper convention); ``learned``: which
    followers are learned (``config.learner_heading_offset`` applies to them);
    ``leader_reported``: the leader's heading as a world reports it to equation (8),
    where that is not its true heading (the authors' leader, just after an edge turn),
    else None. Counts are 0 or 1; alignments are in degrees.
    """
    d = np.asarray(distance_after, dtype=np.float64)
    headings = np.asarray(follower_headings, dtype=np.float64)
    if config.learner_heading_offset:
        headings = headings + np.where(learned, config.learner_heading_offset, 0.0)
    return {
        "good_follows": config.good(distance_before, d).astype(np.float64),
        "ideal_distance": config.in_band(d).astype(np.float64),
        "crashes": (d < config.crash_distance).astype(np.float64),
        "alignment": paper_heading_difference(
            headings, leader_heading if leader_reported is None else leader_reported
        ),
        "alignment_circular": circular_heading_difference(follower_headings, leader_heading),
    }


def summarize_follow(per_step: dict[str, NDArray[np.float64]]) -> dict[str, float]:
    """Run totals from per-step arrays (T,): counts are summed, alignments averaged."""
    return {
        name: float(np.sum(per_step[name]) if name in COUNT_METRICS else np.mean(per_step[name]))
        for name in FOLLOW_METRICS
    }
