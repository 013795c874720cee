"""The one switch between the compiled fast path and the NumPy reference.

Every kernel of boidlab (numba, ``@njit``) has a short NumPy reference beside it that
the tests hold it to. Which one runs is decided here, in one place:
:func:`fast_path` is True when the fast path is switched on (the default) and numba
works on this machine (:func:`numba_usable`, probed once, warning once if not). The
reference runs inside ``with use_reference():`` (tests, the benchmark's reference
column), which also makes neighbour search use the k-d tree.

>>> from boidlab.core import backend
>>> with backend.use_reference():
...     backend.fast_path()
False
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from typing import Any

_STATE: dict[str, Any] = {"fast": True, "numba": None}


def numba_usable() -> bool:
    """Whether numba compiles and runs here: probed once (a tiny kernel of the cell grid,
    which loads its compile cache), warning once when it does not."""
    if _STATE["numba"] is None:
        try:
            import numpy as np

            from boidlab.core import cells

            cells.grid_pairs(np.zeros((2, 2)), 1.0)
            _STATE["numba"] = True
        except Exception as exc:  # ImportError, or numba failing to compile here
            warnings.warn(
                f"numba is not usable here ({type(exc).__name__}: {exc}); "
                "boidlab falls back to its NumPy reference",
                RuntimeWarning,
                stacklevel=3,
            )
            _STATE["numba"] = False
    return bool(_STATE["numba"])


def reprobe() -> None:
    """Forget the probe's answer: the next :func:`numba_usable` tries numba again."""
    _STATE["numba"] = None


def fast_enabled() -> bool:
    """Whether the fast path is switched on (whether or not numba works here)."""
    return bool(_STATE["fast"])


def fast_path() -> bool:
    """Whether the compiled kernels run: switched on, and numba works here."""
    return bool(_STATE["fast"]) and numba_usable()


def set_fast(on: bool) -> None:
    """Switch the fast path on or off for this process (worker processes are told the
    switch of the process that starts them: :func:`switches`)."""
    _STATE["fast"] = bool(on)


@contextlib.contextmanager
def use_reference() -> Iterator[None]:
    """Run the NumPy reference inside the block: the fast path off, and neighbour
    search on the k-d tree."""
    from boidlab.core import neighbours

    previous = _STATE["fast"], neighbours.DEFAULT_METHOD
    _STATE["fast"], neighbours.DEFAULT_METHOD = False, "tree"
    try:
        yield
    finally:
        _STATE["fast"], neighbours.DEFAULT_METHOD = previous


def switches() -> dict[str, Any]:
    """This process's switches, for a worker process to take (:func:`apply`)."""
    from boidlab.core import neighbours

    return {"fast": _STATE["fast"], "neighbours": neighbours.DEFAULT_METHOD}


def apply(settings: dict[str, Any]) -> None:
    """Take the switches another process gave (:func:`switches`)."""
    from boidlab.core import neighbours

    _STATE["fast"] = bool(settings["fast"])
    neighbours.DEFAULT_METHOD = settings["neighbours"]
