"""Named feature sets phi(s, a), computed for all birds and all 91 actions at once."""

from __future__ import annotations

from boidlab.core.errors import ConfigError
from boidlab.features.base import FeatureSet, Snapshot
from boidlab.features.flock import FLOCK_V1, FLOCK_V2
from boidlab.features.follow import FOLLOW_V1, FOLLOW_V2

FEATURE_SETS: dict[str, FeatureSet] = {
    fs.name: fs for fs in (FOLLOW_V1, FOLLOW_V2, FLOCK_V1, FLOCK_V2)
}


def get_feature_set(name: str) -> FeatureSet:
    """The feature set called ``name``; an unknown name is a ConfigError listing the valid ones."""
    try:
        return FEATURE_SETS[name]
    except KeyError:
        raise ConfigError(
            f"unknown feature set {name!r}; valid names are {', '.join(sorted(FEATURE_SETS))}"
        ) from None


__all__ = ["FEATURE_SETS", "FeatureSet", "Snapshot", "get_feature_set"]
