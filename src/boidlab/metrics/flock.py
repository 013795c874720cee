"""Flock metrics of Section 3, per step, with honest companions.

Every per-step function takes the birds it is given: positions (N, 2) world
units, headings (N,) degrees, paper convention. boidlab's protocol gives them the
whole flock, the leader included, at every step; how the authors' code measured
(without the leader, every 10th step, pairs closer than 20, its own heading frames)
is another :class:`FlockMetricsDefinition`, and :func:`flock_metrics_over` scores
any trajectory by any definition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from boidlab.core.angles import circular_heading_difference, fold_heading
from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors, vector_headings
from boidlab.core.neighbours import nearest_others, pairs_within
from boidlab.core.world import LEARNED_ROLES, Role
from boidlab.metrics import catalog

FLOCK_METRICS: dict[str, str] = catalog.descriptions(catalog.FLOCK)
"""Metric names and meanings, in report order (:data:`boidlab.metrics.catalog.FLOCK`)."""

HIGHER_IS_BETTER: dict[str, bool] = catalog.directions(catalog.FLOCK)


def _compiled() -> Any:
    """The compiled cell grid (boidlab.core.cells) on the fast path
    (:func:`boidlab.core.backend.fast_path`), else None: then the reference runs."""
    from boidlab.core.neighbours import _grid_module

    return _grid_module()


def cohesion(positions: NDArray[np.float64]) -> float:
    """Equation (1): mean Euclidean distance of the birds to their centroid."""
    return float(np.linalg.norm(positions - positions.mean(axis=0), axis=1).mean())


def separation(positions: NDArray[np.float64], crash_radius: float) -> int:
    """Number of unordered pairs closer than ``crash_radius``."""
    grid = _compiled()
    if grid is not None and positions.shape[0] > 1:
        return grid.grid_pair_count(positions, crash_radius)
    return int(pairs_within(positions, crash_radius)[0].size)


def alignment(headings: NDArray[np.float64]) -> float:
    """Equation (2) as docs/paper.md settles it.

    The flock's heading is the plain mean of the headings in [0, 360), folded
    by equation (3); each bird's heading is folded before the difference.
    """
    h = np.mod(headings, 360.0)
    return float(np.abs(fold_heading(h.mean()) - fold_heading(h)).mean())


def alignment_circular(headings: NDArray[np.float64]) -> float:
    """Mean smallest angle between each heading and the circular mean heading."""
    mean_heading = vector_headings(heading_vectors(headings).mean(axis=0))
    return float(circular_heading_difference(headings, mean_heading).mean())


def polarization(headings: NDArray[np.float64]) -> float:
    """|mean of the unit heading vectors|, in [0, 1]."""
    return float(np.linalg.norm(heading_vectors(headings).mean(axis=0)))


def nearest_neighbour(positions: NDArray[np.float64]) -> float:
    """Mean over birds of the distance to the nearest other bird."""
    n = positions.shape[0]
    d, _ = nearest_others(positions, positions, np.arange(n), k=1)
    return float(d[:, 0].mean())


def leader_distance(positions: NDArray[np.float64], is_leader: NDArray[np.bool_]) -> float:
    """Mean distance of the non-leader birds to the (first) leader."""
    leader = positions[np.flatnonzero(is_leader)[0]]
    return float(np.linalg.norm(positions[~is_leader] - leader, axis=1).mean())


def groups(positions: NDArray[np.float64], radius: float = 60.0) -> int:
    """Connected components of the graph linking birds closer than ``radius``."""
    grid = _compiled()
    if grid is not None and positions.shape[0] > 1:
        return grid.grid_components(positions, radius)
    n = positions.shape[0]
    i, j, _ = pairs_within(positions, radius)
    graph = coo_matrix((np.ones(i.size), (i, j)), shape=(n, n))
    return int(connected_components(graph, directed=False)[0])


def flock_step_metrics(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    is_leader: NDArray[np.bool_],
    crash_radius: float = 30.0,
    group_radius: float = 60.0,
) -> dict[str, float]:
    """Every flock metric for one instant, by name (compiled, :mod:`boidlab.metrics.kernels`,
    where numba works and the fast path is on; :func:`flock_step_metrics_reference` else)."""
    kernels = _kernels()
    if kernels is None:
        return flock_step_metrics_reference(
            positions, headings, is_leader, crash_radius, group_radius
        )
    values = kernels.flock_metrics(positions, headings, is_leader, crash_radius, group_radius)
    return dict(zip(FLOCK_METRICS, map(float, values), strict=True))


def batch_flock_metrics(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    leader: int,
    crash_radius: float = 30.0,
    group_radius: float = 60.0,
) -> NDArray[np.float64]:
    """Every flock metric of every world of a batch, (B, 8) in :data:`FLOCK_METRICS`'s
    order: positions (B, N, 2), headings (B, N), bird ``leader`` each world's leader.
    One compiled call where numba works and the fast path is on; world by world else."""
    kernels = _kernels()
    if kernels is not None:
        return kernels.batch_flock_metrics(positions, headings, leader, crash_radius, group_radius)
    is_leader = np.arange(headings.shape[1]) == leader
    worlds = [
        flock_step_metrics_reference(p, h, is_leader, crash_radius, group_radius)
        for p, h in zip(positions, headings, strict=True)
    ]
    return np.array([[values[m] for m in FLOCK_METRICS] for values in worlds])


def _kernels() -> Any:
    from boidlab.core import backend, compiled

    if not backend.fast_path():
        return None
    try:
        from boidlab.metrics import kernels
    except Exception:  # numba missing: the probe below warns
        kernels = None

    def probe() -> None:
        if kernels is None:
            raise ImportError("boidlab.metrics.kernels did not import")
        kernels.flock_metrics(np.zeros((2, 2)), np.zeros(2), np.array([True, False]), 1.0, 1.0)

    return kernels if compiled.usable("metrics", probe, "NumPy for the flock metrics") else None


def flock_step_metrics_reference(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    is_leader: NDArray[np.bool_],
    crash_radius: float = 30.0,
    group_radius: float = 60.0,
) -> dict[str, float]:
    """:func:`flock_step_metrics` by the NumPy functions above, one by one."""
    return {
        "cohesion": cohesion(positions),
        "separation": float(separation(positions, crash_radius)),
        "alignment": alignment(headings),
        "alignment_circular": alignment_circular(headings),
        "polarization": polarization(headings),
        "nearest_neighbour": nearest_neighbour(positions),
        "leader_distance": leader_distance(positions, is_leader),
        "groups": float(groups(positions, group_radius)),
    }


@dataclass(frozen=True)
class FlockMetricsDefinition:
    """How the flock metrics of a trajectory are taken: which birds and steps count, the
    separation radius and the frame of each bird's heading in equation (2).

    The default is boidlab's protocol (every bird, every step, radius 30, true
    headings); :data:`AUTHORS_FLOCK_METRICS` is the authors' code's.
    """

    crash_radius: float = doc("Separation counts the pairs closer than this, world units.", 30.0)
    include_leader: bool = doc("Whether the leader is one of the birds measured.", True)
    stride: int = doc("Take the metrics at every stride-th step (steps 0, stride, ...).", 1)
    learner_heading_offset: float = doc(
        "Degrees added to a learned bird's heading in equation (2) (the authors' code: 90).",
        0.0,
    )
    rules_heading_offset: float = doc(
        "Degrees added to a rule-based bird's heading in equation (2) (the authors' code "
        "measured its velocity's angle from east: -90).",
        0.0,
    )
    group_radius: float = doc("Birds closer than this are in one group, world units.", 60.0)

    def __post_init__(self) -> None:
        check_fields(self, "metrics")
        require_positive("metrics", crash_radius=self.crash_radius, group_radius=self.group_radius)
        if self.stride < 1:
            raise ConfigError(
                f"metrics.stride must be a whole number of at least 1, got {self.stride!r}"
            )

    def heading_offsets(self, roles: NDArray[np.int8]) -> NDArray[np.float64]:
        """(N,) degrees added to each bird's heading in equation (2), by its role."""
        r = np.asarray(roles)
        learned = np.isin(r, LEARNED_ROLES)
        return np.where(
            learned,
            self.learner_heading_offset,
            np.where(r == Role.RULES, self.rules_heading_offset, 0.0),
        )


