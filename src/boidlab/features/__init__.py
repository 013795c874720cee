"""Named feature sets phi(s, a), computed for all birds and all 91 actions at once."""

from __future__ import annotations

from boidlab.core.errors import ConfigError
from boidlab.features.base import FeatureSet, Snapshot, with_bias
from boidlab.features.flock import (
    FLOCK_V1,
    FLOCK_V2,
    FLOCK_V3,
    FLOCK_V4,
    FLOCK_V5,
    FLOCK_V6,
    FLOCK_V7,
    FLOCK_V8,
    FLOCK_V9,
)
from boidlab.features.follow import FOLLOW_V1, FOLLOW_V2
from boidlab.features.maze import (
    FLOCK_WALLS_V1,
    FLOCK_WALLS_V3,
    FLOCK_WALLS_V4,
    FLOCK_WALLS_V7,
    MAZE_V1,
)
from boidlab.features.sight import (
    FLOCK_SIGHT_V4,
    FLOCK_SIGHT_V7,
    FLOCK_SIGHT_V8,
    FLOCK_SIGHT_V9,
    FLOCK_SIGHT_V10,
    FLOCK_SIGHT_V11,
    FLOCK_SIGHT_V12,
)

FEATURE_SETS: dict[str, FeatureSet] = {
    fs.name: fs
    for fs in (
        FOLLOW_V1,
        FOLLOW_V2,
        FLOCK_V1,
        FLOCK_V2,
        FLOCK_V3,
        FLOCK_V4,
        FLOCK_V5,
        FLOCK_V6,
        FLOCK_V7,
        FLOCK_V8,
        FLOCK_V9,
        FLOCK_WALLS_V1,
        FLOCK_WALLS_V3,
        FLOCK_WALLS_V4,
        FLOCK_WALLS_V7,
        FLOCK_SIGHT_V4,
        FLOCK_SIGHT_V7,
        FLOCK_SIGHT_V8,
        FLOCK_SIGHT_V9,
        FLOCK_SIGHT_V10,
        FLOCK_SIGHT_V11,
        FLOCK_SIGHT_V12,
        MAZE_V1,
    )
}


BIAS_SUFFIX = "+bias"


def get_feature_set(name: str) -> FeatureSet:
    """The feature set called ``name``; an unknown name is a ConfigError listing the valid ones.

    ``NAME+bias`` is NAME with a constant feature 1 appended (see :func:`with_bias`).
    """
    base = name.removesuffix(BIAS_SUFFIX)
    if base not in FEATURE_SETS:
        raise ConfigError(
            f"unknown feature set {name!r}; valid names are {', '.join(sorted(FEATURE_SETS))} "
            f"(each may end in {BIAS_SUFFIX})"
        )
    return with_bias(FEATURE_SETS[base]) if name.endswith(BIAS_SUFFIX) else FEATURE_SETS[base]


def feature_set_names(task: str) -> list[str]:
    """Every valid feature set name for ``task``, with and without the bias."""
    names = [n for n, fs in FEATURE_SETS.items() if fs.task == task]
    return names + [n + BIAS_SUFFIX for n in names]


__all__ = ["FEATURE_SETS", "FeatureSet", "Snapshot", "feature_set_names", "get_feature_set"]
