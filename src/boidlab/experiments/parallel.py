"""Run independent jobs (pure functions of their arguments) in processes, with progress."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from tqdm import tqdm

R = TypeVar("R")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_jobs(
    fn: Callable[..., R],
    jobs: Sequence[tuple[Any, ...]],
    *,
    workers: int = 1,
    desc: str = "",
    progress: bool = True,
) -> list[R]:
    """``[fn(*job) for job in jobs]``, in order, on up to ``workers`` processes.

    Each job is a pure function of its arguments (seeds included), so the
    results do not depend on the number of workers.
    """
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress, unit="job", leave=False)
    try:
        if workers <= 1 or len(jobs) <= 1:
            out = []
            for job in jobs:
                out.append(fn(*job))
                bar.update()
            return out
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
            futures = [pool.submit(fn, *job) for job in jobs]
            for f in futures:
                f.add_done_callback(lambda _f: bar.update())
            return [f.result() for f in futures]
    finally:
        bar.close()