AUTHORS_FLOCK_METRICS = FlockMetricsDefinition(
    crash_radius=20.0,
    include_leader=False,
    stride=10,
    learner_heading_offset=90.0,
    rules_heading_offset=-90.0,
)
"""The flock metrics as the authors' code took them: every 10th step, the leader left
out, pairs closer than 20 units, learned birds' headings turned by +90 degrees and
rule birds' velocity angles measured from east (their two frames)."""


def flock_metrics_over(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    roles: NDArray[np.int8],
    definition: FlockMetricsDefinition = FlockMetricsDefinition(),
) -> dict[str, NDArray[np.float64]]:
    """Every flock metric of a trajectory by ``definition``: name -> (S,), one value per
    sampled step (steps 0, stride, 2 stride, ... of the T given).

    positions (T, N, 2) and headings (T, N): the world after each step; roles (N,)
    one :class:`boidlab.core.world.Role` a bird (the first leader is the leader).
    ``leader_distance`` is the measured non-leader birds' mean distance to the leader.
    """
    r = np.asarray(roles)
    is_leader = r == Role.LEADER
    members = np.ones(r.shape, bool) if definition.include_leader else ~is_leader
    leader = int(np.flatnonzero(is_leader)[0])
    followers = members & ~is_leader
    offsets = definition.heading_offsets(r)[members]
    sampled = range(0, positions.shape[0], definition.stride)
    out = {name: np.empty(len(sampled)) for name in FLOCK_METRICS}
    for k, t in enumerate(sampled):
        p = positions[t][members]
        h = headings[t][members]
        out["cohesion"][k] = cohesion(p)
        out["separation"][k] = separation(p, definition.crash_radius)
        out["alignment"][k] = alignment(h + offsets)
        out["alignment_circular"][k] = alignment_circular(h)
        out["polarization"][k] = polarization(h)
        out["nearest_neighbour"][k] = nearest_neighbour(p) if p.shape[0] > 1 else np.nan
        out["leader_distance"][k] = float(
            np.linalg.norm(positions[t][followers] - positions[t][leader], axis=1).mean()
        )
        out["groups"][k] = groups(p, definition.group_radius)
    return out
