"""Uniform choice over the 91 actions: the floor every learned result is compared with."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import N_ACTIONS, decode
from boidlab.features.base import Snapshot
from boidlab.policies.base import Controls, Policy


class RandomPolicy(Policy):
    """Each bird takes one of the 91 actions uniformly at random, every step."""

    name = "random"

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        actions = rng.integers(0, N_ACTIONS, size=birds.shape[0])
        turns, speed_changes = decode(actions)
        return Controls(turns, speed_changes, actions)
