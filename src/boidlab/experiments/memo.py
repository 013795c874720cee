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
from boidlab.storage.atomic import atomic_path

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
    folder = os.environ.get(ENV)
    if not folder:
        return train()
    text = json.dumps(
        {"kind": kind, "config": to_dict(config), "seed": seed, "version": __version__},
        sort_keys=True,
    )
    path = Path(folder) / f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:32]}.pkl"
    if path.is_file():
        with contextlib.suppress(Exception):  # half-read, foreign or stale: train again
            return pickle.loads(path.read_bytes())  # type: ignore[no-any-return]
    result = train()
    with contextlib.suppress(OSError, BoidlabError), atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(result))  # a cache that cannot be written: not shared
    return result
