"""boidlab: learning flocking behaviour with reinforcement learning.

The flock is a set of arrays (:class:`boidlab.core.world.FlockState`), updated
synchronously; policies (learned or rule-based) act on every bird they control
at once. See the README for the experiments of the paper and how to run them.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("boidlab")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0+unknown"

__all__ = ["__version__"]
