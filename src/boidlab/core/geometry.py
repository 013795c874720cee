"""Small pure functions for headings and distances.

Coordinates are screen-like world units: x grows to the east, y grows to the
south (the authors drew on a screen whose y axis points down). Headings are in
degrees with the paper's convention: north 0, east 90, south 180, west 270, so
heading ``h`` points along ``(sin h, -cos h)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_degrees(angles: ArrayLike) -> NDArray[np.float64]:
    """Angles mapped onto [0, 360) degrees, same shape."""
    return np.mod(np.asarray(angles, dtype=np.float64), 360.0)


def heading_vectors(headings: ArrayLike) -> NDArray[np.float64]:
    """Unit vectors for headings.

    headings: (...) float, degrees, paper convention. Returns (..., 2).
    """
    rad = np.deg2rad(np.asarray(headings, dtype=np.float64))
    out = np.empty((*rad.shape, 2))
    np.sin(rad, out=out[..., 0])
    np.cos(rad, out=out[..., 1])
    np.negative(out[..., 1], out=out[..., 1])
    return out


def vector_headings(vectors: ArrayLike) -> NDArray[np.float64]:
    """Headings in [0, 360) of vectors (..., 2); a zero vector gives heading 0."""
    v = np.asarray(vectors, dtype=np.float64)
    return wrap_degrees(np.rad2deg(np.arctan2(v[..., 0], -v[..., 1])))


def signed_turn(from_heading: ArrayLike, to_heading: ArrayLike) -> NDArray[np.float64]:
    """The turn in [-180, 180) degrees that takes ``from_heading`` onto ``to_heading``.

    Positive turns are clockwise on screen (towards east from north).
    """
    diff = np.asarray(to_heading, dtype=np.float64) - np.asarray(from_heading, dtype=np.float64)
    return np.mod(diff + 180.0, 360.0) - 180.0


def distances(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Euclidean distances between points a (..., 2) and b (..., 2), broadcast."""
    diff = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    x = diff[..., 0]
    y = diff[..., 1]
    return np.sqrt(x * x + y * y)
