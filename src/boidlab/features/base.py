"""What a deciding bird senses, and the named feature sets built on it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.maze import Maze
from boidlab.core.world import (
    Candidates,
    FlockState,
    Role,
    WorldConfig,
    candidate_moves,
    predicted_positions,
)

MIN_DISTANCE = 1.0
"""Distances below this (about a bird's body) are clamped before taking 1 / distance."""


@dataclass(frozen=True)
class Snapshot:
    """The world as every bird sees it at the start of a step.

    state: the flock before the step. predicted: (N, 2) where a deciding bird
    assumes each other bird will be once the step is done (see
    ``WorldConfig.predict_others``). leader: index of the leader bird. maze:
    the walls, in a maze (birds sense them only locally, through features).
    """

    state: FlockState
    predicted: NDArray[np.float64]
    leader: int
    world: WorldConfig
    maze: Maze | None = None

    @classmethod
    def of(cls, state: FlockState, world: WorldConfig, maze: Maze | None = None) -> Snapshot:
        """The snapshot of ``state``; the leader is the first bird with the leader role."""
        predicted = predicted_positions(state, world.predict_others)
        return cls(state, predicted, cls.leader_of(state), world, maze)

    @staticmethod
    def leader_of(state: FlockState) -> int:
        """The index of the first bird with the leader role."""
        leaders = np.flatnonzero(state.roles == Role.LEADER)
        if leaders.size == 0:
            raise ValueError("the flock has no leader")
        return int(leaders[0])


FeatureFunction = Callable[[Snapshot, NDArray[np.intp], Candidates], NDArray[np.float64]]
CompiledFeatures = Callable[[Snapshot, NDArray[np.intp]], NDArray[np.float64]]
BatchFeatures = Callable[
    [FlockBatch, NDArray[np.float64], NDArray[np.intp], WorldConfig, "Maze | None"],
    NDArray[np.float64],
]
"""``(batch, predicted, birds, world, maze) -> phi (B, M, 91, F)``: a set's features in
every world of a batch (predicted (B, N, 2) where the deciders place the others;
``batch.leader`` is every world's leader), each world's as the set gives it alone."""


@dataclass(frozen=True)
class FeatureSet:
    """A named feature extractor phi(s, a) for all deciding birds and all 91 actions.

    ``feature_set(snapshot, birds)`` returns (M, 91, F) float for the M birds
    in ``birds``; feature ``k`` is named ``feature_names[k]``. ``task`` names
    the experiment the set was made for (follow, flock, maze), so that weights
    trained for one task are not used for another.

    ``compute`` is the NumPy reference. A set with compiled forms declares them:
    ``compiled`` for one world (the same operations, so the same numbers) and
    ``batched`` for a batch of worlds (:data:`BatchFeatures`); they run on the fast
    path (:func:`boidlab.core.backend.fast_path`), :attr:`fast` and :attr:`batch`.
    """

    name: str
    task: str
    feature_names: tuple[str, ...]
    compute: FeatureFunction
    description: str
    compiled: CompiledFeatures | None = None
    batched: BatchFeatures | None = None

    @property
    def fast(self) -> CompiledFeatures | None:
        """The compiled ``(snapshot, birds) -> phi (M, 91, F)`` of this set, or None:
        None when it has none or the fast path is off; then ``compute`` (NumPy) runs."""
        from boidlab.core import backend

        return self.compiled if self.compiled is not None and backend.fast_path() else None

    @property
    def batch(self) -> BatchFeatures | None:
        """The set's batched form on the fast path (:data:`BatchFeatures`), or None."""
        from boidlab.core import backend

        return self.batched if self.batched is not None and backend.fast_path() else None

    @property
    def n_features(self) -> int:
        """F, the length of phi(s, a)."""
        return len(self.feature_names)

    def __call__(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
        fast = self.fast
        if fast is not None:
            return fast(snapshot, birds)
        candidates = candidate_moves(snapshot.state, birds, snapshot.world.max_speed)
        return self.compute(snapshot, birds, candidates)


def inverse_distance(d: NDArray[np.float64], unit: float) -> NDArray[np.float64]:
    """``unit`` / distance, with distances clamped to at least MIN_DISTANCE.

    Inverse distances are expressed in units of the crash radius (``unit``):
    R / d is 1 / d times a constant, so it spans the same linear Q-functions,
    but it is near 1 where it matters, so that one step size suits every
    feature (with raw 1 / d, about 0.03, its weight learns 30 times slower).
    """
    return unit / np.maximum(d, MIN_DISTANCE)


def with_bias(feature_set: FeatureSet) -> FeatureSet:
    """``feature_set`` with a constant feature 1 appended, named ``NAME+bias``.

    The constant is the linear model's intercept: it never changes which
    action is greedy, but it lets the fit put the constant part of the return
    somewhere other than in the distance features.
    """
    return FeatureSet(
        name=feature_set.name + "+bias",
        task=feature_set.task,
        feature_names=(*feature_set.feature_names, "bias"),
        compute=_WithBias(feature_set.compute),
        description=feature_set.description + "; plus a constant 1 (intercept)",
        compiled=None if feature_set.compiled is None else _ThenOne(feature_set.compiled),
        batched=None if feature_set.batched is None else _ThenOne(feature_set.batched),
    )


def _ones_after(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.concatenate([phi, np.ones((*phi.shape[:-1], 1))], axis=-1)


@dataclass(frozen=True)
class _WithBias:
    """A feature function followed by a constant 1 (a class, so that it pickles)."""

    inner: FeatureFunction

    def __call__(self, snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
        return _ones_after(self.inner(snapshot, birds, cand))


@dataclass(frozen=True)
class _ThenOne:
    """A compiled or batched feature function followed by a constant 1."""

    inner: Callable[..., NDArray[np.float64]]

    def __call__(self, *args: Any) -> np.ndarray:
        return _ones_after(self.inner(*args))
