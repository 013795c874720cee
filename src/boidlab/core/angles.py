"""Heading comparisons: the paper's folded measure (equation 3) and the circular one."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.geometry import wrap_degrees


def fold_heading(headings: ArrayLike) -> NDArray[np.float64]:
    """Equation (3): h if h < 180 else 180 - (h mod 180), on headings wrapped to [0, 360).

    The fold is a reflection about the north-south axis, so it maps 270 (west)
    onto 90 (east): the paper compares headings up to that mirror symmetry.
    """
    h = wrap_degrees(headings)
    return np.where(h < 180.0, h, 180.0 - np.mod(h, 180.0))


def paper_heading_difference(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Equation (8): |fold(a) - fold(b)| in degrees, in [0, 180]."""
    return np.abs(fold_heading(a) - fold_heading(b))


def circular_heading_difference(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """The smallest angle between headings a and b, degrees in [0, 180]."""
    d = np.mod(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), 360.0)
    return np.minimum(d, 360.0 - d)
