"""Weights of a linear Q policy as JSON, checked against the run that loads them."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from boidlab import __version__
from boidlab.core.errors import BoidlabError
from boidlab.features import get_feature_set
from boidlab.features.base import FeatureSet
from boidlab.io.atomic import write_text
from boidlab.io.provenance import git_commit

FORMAT = "boidlab-weights"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class WeightsFile:
    """The content of a weights file.

    weights: (F,) in the order of ``feature_set.feature_names``.
    """

    feature_set: FeatureSet
    weights: np.ndarray
    n_updates: int
    seed: int | None
    config: dict[str, Any] = field(default_factory=dict)
    boidlab_version: str = __version__


def save_weights(path: str | os.PathLike[str], weights_file: WeightsFile) -> None:
    """Write ``weights_file`` as JSON to ``path`` (atomically)."""
    fs = weights_file.feature_set
    data = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "boidlab_version": weights_file.boidlab_version,
        "task": fs.task,
        "features": fs.name,
        "weights": dict(zip(fs.feature_names, map(float, weights_file.weights), strict=True)),
        "n_updates": int(weights_file.n_updates),
        "seed": weights_file.seed,
        "config": weights_file.config,
    }
    commit = git_commit()
    if commit is not None:  # the source that trained it, when it is a git checkout
        data["git_commit"] = commit
    write_text(path, json.dumps(data, indent=2) + "\n")


def load_weights(
    path: str | os.PathLike[str],
    *,
    features: str | None = None,
    task: str | None = None,
) -> WeightsFile:
    """Read a weights file; check it holds ``features`` (if given) for ``task`` (if given).

    Every problem with the file is a BoidlabError naming the file and what was expected.
    """
    p = Path(path)
    name = str(p)
    if not p.is_file():
        raise BoidlabError(f"weights file {name!r} does not exist")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise BoidlabError(
            f"weights file {name!r} is not valid JSON ({exc.msg} at line {exc.lineno})"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BoidlabError(f"cannot read weights file {name!r}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise BoidlabError(f"weights file {name!r} is not a boidlab weights file")
    for key in ("features", "weights", "n_updates"):
        if key not in data:
            raise BoidlabError(f"weights file {name!r} has no {key!r} field")
    version = data.get("format_version", FORMAT_VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise BoidlabError(f"weights file {name!r} has a format_version that is not a version")
    if version > FORMAT_VERSION:
        raise BoidlabError(
            f"weights file {name!r} is format version {version}, from a newer boidlab; this "
            f"one reads version {FORMAT_VERSION} (upgrade boidlab)"
        )
    n_updates = data["n_updates"]
    if isinstance(n_updates, bool) or not isinstance(n_updates, int) or n_updates < 0:
        raise BoidlabError(
            f"weights file {name!r}: n_updates must be a whole number of at least 0, "
            f"got {n_updates!r}"
        )
    if not isinstance(data.get("config") or {}, dict):
        raise BoidlabError(f"weights file {name!r}: config must be a mapping of settings")
    try:
        fs = get_feature_set(str(data["features"]))
    except BoidlabError:
        raise BoidlabError(
            f"weights file {name!r} was trained for unknown feature set {data['features']!r}"
        ) from None
    if task is not None and fs.task != task:
        raise BoidlabError(
            f"weights file {name!r} holds a {fs.task} policy (features {fs.name}), "
            f"but this run needs a {task} policy"
        )
    if features is not None and fs.name != features:
        raise BoidlabError(
            f"weights file {name!r} was trained for feature set {fs.name}, "
            f"but this run uses {features}"
        )
    w = data["weights"]
    if not isinstance(w, dict) or sorted(w) != sorted(fs.feature_names):
        raise BoidlabError(
            f"weights file {name!r} must give one weight for each of {', '.join(fs.feature_names)}"
        )
    try:
        vector = np.array([float(w[n]) for n in fs.feature_names])
    except (TypeError, ValueError):
        raise BoidlabError(f"weights file {name!r} has a weight that is not a number") from None
    if not np.all(np.isfinite(vector)):
        raise BoidlabError(f"weights file {name!r} has a weight that is not finite")
    return WeightsFile(
        feature_set=fs,
        weights=vector,
        n_updates=n_updates,
        seed=data.get("seed"),
        config=data.get("config") or {},
        boidlab_version=str(data.get("boidlab_version", "unknown")),
    )
