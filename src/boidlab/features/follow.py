"""Features for following a leader (Section 5.2.1): ``follow-v1`` and ``follow-v2``.

Each is computed after the candidate action: the bird's next position under
the action against the leader's predicted position (its current position, or
one step ahead along its velocity; ``WorldConfig.predict_others``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.geometry import distances
from boidlab.core.maze import Maze
from boidlab.core.world import Candidates, WorldConfig
from boidlab.features.base import FeatureSet, Snapshot, inverse_distance


def leader_distances(
    snapshot: Snapshot, birds: NDArray[np.intp], candidates: Candidates
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distance to the leader now (M,) and after each action (M, 91)."""
    state = snapshot.state
    now = distances(state.positions[birds], state.positions[snapshot.leader])
    after = distances(candidates.positions, snapshot.predicted[snapshot.leader])
    return now, after


def _follow_v1(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    now, after = leader_distances(snapshot, birds, cand)
    too_close = (after < snapshot.world.crash_radius).astype(np.float64)
    return np.stack([after - now[:, None], too_close], axis=-1)


def _follow_v2(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    now, after = leader_distances(snapshot, birds, cand)
    inv = inverse_distance(after, snapshot.world.crash_radius)
    too_close = np.where(after < snapshot.world.crash_radius, inv, 0.0)
    return np.stack([after - now[:, None], inv, too_close], axis=-1)


def _follow_v2_compiled(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    from boidlab.features import fast

    return fast.follow_v2_features(snapshot, birds)


def _follow_v2_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    from boidlab.features import fast

    return fast.batch_follow_v2_features(
        batch.positions, batch.headings, batch.speeds, predicted, birds, batch.leader, world
    )


def _follow_v1_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    """follow-v1 from follow-v2's batch kernel: its change of distance, and whether its
    too-close term is on (the same numbers as :func:`_follow_v1`)."""
    v2 = _follow_v2_batched(batch, predicted, birds, world, maze)
    return np.stack([v2[..., 0], (v2[..., 2] > 0.0).astype(np.float64)], axis=-1)


FOLLOW_V1 = FeatureSet(
    name="follow-v1",
    task="follow",
    feature_names=("leader_delta", "too_close"),
    compute=_follow_v1,
    description="change in distance to the leader; 1 if inside the crash radius, else 0",
    batched=_follow_v1_batched,
)

FOLLOW_V2 = FeatureSet(
    name="follow-v2",
    task="follow",
    feature_names=("leader_delta", "leader_inverse_distance", "too_close_inverse"),
    compute=_follow_v2,
    compiled=_follow_v2_compiled,
    batched=_follow_v2_batched,
    description=(
        "change in distance to the leader; inverse distance to the leader; "
        "inverse distance if inside the crash radius, else 0 (inverse distances in "
        "units of the crash radius, R / d)"
    ),
)
