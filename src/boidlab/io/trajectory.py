"""Trajectory files (.npz): the world after each step and every metric per step."""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any

import numpy as np

from boidlab.io.atomic import atomic_path

if TYPE_CHECKING:  # a type only: io sits below the episode loop
    from boidlab.sim.episode import Episode


def save_trajectory(
    path: str | os.PathLike[str],
    episode: Episode,
    is_leader: np.ndarray,
    provenance: dict[str, Any] | None = None,
    **extra: np.ndarray,
) -> None:
    """Write a recorded episode to ``path`` (atomically).

    Arrays: positions (T, N, 2), headings (T, N) degrees (north 0, east 90),
    speeds (T, N), is_leader (N,) bool, rewards (T,), and one (T,) array per
    metric under the metric's name; entry t describes the world after step t.
    ``provenance`` (:func:`boidlab.io.provenance.provenance`) is stored as JSON text
    under ``provenance`` (:func:`load_provenance` reads it back).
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
    if provenance is not None:
        arrays["provenance"] = np.array(json.dumps(provenance, sort_keys=True))
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def load_provenance(data: Any) -> dict[str, Any] | None:
    """The provenance a loaded trajectory (``np.load``'s mapping) carries, or None for a
    file written before trajectories carried one."""
    if "provenance" not in data:
        return None
    loaded: dict[str, Any] = json.loads(str(data["provenance"]))
    return loaded
