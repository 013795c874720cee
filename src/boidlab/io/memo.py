"""Training results shared by the experiments of one reproduction.

Several experiments train the same thing: every flocking curriculum trains
the follow experiment's follower again, and the noise experiment trains the
flock experiment's clean learner again. Training is a pure function of its
configuration and seed, so inside :func:`training_cache` the first job to
train one stores the result and the others load it. The folder travels to
worker processes through the environment; outside it nothing is stored.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from boidlab import __version__
from boidlab.core.config import to_dict
from boidlab.core.errors import BoidlabError
from boidlab.io.atomic import atomic_path

T = TypeVar("T")
ENV = "BOIDLAB_TRAINING_CACHE"


@contextlib.contextmanager
def training_cache(folder: Path) -> Iterator[Path]:
    """Share training results through ``folder`` (made, then removed at the end)."""
    previous = os.environ.get(ENV)
    folder.mkdir(parents=True, exist_ok=True)
    os.environ[ENV] = str(folder)
    try:
        yield folder
    finally:
        if previous is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = previous
        shutil.rmtree(folder, ignore_errors=True)


def remembered(kind: str, config: Any, seed: int, train: Callable[[], T]) -> T:
    """``train()``, or what it returned before for the same kind, configuration and seed
    inside the current :func:`training_cache` (a cache that cannot be read is ignored)."""
    found = recall(kind, config, seed)
    if found is not None:
        return found  # type: ignore[no-any-return]
    result = train()
    keep(kind, config, seed, result)
    return result


def recall(kind: str, config: Any, seed: int) -> Any:
    """What was kept for this kind, configuration and seed in the current cache, or None
    (no cache, nothing kept, or a file that cannot be read)."""
    path = _path(kind, config, seed)
    if path is not None and path.is_file():
        with contextlib.suppress(Exception):  # half-read, foreign or stale: train again
            return pickle.loads(path.read_bytes())
    return None


def keep(kind: str, config: Any, seed: int, result: Any) -> None:
    """Share ``result`` through the current cache, if there is one (and it is writable)."""
    path = _path(kind, config, seed)
    if path is None:
        return
    with contextlib.suppress(OSError, BoidlabError), atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(result))  # a cache that cannot be written: not shared


def _path(kind: str, config: Any, seed: int) -> Path | None:
    folder = os.environ.get(ENV)
    if not folder:
        return None
    text = json.dumps(
        {"kind": kind, "config": to_dict(config), "seed": seed, "version": __version__},
        sort_keys=True,
    )
    return Path(folder) / f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:32]}.pkl"
