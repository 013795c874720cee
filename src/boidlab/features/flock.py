"""Features for flocking (Section 4.2.2): ``flock-v1``, and ``flock-v2``, ``flock-v3`` and
``flock-v4`` beyond the paper.

Crash-bird1 and Crash-bird2 are the inverse distances (in units of the
learner's too-close radius, ``WorldConfig.too_close_radius``, as ``follow-v2``
uses the crash radius) to the closest and second-closest other bird inside
that radius after the action, 0 when there is none; leader-delta
and centroid-delta are the changes, under the action, in the distance to the
leader and to the centroid of the other birds. Others are placed as
``WorldConfig.predict_others`` says. Nothing absolute: only distances.

flock-v2 adds the change of the angle to the neighbours' mean heading, flock-v3 the
change of the angle to the leader's heading. flock-v4 takes flock-v3's neighbourhood
from the :data:`NEAREST` nearest birds, whatever their distance: the change in
distance to their centroid (in place of the others' centroid) and of the angle to
their mean heading (in place of the neighbours within the neighbour radius).
flock-v5 adds the leader's closeness; flock-v7 measures flock-v5's crash features to the
others moved by the local flow (:func:`local_flow`) rather than each by its own velocity.
flock-v8 is flock-v7 with its three closeness features soft at their radius
(:func:`soften`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from boidlab.core.actions import ACTION_TURNS
from boidlab.core.angles import circular_heading_difference
from boidlab.core.batch import FlockBatch
from boidlab.core.geometry import distances, heading_vectors, vector_headings, wrap_degrees
from boidlab.core.maze import Maze
from boidlab.core.neighbours import nearest_others, pairs_within
from boidlab.core.world import Candidates, WorldConfig, moves_of
from boidlab.features.base import FeatureSet, Snapshot, inverse_distance
from boidlab.features.follow import leader_distances


def centroids_of_others(
    positions: NDArray[np.float64], birds: NDArray[np.intp]
) -> NDArray[np.float64]:
    """(M, 2) centroid of every bird but ``birds[m]``, for each m."""
    n = positions.shape[0]
    total = positions.sum(axis=0)
    return (total[None, :] - positions[birds]) / max(n - 1, 1)


def crash_features(
    snapshot: Snapshot, birds: NDArray[np.intp], candidates: Candidates
) -> NDArray[np.float64]:
    """(M, 91, 2): R / distance to the closest and second-closest bird inside R, else 0
    (R: the too-close radius)."""
    radius = snapshot.world.too_close_radius
    d, _ = nearest_others(candidates.positions, snapshot.predicted, birds, k=2, radius=radius)
    return np.where(np.isfinite(d), inverse_distance(np.where(np.isfinite(d), d, 1.0), radius), 0.0)


def _flock_v1(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    state = snapshot.state
    crash = crash_features(snapshot, birds, cand)
    now, after = leader_distances(snapshot, birds, cand)
    centre_now = centroids_of_others(state.positions, birds)
    centre_next = centroids_of_others(snapshot.predicted, birds)
    to_centre_now = distances(state.positions[birds], centre_now)
    to_centre_next = distances(cand.positions, centre_next[:, None, :])
    return np.concatenate(
        [
            crash,
            (after - now[:, None])[..., None],
            (to_centre_next - to_centre_now[:, None])[..., None],
        ],
        axis=-1,
    )


def heading_delta(
    snapshot: Snapshot, birds: NDArray[np.intp], candidates: Candidates
) -> NDArray[np.float64]:
    """(M, 91): change, under each action, of the angle (radians) between the bird's
    heading and the mean heading of the others within the neighbour radius; 0 with none."""
    return heading_change(snapshot, birds, candidates.headings)


def heading_change(
    snapshot: Snapshot, birds: NDArray[np.intp], headings_after: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`heading_delta` from the headings (M, 91) each action leaves the birds with."""
    state = snapshot.state
    n = state.n
    i, j, _ = pairs_within(state.positions, snapshot.world.neighbour_radius)
    src = np.concatenate([i, j])
    dst = np.concatenate([j, i])
    units = heading_vectors(state.headings)
    summed = np.stack(
        [np.bincount(src, weights=units[dst, k], minlength=n) for k in range(2)], axis=1
    )[birds]
    has = np.bincount(src, minlength=n)[birds] > 0
    return turn_towards(state.headings[birds], headings_after, vector_headings(summed), has)


