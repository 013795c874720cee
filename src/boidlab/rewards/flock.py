"""The flocking reward of Section 4.2.3: crash, centroid and leader terms, summed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_choice, require_positive
from boidlab.core.errors import ConfigError

FLOCK_REWARDS = ("paper", "cohesive")


@dataclass(frozen=True)
class FlockReward:
    """Reward terms of a flocking bird: a crash term, a centroid term and a leader term.

    The paper sums them. Summed, a bird inside another's radius still earns
    +5 for pressing toward the leader and -1 for backing away, which teaches
    the copies of a flock to crowd; ``combine='exclusive'`` (the default)
    lets a crash replace the other two terms, as the follow reward does.

    Each step's +2 toward the centroid and +5 toward the leader are paid again after
    any step back, so a learner gains by jittering, and the crash terms are avoided
    best far from everyone: trained on it directly, a flock scatters.
    ``kind='cohesive'`` pays the state instead: ``together`` for a step that ends with
    no other bird too close and within ``together_radius`` of the others' centroid and
    ``leader_radius`` of the leader, ``cohesive_crash`` for one too close to another
    bird, and potential-based shaping ``shaping * (d(before) - discount * d(after))``
    on the sum ``d`` of its distances to the others' centroid and to the leader. Loops
    earn nothing (with ``discount`` 1), moving away costs what moving closer paid, and a
    scattered bird earns no ``together``, so the best a learner can do is to stay in the
    flock, near the leader, uncrowded (docs/envs.md). The shaping pulls everywhere,
    inside the radii too, so that a learner on distance-change features (flock-v1)
    feels it.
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
    kind: str = doc(
        "'paper': the terms above (Section 4.2.3); 'cohesive': pay being in the flock, "
        "uncrowded, near the leader, with potential-based shaping (cannot be gamed by "
        "scattering or jittering).",
        "paper",
    )
    together: float = doc(
        "'cohesive' reward: paid for a step ending uncrowded within both radii.", 1.0
    )
    cohesive_crash: float = doc(
        "'cohesive' reward: added for a step ending too close to another bird.", -2.0
    )
    together_radius: float = doc(
        "'cohesive' reward: the distance to the others' centroid that counts as in the flock.",
        80.0,
    )
    leader_radius: float = doc(
        "'cohesive' reward: the distance to the leader that counts as near it.", 150.0
    )
    shaping: float = doc(
        "'cohesive' reward: reward per unit of distance gained toward the others' centroid "
        "and the leader (potential-based).",
        0.05,
    )
    discount: float = doc(
        "'cohesive' reward: the discount of the shaping potential (1: loops earn exactly 0).",
        1.0,
    )
    alignment: float = doc(
        "Reward per radian by which the step turned the bird towards the heading its "
        "leader had (turning away costs as much: potential-based), added to either kind; "
        "0: none, as the paper (flock-v3 and flock-v4 learn with 5).",
        0.0,
    )

    def __post_init__(self) -> None:
        check_fields(self, "reward")
        require_choice("reward", "combine", self.combine, ("exclusive", "sum"))
        require_choice("reward", "kind", self.kind, FLOCK_REWARDS)
        require_positive(
            "reward", together_radius=self.together_radius, leader_radius=self.leader_radius
        )
        if not 0.0 < self.discount <= 1.0:
            raise ConfigError(f"reward.discount must be in (0, 1], got {self.discount!r}")

    def __call__(
        self,
        crashes: NDArray[np.intp],
        centroid_before: NDArray[np.float64],
        centroid_after: NDArray[np.float64],
        leader_before: NDArray[np.float64],
        leader_after: NDArray[np.float64],
        leader_turned: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Rewards (M,) from each bird's number of crashes after the step (M,) and its
        distances to the centroid and to the leader before and after the step (M,);
        with ``alignment``, also the change of its angle to the leader's heading (M,),
        radians (:func:`boidlab.features.flock.leader_heading_change`)."""
        if self.kind == "cohesive":
            reward = self.cohesive_reward(
                crashes, centroid_before, centroid_after, leader_before, leader_after
            )
        else:
            crash = np.where(
                crashes >= 2, self.crash_many, np.where(crashes == 1, self.crash_one, 0.0)
            )
            centre = np.where(centroid_after < centroid_before, self.centroid, 0.0)
            lead = np.where(leader_after < leader_before, self.closer, self.farther)
            if self.combine == "sum":
                reward = crash + centre + lead
            else:
                reward = np.where(crashes > 0, crash, centre + lead)
        if self.alignment:
            if leader_turned is None:
                raise ValueError("an alignment reward needs each bird's leader_turned")
            reward = reward - self.alignment * np.asarray(leader_turned)
        return reward

    def cohesive_reward(
        self,
        crashes: NDArray[np.intp],
        centroid_before: NDArray[np.float64],
        centroid_after: NDArray[np.float64],
        leader_before: NDArray[np.float64],
        leader_after: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """The ``cohesive`` reward (M,): together, crash and shaping terms, summed."""
        c_after = np.asarray(centroid_after, dtype=np.float64)
        l_after = np.asarray(leader_after, dtype=np.float64)
        crowded = np.asarray(crashes) > 0

        before = np.asarray(centroid_before, dtype=np.float64) + leader_before
        shaped = self.shaping * (before - self.discount * (c_after + l_after))
        inside = (c_after <= self.together_radius) & (l_after <= self.leader_radius)
        paid = np.where(inside & ~crowded, self.together, 0.0)
        return paid + np.where(crowded, self.cohesive_crash, 0.0) + shaped
