"""boidlab: learning flocking behaviour with reinforcement learning.

The flock is a set of arrays (:class:`boidlab.core.world.FlockState`), updated
synchronously; policies (learned or rule-based) act on every bird they control
at once. The Python API (:mod:`boidlab.api`, docs/api.md) is here at the top:
``boidlab.make``, ``train``, ``evaluate``, ``configure``, ``flock_metrics``,
``load_weights`` and ``save_weights``; the command line is ``boidlab --help``.
"""

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("boidlab")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0+unknown"

_API = (
    "TASKS",
    "Trained",
    "World",
    "configure",
    "evaluate",
    "flock_metrics",
    "load_weights",
    "make",
    "save_weights",
    "summarize",
    "train",
)

__all__ = ["__version__", *_API]

# boidlab's Gymnasium environments are there for gymnasium.make after `import boidlab`.
importlib.import_module("boidlab.envs")


def __getattr__(name: str) -> Any:
    """The API's names, imported when first used (``import boidlab`` stays light)."""
    if name in _API:  # by name, so that the package's own modules never load the API
        return getattr(importlib.import_module("boidlab.api"), name)
    raise AttributeError(f"module 'boidlab' has no attribute {name!r}")