def turn_towards(
    headings: NDArray[np.float64],
    headings_after: NDArray[np.float64],
    target: NDArray[np.float64],
    has: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Change of the angle (radians) between each bird's heading and a target heading:
    from ``headings`` (..., M) to ``headings_after`` (..., M, A), ``target`` (..., M);
    0 where ``has`` (..., M) is False (no target). flock-v2's heading feature, however
    the neighbours' mean heading was found."""
    now = circular_heading_difference(headings, target)
    after = circular_heading_difference(headings_after, target[..., None])
    return np.where(has[..., None], np.deg2rad(after - now[..., None]), 0.0)


def _flock_v2(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    return np.concatenate(
        [_flock_v1(snapshot, birds, cand), heading_delta(snapshot, birds, cand)[..., None]],
        axis=-1,
    )


def leader_heading_change(
    headings: NDArray[np.float64],
    headings_after: NDArray[np.float64],
    leader_headings: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Change of the angle (radians) between each bird's heading and its leader's: from
    ``headings`` (..., M) to ``headings_after`` (..., M, A), the leader's heading
    ``leader_headings`` (...) the one each bird saw. Negative: the bird turned towards
    the leader's heading. flock-v3's last feature, and the alignment term of
    :class:`boidlab.rewards.flock.FlockReward` at the action taken."""
    lead = np.broadcast_to(np.asarray(leader_headings, dtype=np.float64)[..., None], headings.shape)
    return turn_towards(headings, headings_after, lead, np.ones(headings.shape, dtype=bool))


def _flock_v3(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    state = snapshot.state
    turned = leader_heading_change(
        state.headings[birds], cand.headings, state.headings[snapshot.leader]
    )
    return np.concatenate([_flock_v2(snapshot, birds, cand), turned[..., None]], axis=-1)


def headings_after(headings: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., M, 91) the heading each action leaves each bird with (headings (..., M)),
    as :func:`boidlab.core.world.candidate_moves` turns them."""
    return wrap_degrees(headings[..., None] + ACTION_TURNS)


def _flock_v1_compiled(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    from boidlab.features import fast

    return fast.flock_v1_features(snapshot, birds)


def _flock_v1_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    from boidlab.features import fast

    return fast.batch_flock_v1_features(
        batch.positions, batch.headings, batch.speeds, predicted, birds, batch.leader, world
    )


def _flock_v2_compiled(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    from boidlab.features import fast

    return fast.flock_v2_features(snapshot, birds)


def _flock_v2_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    from boidlab.features import fast

    return fast.batch_flock_v2_features(
        batch.positions, batch.headings, batch.speeds, predicted, birds, batch.leader, world
    )


def _flock_v3_compiled(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    state = snapshot.state
    own = state.headings[birds]
    turned = leader_heading_change(own, headings_after(own), state.headings[snapshot.leader])
    return np.concatenate([_flock_v2_compiled(snapshot, birds), turned[..., None]], axis=-1)


def _flock_v3_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    own = batch.headings[:, birds]
    turned = leader_heading_change(own, headings_after(own), batch.headings[:, batch.leader])
    phi = _flock_v2_batched(batch, predicted, birds, world, maze)
    return np.concatenate([phi, turned[..., None]], axis=-1)


FLOCK_V1 = FeatureSet(
    name="flock-v1",
    task="flock",
    feature_names=("crash_bird1", "crash_bird2", "leader_delta", "centroid_delta"),
    compute=_flock_v1,
    compiled=_flock_v1_compiled,
    batched=_flock_v1_batched,
    description=(
        "inverse distance to the closest and second-closest bird inside the crash radius; "
        "change in distance to the leader; change in distance to the others' centroid"
    ),
)

FLOCK_V2 = FeatureSet(
    name="flock-v2",
    task="flock",
    feature_names=(*FLOCK_V1.feature_names, "heading_delta"),
    compute=_flock_v2,
    compiled=_flock_v2_compiled,
    batched=_flock_v2_batched,
    description=(
        "flock-v1 plus the change, under the action, of the angle between the bird's "
        "heading and its neighbours' mean heading (radians); beyond the paper"
    ),
)

FLOCK_V3 = FeatureSet(
    name="flock-v3",
    task="flock",
    feature_names=(*FLOCK_V2.feature_names, "leader_heading_delta"),
    compute=_flock_v3,
    compiled=_flock_v3_compiled,
    batched=_flock_v3_batched,
    description=(
        "flock-v2 plus the change, under the action, of the angle between the bird's "
        "heading and its leader's (radians); beyond the paper (docs/flock-v3.md)"
    ),
)


NEAREST = 7
"""How many nearest birds flock-v4 looks at, whatever their distance: starlings
interact with their six or seven nearest neighbours (Ballerini et al. 2008)."""


ROWS = 256
"""Birds a block of :func:`nearest_indices` ranks at once."""


def nearest_indices(
    positions: NDArray[np.float64], birds: NDArray[np.intp], k: int = NEAREST
) -> NDArray[np.intp]:
    """(M, k') the ``k' = min(k, N - 1)`` nearest other birds of each of ``birds`` at
    ``positions`` (N, 2), nearest first by :func:`boidlab.core.geometry.distances`, ties
    to the lower index (as a bird's sensed neighbourhood ranks them,
    :func:`boidlab.policies.noisy.perceived_neighbourhood`). All pairs, :data:`ROWS`
    birds at a time: the reference; the compiled form is
    :func:`boidlab.features.fast.nearest_neighbourhood`."""
    n, m = positions.shape[0], birds.shape[0]
    k = min(k, n - 1)
    out = np.zeros((m, max(k, 0)), dtype=np.intp)
    if k < 1:
        return out
    for start in range(0, m, ROWS):  # blocks of rows bound the (rows, N) distances
        rows = birds[start : start + ROWS]
        d = distances(positions[rows, None, :], positions[None, :, :])
        d[np.arange(rows.size), rows] = np.inf
        out[start : start + ROWS] = np.argsort(d, axis=1, kind="stable")[:, :k]
    return out


class Neighbourhood(NamedTuple):
    """What flock-v4 takes of each bird's nearest neighbours (leading axes (..., M)):
    their centroid now and after the step (..., M, 2), the sum of their unit heading
    vectors (..., M, 2) and whether the bird has any (..., M)."""

    centre_now: NDArray[np.float64]
    centre_after: NDArray[np.float64]
    heading_sum: NDArray[np.float64]
    has: NDArray[np.bool_]


def neighbourhood(
    now: NDArray[np.float64],
    after: NDArray[np.float64],
    headings: NDArray[np.float64],
    valid: NDArray[np.bool_],
) -> Neighbourhood:
    """The :class:`Neighbourhood` of neighbours where they are now (..., M, k, 2), where
    the bird places them after the step (..., M, k, 2) and their headings (..., M, k),
    ``valid`` (..., M, k) saying which of the k slots hold one. Sums run over the slots
    in order, nearest first."""
    count = valid.sum(axis=-1)
    weight = valid[..., None]
    safe = np.maximum(count, 1)[..., None]
    return Neighbourhood(
        np.where(weight, now, 0.0).sum(axis=-2) / safe,
        np.where(weight, after, 0.0).sum(axis=-2) / safe,
        np.where(weight, heading_vectors(headings), 0.0).sum(axis=-2),
        count > 0,
    )


def local_terms(
    own_positions: NDArray[np.float64],
    own_headings: NDArray[np.float64],
    candidate_positions: NDArray[np.float64],
    candidate_headings: NDArray[np.float64],
    hood: Neighbourhood,
) -> NDArray[np.float64]:
    """flock-v4's two neighbourhood features (..., M, 91, 2): the change, under each
    action, of the distance to the centroid of a bird's nearest neighbours and of its
    angle (radians) to their mean heading; 0 where it has none.

    own_positions (..., M, 2) and own_headings (..., M): the birds now;
    candidate_positions (..., M, 91, 2) and candidate_headings (..., M, 91): where each
    action leaves them; ``hood``: their neighbours, from the world
    (:func:`world_neighbourhood`, or compiled
    :func:`boidlab.features.fast.nearest_neighbourhood`) or from what a bird senses
    (:func:`boidlab.policies.noisy.perceived_neighbourhood`)."""
    to_now = distances(own_positions, hood.centre_now)
    to_after = distances(candidate_positions, hood.centre_after[..., None, :])
    centroid = np.where(hood.has[..., None], to_after - to_now[..., None], 0.0)
    target = vector_headings(hood.heading_sum)
    heading = turn_towards(own_headings, candidate_headings, target, hood.has)
    return np.stack([centroid, heading], axis=-1)


def world_neighbourhood(
    snapshot: Snapshot, birds: NDArray[np.intp], k: int = NEAREST
) -> Neighbourhood:
    """The :class:`Neighbourhood` (M, ...) of each bird's ``k`` nearest birds now, placed
    after the step as ``WorldConfig.predict_others`` says: the reference."""
    state = snapshot.state
    idx = nearest_indices(state.positions, birds, k)
    valid = np.ones(idx.shape, dtype=bool)
    return neighbourhood(state.positions[idx], snapshot.predicted[idx], state.headings[idx], valid)


def _flock_v4(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    state = snapshot.state
    crash = crash_features(snapshot, birds, cand)
    now, after = leader_distances(snapshot, birds, cand)
    turned = leader_heading_change(
        state.headings[birds], cand.headings, state.headings[snapshot.leader]
    )
    return np.concatenate(
        [
            crash,
            (after - now[:, None])[..., None],
            local_terms(
                state.positions[birds],
                state.headings[birds],
                cand.positions,
                cand.headings,
                world_neighbourhood(snapshot, birds),
            ),
            turned[..., None],
        ],
        axis=-1,
    )


def _flock_v4_compiled(
    snapshot: Snapshot, birds: NDArray[np.intp], margin: float | None = None
) -> NDArray[np.float64]:
    """flock-v4 compiled, and flock-v5 with the leader's ``margin``: flock-v1's first
    three features, then :func:`boidlab.features.fast.flock_v4_local_features`."""
    from boidlab.features import fast

    s = snapshot.state
    args = (s.positions, snapshot.predicted, s.headings, s.speeds)
    local = fast.flock_v4_local_features(
        *(a[None] for a in args), birds, snapshot.leader, snapshot.world, NEAREST, margin
    )[0]
    v1 = _flock_v1_compiled(snapshot, birds)
    return np.concatenate([v1[..., :3], local], axis=-1)


def _flock_v4_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
    margin: float | None = None,
) -> NDArray[np.float64]:
    """:func:`_flock_v4_compiled` in every world of a batch."""
    from boidlab.features import fast

    args = (batch.positions, predicted, batch.headings, batch.speeds)
    local = fast.flock_v4_local_features(*args, birds, batch.leader, world, NEAREST, margin)
    v1 = _flock_v1_batched(batch, predicted, birds, world, maze)
    return np.concatenate([v1[..., :3], local], axis=-1)


FLOCK_V4 = FeatureSet(
    name="flock-v4",
    task="flock",
    feature_names=(
        "crash_bird1",
        "crash_bird2",
        "leader_delta",
        "local_centroid_delta",
        "local_heading_delta",
        "leader_heading_delta",
    ),
    compute=_flock_v4,
    compiled=_flock_v4_compiled,
    batched=_flock_v4_batched,
    description=(
        "flock-v3 with its neighbourhood topological: the change in distance to the centroid "
        "of the 7 nearest birds (in place of the others' centroid) and of the angle to their "
        "mean heading (in place of the neighbours within 60); beyond the paper "
        "(docs/flock-v3.md)"
    ),
)


LEADER_MARGIN = 1.5
"""flock-v5 keeps this many too-close radii from its leader (56 world units at the
defaults): the leader flies its own path and does not give way."""


def leader_margin(too_close_radius: float) -> float:
    """R_L, the distance inside which flock-v5 feels its leader close:
    :data:`LEADER_MARGIN` too-close radii."""
    return LEADER_MARGIN * too_close_radius


def leader_closeness(
    candidate_positions: NDArray[np.float64],
    leader_after: NDArray[np.float64],
    too_close_radius: float,
) -> NDArray[np.float64]:
    """flock-v5's leader-close feature (..., M, 91): R_L / distance from each action's
    outcome (``candidate_positions`` (..., M, 91, 2)) to where the leader will be
    (``leader_after``, broadcast: (..., 1, 1, 2) or one point), inside R_L
    (:func:`leader_margin`), else 0: Crash-bird1 with the leader alone and a wider
    margin. The reference, for the world, a batch and a noisy view; compiled, it is the
    fourth column of :func:`boidlab.features.fast.flock_v4_local_features` (and of its
    sensed form), the same numbers to the bit."""
    margin = leader_margin(too_close_radius)
    d = distances(candidate_positions, leader_after)
    return np.where(d < margin, inverse_distance(d, margin), 0.0)


def with_leader_closeness(
    v4: NDArray[np.float64],
    candidate_positions: NDArray[np.float64],
    leader_after: NDArray[np.float64],
    too_close_radius: float,
) -> NDArray[np.float64]:
    """flock-v5 (..., M, 91, 7): flock-v4's features ``v4`` and :func:`leader_closeness`."""
    close = leader_closeness(candidate_positions, leader_after, too_close_radius)
    return np.concatenate([v4, close[..., None]], axis=-1)


def _flock_v5(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    v4 = _flock_v4(snapshot, birds, cand)
    lead, radius = snapshot.predicted[snapshot.leader], snapshot.world.too_close_radius
    return with_leader_closeness(v4, cand.positions, lead, radius)


def _flock_v5_compiled(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    return _flock_v4_compiled(snapshot, birds, leader_margin(snapshot.world.too_close_radius))


def _flock_v5_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    margin = leader_margin(world.too_close_radius)
    return _flock_v4_batched(batch, predicted, birds, world, maze, margin)


FLOCK_V5 = FeatureSet(
    name="flock-v5",
    task="flock",
    feature_names=(*FLOCK_V4.feature_names, "leader_close"),
    compute=_flock_v5,
    compiled=_flock_v5_compiled,
    batched=_flock_v5_batched,
    description=(
        "flock-v4 and the leader's closeness: the inverse distance to where the leader "
        "will be, inside 1.5 too-close radii (the leader does not give way); beyond the "
        "paper (docs/flock-v3.md)"
    ),
)


FLOCK_V6 = replace(
    FLOCK_V5,
    name="flock-v6",
    description=(
        "flock-v5's features, for flock-v6's recipe: flock-v5's with the learned weights "
        "averaged over the last half of the crowd stage; beyond the paper "
        "(docs/flock-v3.md)"
    ),
)
"""flock-v6 senses as flock-v5 does (the same computations, compiled and batched); the
learner differs in how its weights are learned (``tasks.flock.flock_v6_config``)."""


FLOW_NEAREST = 15
"""flock-v7 takes the local flow from this many nearest birds: with 15 its flocks of 16,
64 and 256 aligned better than with 7, and with 7 better than with 3; the wider flow
crashed more at 16 (docs/flock-v3.md)."""


def local_flow(hood: Neighbourhood) -> NDArray[np.float64]:
    """The local flow (..., M, 2): how far the centroid of a bird's neighbours ``hood``
    (flock-v7's: its :data:`FLOW_NEAREST` nearest) moves in the step as the bird places
    them (after minus now), 0 where it has none."""
    return np.where(hood.has[..., None], hood.centre_after - hood.centre_now, 0.0)


def flowed_candidates(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    flow: NDArray[np.float64],
    max_speed: float,
) -> Candidates:
    """Each action's outcome (..., M, 91) for birds at ``positions`` (..., M, 2) with
    ``headings`` and ``speeds`` (..., M), measured against the others where they are now
    once the bird's local ``flow`` (..., M, 2) is taken off: the bird starts from
    ``positions - flow``. So the distance from one of these to a bird now is the
    distance after the step to that bird moved by the flow."""
    return moves_of(positions - flow, headings, speeds, max_speed)


def _flock_v7(snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
    """flock-v5's features, crash-bird 1 and 2 to the others moved by the local flow."""
    state, world = snapshot.state, snapshot.world
    v5 = _flock_v5(snapshot, birds, cand)
    flow = local_flow(world_neighbourhood(snapshot, birds, FLOW_NEAREST))
    flowed = flowed_candidates(
        state.positions[birds], state.headings[birds], state.speeds[birds], flow, world.max_speed
    )
    now = replace(snapshot, predicted=state.positions)
    return np.concatenate([crash_features(now, birds, flowed), v5[..., 2:]], axis=-1)


def _flock_v7_compiled(snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
    """:func:`_flock_v7_batched` of the one world of ``snapshot``."""
    s = snapshot.state
    one = FlockBatch(s.positions[None], s.headings[None], s.speeds[None], snapshot.leader)
    return _flock_v7_batched(one, snapshot.predicted[None], birds, snapshot.world, None)[0]


def _flock_v7_batched(
    batch: FlockBatch,
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    world: WorldConfig,
    maze: Maze | None,
) -> NDArray[np.float64]:
    from boidlab.features import fast

    args = (batch.positions, predicted, batch.headings, batch.speeds)
    margin = leader_margin(world.too_close_radius)
    return fast.flock_v7_features(*args, birds, batch.leader, world, margin)


FLOCK_V7 = FeatureSet(
    name="flock-v7",
    task="flock",
    feature_names=FLOCK_V5.feature_names,
    compute=_flock_v7,
    compiled=_flock_v7_compiled,
    batched=_flock_v7_batched,
    description=(
        "flock-v5's features, its crash features measured to the other birds moved by "
        "the local flow (how far the centroid of the bird's 15 nearest moves in the "
        "step) rather than each by its own velocity, for flock-v6's recipe; beyond the "
        "paper (docs/flock-v3.md)"
    ),
)


SOFT_FEATURES = ("crash_bird1", "crash_bird2", "leader_close")
"""The closeness features :func:`soften` makes soft: each the inverse distance R / d to
a bird inside a radius R, else 0."""


def soften(phi: NDArray[np.float64], columns: tuple[int, ...]) -> NDArray[np.float64]:
    """``phi`` (..., F) with each of ``columns`` (inverse distances R / d inside R, else 0)
    less 1 inside its radius: (R - d) / d, 0 at the radius and outside it.

    An inverse distance inside R is at least 1, so it jumps from 0 to 1 as a bird
    crosses R: a bird pressed between its leader (who does not give way) and a neighbour
    at R will not move off the leader, because a step towards the neighbour costs the
    whole jump. Made soft, a step either way costs what it closes, and the press is
    shared (docs/flock-v3.md, flock-v8).
    """
    out = np.array(phi, dtype=np.float64, copy=True)
    out[..., list(columns)] = np.maximum(out[..., list(columns)] - 1.0, 0.0)
    return out


@dataclass(frozen=True)
class _Softened:
    """A feature function, reference, compiled or batched, followed by :func:`soften`
    (a class, so that it pickles)."""

    inner: Callable[..., NDArray[np.float64]]
    columns: tuple[int, ...]

    def __call__(self, *args: Any) -> NDArray[np.float64]:
        return soften(self.inner(*args), self.columns)


def soft_columns(feature_names: tuple[str, ...]) -> tuple[int, ...]:
    """Where the :data:`SOFT_FEATURES` are among ``feature_names``."""
    return tuple(feature_names.index(name) for name in SOFT_FEATURES)


def derived(
    feature_set: FeatureSet,
    name: str,
    description: str,
    then: Callable[[Callable[..., NDArray[np.float64]], bool], Any],
) -> FeatureSet:
    """A feature set named ``name`` whose every form (the reference, compiled and
    batched) is the same form of ``feature_set`` followed by one step: ``then(form,
    batched)`` wraps each (``batched``: whether it takes the batched form's arguments),
    so that the forms stay one another's equals."""

    def wrap(inner: Callable[..., NDArray[np.float64]] | None, batched: bool) -> Any:
        return None if inner is None else then(inner, batched)

    return FeatureSet(
        name=name,
        task=feature_set.task,
        feature_names=feature_set.feature_names,
        compute=then(feature_set.compute, False),
        description=description,
        compiled=wrap(feature_set.compiled, False),
        batched=wrap(feature_set.batched, True),
    )


def softened(feature_set: FeatureSet, name: str, description: str) -> FeatureSet:
    """``feature_set`` (one with the :data:`SOFT_FEATURES`) with those features soft
    (:func:`soften`): every form of it, the reference, compiled and batched, the same
    form of ``feature_set`` followed by the same :func:`soften`."""
    columns = soft_columns(feature_set.feature_names)
    return derived(feature_set, name, description, lambda inner, _: _Softened(inner, columns))


FLOCK_V8 = softened(
    FLOCK_V7,
    "flock-v8",
    "flock-v7's features with its two crash features and its leader's closeness soft at "
    "their radius (R / d - 1 inside it, else 0), for flock-v7's recipe at a too-close "
    "radius of 1.1 crash radii; beyond the paper (docs/flock-v3.md)",
)


PULL_FEATURE = "leader_delta"
"""The feature :func:`grow_pull` grows: the change, under each action, of the bird's
distance to its leader."""


def grow_pull(
    phi: NDArray[np.float64],
    leader_distance: NDArray[np.float64],
    radius: float,
    column: int,
) -> NDArray[np.float64]:
    """``phi`` (..., M, 91, F) with its change in distance to the leader (``column``)
    times the square root of each bird's distance to the leader now (``leader_distance``,
    (..., M)) in ``radius``s: a bird far back closes on its leader harder than one beside
    it, so a large flock presses in on itself, and the feature stays linear in its
    weight (docs/flock-v3.md, flock-v9)."""
    out = np.array(phi, dtype=np.float64, copy=True)
    out[..., column] = out[..., column] * np.sqrt(leader_distance / radius)[..., None]
    return out


@dataclass(frozen=True)
class _Pulled:
    """A feature function followed by :func:`grow_pull`, the leader's distance from the
    true positions: ``batched`` for the batched form's arguments, else a snapshot's (a
    class, so that it pickles)."""

    inner: Callable[..., NDArray[np.float64]]
    column: int
    batched: bool = False

    def __call__(self, *args: Any) -> NDArray[np.float64]:
        phi = self.inner(*args)
        if self.batched:
            batch, _, birds, world, _ = args
            positions, leader = batch.positions, batch.leader
        else:
            snapshot, birds = args[0], args[1]
            positions, leader, world = snapshot.state.positions, snapshot.leader, snapshot.world
        d = distances(positions[..., birds, :], positions[..., leader, :][..., None, :])
        return grow_pull(phi, d, world.too_close_radius, self.column)


def pulled(feature_set: FeatureSet, name: str, description: str) -> FeatureSet:
    """``feature_set`` (one with :data:`PULL_FEATURE`) with that feature grown by
    :func:`grow_pull`: every form of it, the reference, compiled and batched, the same
    form of ``feature_set`` followed by the same :func:`grow_pull`."""
    column = feature_set.feature_names.index(PULL_FEATURE)
    return derived(
        feature_set, name, description, lambda inner, batched: _Pulled(inner, column, batched)
    )


FLOCK_V9 = pulled(
    FLOCK_V8,
    "flock-v9",
    "flock-v8's features with the change in distance to the leader times the square root "
    "of that distance in too-close radii (a bird far back closes harder), for flock-v8's "
    "recipe trained in a flock of 64 with more pay for alignment and for closing on the "
    "leader, at a too-close radius of 1.05 crash radii; beyond the paper "
    "(docs/flock-v3.md)",
)
