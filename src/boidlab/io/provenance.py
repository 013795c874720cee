"""What made a file: the boidlab version, the git commit of its source when there is
one, the configuration, the seed and the policy (with its weights' hash). Trajectories,
weights files and reports carry it."""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
from pathlib import Path
from typing import Any

from boidlab import __version__


@functools.cache
def git_commit() -> str | None:
    """The commit of the source tree boidlab runs from, when it is a git checkout
    (asked once a process)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def file_hash(path: str | os.PathLike[str]) -> str:
    """``sha256:`` and the hex digest of a file's bytes (a weights file's identity)."""
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return f"sha256:{digest}"


def provenance(
    *,
    config: dict[str, Any],
    seed: int,
    policy: str,
    weights: str | os.PathLike[str] | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """The record a run's file carries: version, commit, configuration (as a dict),
    seed, policy, and the weights file's path and hash when a policy flies one."""
    out: dict[str, Any] = {
        "boidlab_version": __version__,
        "git_commit": git_commit(),
        "seed": int(seed),
        "policy": policy,
        "config": config,
    }
    if weights is not None:
        out["weights"] = {"path": str(weights), "hash": file_hash(weights)}
    return {**out, **extra}
