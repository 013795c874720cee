"""Small reference data that ships on purpose: one trained policy per experiment.

Each file is what ``boidlab train EXPERIMENT --seed 0`` writes with the
default settings (follow: follow-v2; flock: flock-v1 with its follower
inside; maze: maze-v1+bias on the train maze). The viewer uses them when no
``--weights`` is given, so that a learned flock can be watched at once.
"""

from __future__ import annotations

from importlib.resources import as_file, files

from boidlab.io.weights import WeightsFile, load_weights


def reference_weights(experiment: str) -> WeightsFile:
    """The shipped weights of ``experiment`` (follow, flock or maze)."""
    with as_file(files(__package__).joinpath(f"{experiment}.json")) as path:
        return load_weights(path, task=experiment)
