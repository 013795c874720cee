"""Trajectory files (.npz): the world after each step and every metric per step."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from boidlab.io.atomic import atomic_path

if TYPE_CHECKING:  # a type only: io sits below the episode loop
    from boidlab.sim.episode import Episode


def save_trajectory(
    path: str | os.PathLike[str], episode: Episode, is_leader: np.ndarray, **extra: np.ndarray
) -> None:
    """Write a recorded episode to ``path`` (atomically).

    Arrays: positions (T, N, 2), headings (T, N) degrees (north 0, east 90),
    speeds (T, N), is_leader (N,) bool, rewards (T,), and one (T,) array per
    metric under the metric's name; entry t describes the world after step t.
    """
    if episode.positions is None:
        raise ValueError("the episode was not recorded (run it with record=True)")
    arrays = {
        "positions": episode.positions,
        "headings": episode.headings,
        "speeds": episode.speeds,
        "is_leader": np.asarray(is_leader, dtype=bool),
        "rewards": episode.rewards,
        **episode.metrics,
        **extra,
    }
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
