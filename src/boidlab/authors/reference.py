"""The authors' published numbers, shipped as data: ``boidlab/reference/authors.json``.

Their weights (the follower, the flocking bird and the maze bird they published),
the walls of their two mazes, and what their code gave when run as it ships.
"""

from __future__ import annotations

import json
from functools import cache
from importlib.resources import files
from typing import Any


@cache
def reference_data() -> dict[str, Any]:
    """The whole reference file, parsed once."""
    text = files("boidlab.reference").joinpath("authors.json").read_text(encoding="utf-8")
    return json.loads(text)  # type: ignore[no-any-return]


def published_weights(task: str) -> dict[str, float]:
    """The weights the authors published for ``task`` (follow, flock or maze), by
    feature name."""
    return dict(reference_data()["weights"][task]["weights"])


def measured_by_their_code() -> dict[str, Any]:
    """What the authors' code gave with those weights (epsilon 0.2, a few seeds), and
    the values their logs record."""
    return dict(reference_data()["measured"])
