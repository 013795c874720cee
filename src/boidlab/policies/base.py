"""The interface every policy shares: act on all the birds it controls at once."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.features.base import Snapshot


@dataclass(frozen=True)
class Controls:
    """What a policy decided for its M birds.

    turns: (M,) degrees; speed_changes: (M,) units per step; actions: (M,)
    indices into the 91 actions, or None for a policy with continuous controls.
    """

    turns: NDArray[np.float64]
    speed_changes: NDArray[np.float64]
    actions: NDArray[np.intp] | None = None


class Policy(ABC):
    """Decides turns and speed changes for a set of birds from one snapshot.

    The runner calls :meth:`act` once per step with every bird the policy
    controls, then :meth:`observe` with those birds' rewards, and
    :meth:`end_episode` after the last step. Only learners use the last two.
    """

    name: str = "policy"

    @abstractmethod
    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        """Controls for ``birds`` (M,) given the snapshot at the start of the step."""

    def observe(self, rewards: NDArray[np.float64]) -> None:  # noqa: B027 - optional hook
        """Receive the rewards (M,) of the last controls (learners only)."""

    def end_episode(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> None:  # noqa: B027
        """Finish the episode from its final snapshot (learners only)."""
