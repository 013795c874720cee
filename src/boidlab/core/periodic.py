"""A periodic square box (a torus), as the classic models of collective motion use it.

A bird that leaves one side comes back at the other; the distance between two birds is
the shortest over all their periodic images (the minimum image). Vicsek's model lives in
such a box (:mod:`boidlab.policies.vicsek`).

>>> import numpy as np
>>> minimum_image(np.array([[0.9, -0.9]]), 1.0).round(12)
array([[-0.1,  0.1]])
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree


def wrap(positions: ArrayLike, box: float) -> NDArray[np.float64]:
    """Positions (..., 2) brought into [0, box) on both axes."""
    p = np.mod(np.asarray(positions, dtype=np.float64), box)
    # np.mod of a tiny negative number can round to box itself.
    return np.where(p >= box, 0.0, p)


def minimum_image(displacements: ArrayLike, box: float) -> NDArray[np.float64]:
    """The shortest periodic image of each displacement (..., 2): components in
    [-box / 2, box / 2]."""
    d = np.asarray(displacements, dtype=np.float64)
    return d - box * np.round(d / box)


def periodic_pairs(
    positions: NDArray[np.float64], radius: float, box: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Unordered pairs (i < j) of birds closer than ``radius`` in the periodic box, by
    their minimum image, sorted by (i, j), with their distances (the k-d tree's
    periodic mode; the NumPy reference of the models' compiled neighbour search).

    positions: (N, 2) in [0, box) (see :func:`wrap`); radius at most box / 2.
    """
    pts = wrap(positions, box)
    tree = cKDTree(pts, boxsize=box)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    if pairs.size == 0:
        empty = np.zeros(0, np.intp)
        return empty, empty, np.zeros(0)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    i, j = pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp)
    d = np.linalg.norm(minimum_image(pts[j] - pts[i], box), axis=1)
    keep = d < radius  # the tree's test is <=
    return i[keep], j[keep], d[keep]
