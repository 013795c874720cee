"""Whether a compiled kernel works on this machine: tried once, warned once; and the
one form of the arrays handed to kernels."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

_USABLE: dict[str, bool] = {}


def usable(name: str, probe: Callable[[], object], fallback: str) -> bool:
    """True if ``probe()`` (a tiny call of the kernels called ``name``) runs here.

    The first failure warns once, naming ``fallback`` (what runs instead), and
    every later call answers False without trying again.
    """
    known = _USABLE.get(name)
    if known is None:
        try:
            probe()
            known = True
        except Exception as exc:  # numba missing, or failing to compile on this machine
            warnings.warn(
                f"numba is not usable here ({type(exc).__name__}: {exc}); "
                f"boidlab falls back to {fallback}",
                RuntimeWarning,
                stacklevel=3,
            )
            known = False
        _USABLE[name] = known
    return known


def forget(name: str) -> None:
    """Try ``name`` again on its next use (tests)."""
    _USABLE.pop(name, None)


def kernel_floats(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` as a C-contiguous, writable float64 array (a copy only where it is not one).
    numba compiles a kernel again for each new type of argument, and a read-only view
    (``np.broadcast_to``, a row of one) is a new type to it: kernels take this form."""
    return np.require(a, np.float64, ("C", "W"))
