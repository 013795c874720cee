"""Run independent jobs (pure functions of their arguments) in processes, with progress."""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from boidlab.io.weights import WeightsFile, save_weights

R = TypeVar("R")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


PRELOAD = (
    "boidlab.training.reaper",  # first: the server dies with the driver
    "boidlab.authors.reproduce",
    "boidlab.training.batch",
    "boidlab.reports.flock",
    "boidlab.reports.follow",
    "boidlab.reports.maze",
    "boidlab.reports.noise",
    "boidlab.reports.split",
    "boidlab.sweeps.trials",
)
"""Imported once by the server the workers are forked from (not by each worker)."""


DRIVER_ENV = "BOIDLAB_DRIVER_PID"
"""The process id of the process that started the pools, as its children see it."""


def die_with_parent() -> None:
    """Ask the kernel to kill this process when its parent dies (Linux; elsewhere
    nothing), so that no worker outlives the command that started it, ``kill -9``
    included."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # no prctl here: the watchdog still stands
        pass


def _watch(driver: int) -> None:
    """In a worker: end this process soon after the driver ``driver`` is gone (a
    thread; the kernel's parent-death signal covers the parent, this the grandparent)."""
    import threading

    def watch() -> None:
        while True:
            time.sleep(1.0)
            try:
                os.kill(driver, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass

    threading.Thread(target=watch, name="boidlab-driver-watch", daemon=True).start()


def _pool_context() -> multiprocessing.context.BaseContext:
    """Where workers come from: forked from a clean server process (``forkserver``) where
    there is one, else spawned. Never forked from this process: once compiled parallel
    kernels have run here their threads exist, and a worker forked from them can die
    (numba's thread pool is not safe across ``fork``)."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        return context
    return multiprocessing.get_context("spawn")


def _switches() -> dict[str, Any]:
    """What a worker must share with this process: the reproduction's training cache and
    the fast-path switches (a worker is not a copy of this process)."""
    from boidlab.core import backend
    from boidlab.core.heap import headroom
    from boidlab.io.memo import ENV

    os.environ[DRIVER_ENV] = str(os.getpid())  # the pool's server reads it (training.reaper)
    return {
        "driver": os.getpid(),
        "cache": os.environ.get(ENV),
        "backend": backend.switches(),
        "headroom": headroom(),
    }


def _worker_start(switches: dict[str, Any]) -> None:
    """In a worker process: this process's switches, one thread each, and the heap's
    headroom (:mod:`boidlab.core.heap`) as the command line keeps it."""
    from boidlab.core import backend
    from boidlab.core.heap import keep_headroom
    from boidlab.io.memo import ENV

    die_with_parent()
    _watch(switches["driver"])
    _own_locks_unnamed()
    if switches["cache"] is None:
        os.environ.pop(ENV, None)
    else:
        os.environ[ENV] = switches["cache"]
    backend.apply(switches["backend"])
    if switches.get("headroom") is not None:
        keep_headroom(switches["headroom"])
    one_thread_each()


def _own_locks_unnamed() -> None:
    """In a worker process (Linux): the locks this process makes for itself (numba's
    thread-pool start lock, tqdm's write lock, both through multiprocessing's default
    context, which a worker inherits as ``forkserver``) are made as for ``fork``:
    unnamed, so a worker stopped at once (:func:`stop_pool`) leaves no named semaphore
    behind for the resource tracker to clean up and warn about. The pools a worker may
    start name their start method themselves (:func:`_pool_context`)."""
    if sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods():
        multiprocessing.set_start_method("fork", force=True)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop ``pool`` now, for a command that is stopping (Ctrl-C, ``kill``): cancel the
    jobs not started and end the workers (SIGTERM), rather than wait for the jobs they
    are running, as leaving the pool's ``with`` block does. What finished is kept by
    the caller; what was running is lost, as it would be with the command."""
    # concurrent.futures keeps a pool's processes in ``_processes`` (3.9 to 3.14); were it
    # gone, nothing would be terminated, and the pool's exit would wait, as it used to.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(5.0)


def one_thread_each() -> None:
    """In a worker process: the processes share the cores, so compiled kernels take one."""
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # numba missing or unusable: nothing to limit
        pass


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes (no more than the cores) that start as this
    process stands (see :func:`_pool_context`), each running its kernels on one thread
    and dying with this process: what every job runner of boidlab uses."""
    return ProcessPoolExecutor(
        max_workers=max(1, min(workers, default_workers())),  # processes x 1 thread <= cores
        mp_context=_pool_context(),
        initializer=_worker_start,
        initargs=(_switches(),),
    )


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
        with process_pool(min(workers, len(jobs))) as pool:
            try:
                futures = [pool.submit(fn, *job) for job in jobs]
                for f in futures:
                    f.add_done_callback(lambda _f: bar.update())
                return [f.result() for f in futures]
            except (KeyboardInterrupt, SystemExit):  # stopping: not the jobs' own errors
                stop_pool(pool)
                raise
    finally:
        bar.close()


def seed_shares(seeds: Sequence[int], workers: int) -> list[list[int]]:
    """``seeds`` in order, split into one share per worker (no empty share): the batches
    of worlds that train side by side."""
    return [
        [int(s) for s in share]
        for share in np.array_split(list(seeds), max(1, workers))
        if len(share)
    ]


def batch_shares(seeds: Sequence[int], workers: int, batches: int) -> list[list[int]]:
    """How to share ``seeds`` out when ``batches`` batches of them (one a configuration)
    train on ``workers``: each batch takes every seed unless there are fewer batches
    than workers, which then share the seeds out. (Measured on 2 cores, `reproduce
    --full`: follow 26 s and the flock's training 116 s so, against 43 s and 152 s
    with every configuration split in two.)"""
    return seed_shares(seeds, max(1, workers // max(1, batches)))


def train_feature_sets(
    train: Callable[[Any, int], Any],
    base: Any,
    feature_sets: Sequence[str],
    seeds: Sequence[int],
    weights_folder: Path,
    *,
    workers: int,
    progress: bool,
    desc: str,
    train_seeds: Callable[[Any, list[int]], list[Any]] | None = None,
) -> tuple[dict[tuple[str, int], WeightsFile], dict[str, NDArray[np.float64]]]:
    """Train ``base`` with each feature set over ``seeds`` (see :func:`train_variants`)."""
    configs = {fs: replace(base, features=fs) for fs in feature_sets}
    return train_variants(
        train,
        configs,
        seeds,
        weights_folder,
        workers=workers,
        progress=progress,
        desc=desc,
        train_seeds=train_seeds,
    )


def train_variants(
    train: Callable[[Any, int], Any],
    configs: Mapping[str, Any],
    seeds: Sequence[int],
    weights_folder: Path,
    *,
    workers: int,
    progress: bool,
    desc: str,
    train_seeds: Callable[[Any, list[int]], list[Any]] | None = None,
    derived: Mapping[str, tuple[str, Callable[[Any], Any]]] | None = None,
) -> tuple[dict[tuple[str, int], WeightsFile], dict[str, NDArray[np.float64]]]:
    """Train each named configuration over ``seeds``; save every policy's weights.

    ``train(config, seed)`` returns a result with ``weights_file(config, seed)``
    and ``episode_rewards``; ``train_seeds(config, seeds)``, if given, returns
    ``[train(config, s) for s in seeds]`` faster (seeds as one batch): each
    configuration's seeds are then one batch, or split into shares when there are
    fewer configurations than workers (:func:`batch_shares`). ``derived``: names
    whose results another's training gives (name -> (that name, ``derive``): each
    seed's result is ``derive(its result)``), not trained again. Returns the
    weights by (name, seed), saved as ``NAME_seedS.json``, and the learning
    curves by name, (seeds, episodes).
    """
    derived = dict(derived or {})
    trained = {name: config for name, config in configs.items() if name not in derived}
    jobs = [(name, config, s) for name, config in trained.items() for s in seeds]
    if train_seeds is None:
        results = run_jobs(
            train, [(c, s) for _, c, s in jobs], workers=workers, desc=desc, progress=progress
        )
    else:
        shares = batch_shares(seeds, workers, len(trained))
        batches = [(config, share) for config in trained.values() for share in shares]
        done = run_jobs(train_seeds, batches, workers=workers, desc=desc, progress=progress)
        results = [result for batch in done for result in batch]  # configs, then seeds
    by_key = {(name, seed): result for (name, _, seed), result in zip(jobs, results, strict=True)}
    for name, (source, derive) in derived.items():
        by_key.update({(name, s): derive(by_key[(source, s)]) for s in seeds})
    weights: dict[tuple[str, int], WeightsFile] = {}
    curves: dict[str, list[NDArray[np.float64]]] = {name: [] for name in configs}
    weights_folder.mkdir(parents=True, exist_ok=True)
    for name, config in configs.items():
        for seed in seeds:
            result = by_key[(name, seed)]
            wf = result.weights_file(config, seed)
            weights[(name, seed)] = wf
            save_weights(weights_folder / f"{name}_seed{seed}.json", wf)
            curves[name].append(result.episode_rewards)
    return weights, {name: np.stack(c) for name, c in curves.items()}
