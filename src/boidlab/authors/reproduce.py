"""The authors' protocol in ``boidlab reproduce``: train and evaluate as their code did,
over seeds, and say which of the paper's figures that reproduces.

Each experiment gives the ``"authors"`` object of its ``results.json``: every policy's
metrics under the authors' definitions (``policies``, ``sizes`` or ``mazes``), the same
runs measured by boidlab's definitions (``boidlab_definitions``), the verdict on each
paper figure (``reproduces``), the learning curve and the protocol's settings. The
policies: ``q`` the bird trained here under the protocol (a seed each), ``q_published``
the weights the authors published, flown in this port of their world, and ``rules``
their rule-based bird.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.authors.protocol import AuthorsProtocol
from boidlab.authors.reference import published_weights
from boidlab.authors.runs import (
    FLOCK_BIRDS,
    TrainedAuthors,
    evaluate_flock,
    evaluate_follow,
    evaluate_maze,
    train_flock,
    train_follow,
    train_maze,
)
from boidlab.core.config import to_dict
from boidlab.io.atomic import write_text
from boidlab.io.memo import keep, recall
from boidlab.metrics.flock import FLOCK_METRICS, FlockMetricsDefinition
from boidlab.metrics.follow import FOLLOW_METRICS, FollowMetricsConfig
from boidlab.metrics.stats import Summary, reproduces, summarize
from boidlab.training.parallel import run_jobs, seed_shares

POLICIES = ("q", "q_published", "rules")
MAZE_METRICS = ("total_reward", "wall_steps", "leader_distance")
MAZES = ("train", "test")

Metrics = dict[str, float]


def _remembered_batch(
    kind: str,
    protocol: AuthorsProtocol,
    seeds: Sequence[int],
    train: Callable[[list[int]], list[TrainedAuthors]],
) -> list[TrainedAuthors]:
    """Each seed's training, shared inside a reproduction (:mod:`boidlab.io.memo`):
    the seeds not trained yet train as one batch."""
    found = {s: recall(kind, protocol, s) for s in seeds}
    missing = [s for s in seeds if found[s] is None]
    if missing:
        for s, result in zip(missing, train(missing), strict=True):
            keep(kind, protocol, s, result)
            found[s] = result
    return [found[s] for s in seeds]


def trained_followers(protocol: AuthorsProtocol, seeds: Sequence[int]) -> list[TrainedAuthors]:
    """The followers trained under ``protocol``, one a seed."""
    return _remembered_batch(
        "authors-follow", protocol, seeds, lambda todo: train_follow(protocol, todo)
    )


def trained_flockers(protocol: AuthorsProtocol, seeds: Sequence[int]) -> list[TrainedAuthors]:
    """The flocking birds trained under ``protocol`` beside each seed's follower."""
    followers = {
        s: t.weights for s, t in zip(seeds, trained_followers(protocol, seeds), strict=True)
    }
    return _remembered_batch(
        "authors-flock",
        protocol,
        seeds,
        lambda todo: train_flock(protocol, [followers[s] for s in todo], todo),
    )


def trained_mazes(protocol: AuthorsProtocol, seeds: Sequence[int]) -> list[TrainedAuthors]:
    """The maze birds trained under ``protocol``, one a seed."""
    return _remembered_batch(
        "authors-maze", protocol, seeds, lambda todo: train_maze(protocol, todo)
    )


def _follow_job(protocol: AuthorsProtocol, seeds: list[int]) -> list[dict[str, Any]]:
    trained = trained_followers(protocol, seeds)
    weights = {
        "q": [t.weights for t in trained],
        "q_published": [published_weights("follow")] * len(seeds),
        "rules": None,
    }
    out: list[dict[str, Any]] = [{"trained": t} for t in trained]
    for name in POLICIES:
        tracks = evaluate_follow(
            protocol, "rules" if name == "rules" else "q", seeds, weights[name]
        )
        for row, track in zip(out, tracks, strict=True):
            row[name] = (
                track.metrics(protocol.follow_metrics),
                track.metrics(FollowMetricsConfig()),
            )
    return out


def _flock_train_job(protocol: AuthorsProtocol, seeds: list[int]) -> list[tuple[Any, Any]]:
    return list(
        zip(trained_followers(protocol, seeds), trained_flockers(protocol, seeds), strict=True)
    )


def _flock_eval_job(
    protocol: AuthorsProtocol,
    size: str,
    name: str,
    seeds: list[int],
    followers: list[Mapping[str, float]],
    weights: list[Mapping[str, float]] | None,
) -> list[tuple[Metrics, Metrics]]:
    policy = "rules" if name == "rules" else "q"
    tracks = evaluate_flock(protocol, size, policy, followers, seeds, weights)
    return [
        (t.metrics(protocol.flock_metrics), t.metrics(FlockMetricsDefinition())) for t in tracks
    ]


def _maze_eval_job(
    protocol: AuthorsProtocol,
    maze: str,
    name: str,
    seeds: list[int],
    weights: list[Mapping[str, float]] | None,
) -> list[Metrics]:
    return evaluate_maze(protocol, maze, "rules" if name == "rules" else "q", seeds, weights)


def _summaries(per_seed: Sequence[Metrics], names: Sequence[str]) -> dict[str, Summary]:
    return {m: summarize([run[m] for run in per_seed]) for m in names}


def _verdicts(
    summaries: Mapping[str, Mapping[str, Summary]], paper: Mapping[str, Mapping[str, float]]
) -> dict[str, dict[str, dict[str, Any]]]:
    """For each policy and each metric the paper gives: the paper's value, the 95%
    interval one more of our runs would fall in, and whether the paper's lies in it."""
    from boidlab.metrics.stats import prediction_interval

    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, by_metric in summaries.items():
        side = paper.get("rules" if name == "rules" else "q", {})
        out[name] = {
            m: {
                "paper": value,
                "prediction_interval": list(prediction_interval(by_metric[m]["per_seed"])),
                "verdict": reproduces(by_metric[m], value),
            }
            for m, value in side.items()
            if m in by_metric
        }
    return out


def _save_weights(folder: Path, task: str, seeds: Sequence[int], trained: Sequence[Any]) -> None:
    for seed, result in zip(seeds, trained, strict=True):
        text = json.dumps(
            {"protocol": "authors", "task": task, "seed": seed, "weights": result.weights},
            indent=2,
        )
        write_text(folder / f"authors_{task}_seed{seed}.json", text + "\n")


def authors_follow(
    protocol: AuthorsProtocol,
    seeds: Sequence[int],
    paper: Mapping[str, Mapping[str, float]],
    weights_folder: Path,
    *,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """The follow experiment under the authors' protocol: ``results.json``'s
    ``"authors"`` object (see the module's text). ``paper``: policy -> metric -> value,
    the figures the verdicts are about."""
    shares = seed_shares(seeds, workers)
    done = [
        row
        for share in run_jobs(
            _follow_job,
            [(protocol, share) for share in shares],
            workers=workers,
            desc="follow: the authors' protocol",
            progress=progress,
        )
        for row in share
    ]
    _save_weights(weights_folder, "follow", seeds, [d["trained"] for d in done])
    policies = {n: _summaries([d[n][0] for d in done], list(FOLLOW_METRICS)) for n in POLICIES}
    theirs = {n: _summaries([d[n][1] for d in done], list(FOLLOW_METRICS)) for n in POLICIES}
    return {
        "policies": policies,
        "boidlab_definitions": {"policies": theirs},
        "reproduces": _verdicts(policies, paper),
        "learning_curve": np.mean([d["trained"].episode_rewards for d in done], axis=0).tolist(),
        "protocol": to_dict(protocol),
    }


def authors_flock(
    protocol: AuthorsProtocol,
    seeds: Sequence[int],
    paper: Mapping[str, Mapping[str, Mapping[str, float]]],
    weights_folder: Path,
    *,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """The flocks of 3 and 16 under the authors' protocol: ``"authors"`` with ``sizes``."""
    shares = seed_shares(seeds, workers)
    trained = [
        pair
        for share in run_jobs(
            _flock_train_job,
            [(protocol, share) for share in shares],
            workers=workers,
            desc="flock: the authors' protocol, training",
            progress=progress,
        )
        for pair in share
    ]
    _save_weights(weights_folder, "flock", seeds, [t[1] for t in trained])
    by_seed = dict(zip(seeds, trained, strict=True))
    published = {"follow": published_weights("follow"), "flock": published_weights("flock")}
    jobs = []
    for size in sorted(FLOCK_BIRDS, key=lambda k: -FLOCK_BIRDS[k]):  # the longest first
        for name in POLICIES:
            for share in shares:
                if name == "q_published":
                    followers = [published["follow"]] * len(share)
                    flockers: list[Any] | None = [published["flock"]] * len(share)
                else:
                    followers = [by_seed[s][0].weights for s in share]
                    flockers = [by_seed[s][1].weights for s in share] if name == "q" else None
                jobs.append((protocol, size, name, share, followers, flockers))
    flown = run_jobs(
        _flock_eval_job,
        jobs,
        workers=workers,
        desc="flock: the authors' protocol, evaluation",
        progress=progress,
    )
    results = {
        (job[1], job[2], s): row
        for job, rows in zip(jobs, flown, strict=True)
        for s, row in zip(job[3], rows, strict=True)
    }
    sizes: dict[str, Any] = {}
    boidlab_sizes: dict[str, Any] = {}
    verdicts: dict[str, Any] = {}
    for size in FLOCK_BIRDS:
        runs = {n: [results[(size, n, s)] for s in seeds] for n in POLICIES}
        sizes[size] = {
            n: _summaries([r[0] for r in rs], list(FLOCK_METRICS)) for n, rs in runs.items()
        }
        boidlab_sizes[size] = {
            n: _summaries([r[1] for r in rs], list(FLOCK_METRICS)) for n, rs in runs.items()
        }
        verdicts[size] = _verdicts(sizes[size], paper.get(size, {}))
    return {
        "sizes": sizes,
        "boidlab_definitions": {"sizes": boidlab_sizes},
        "reproduces": verdicts,
        "birds": {
            size: {"leader": 1, "follower": 1, "flock": k} for size, k in FLOCK_BIRDS.items()
        },
        "learning_curve": np.mean([t[1].episode_rewards for t in trained], axis=0).tolist(),
        "protocol": to_dict(protocol),
    }


def authors_maze(
    protocol: AuthorsProtocol,
    seeds: Sequence[int],
    paper: Mapping[str, Mapping[str, float]],
    weights_folder: Path,
    *,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """The authors' two mazes under their protocol: ``"authors"`` with ``mazes``."""
    shares = seed_shares(seeds, workers)
    trained = [
        t
        for share in run_jobs(
            trained_mazes,
            [(protocol, share) for share in shares],
            workers=workers,
            desc="maze: the authors' protocol, training",
            progress=progress,
        )
        for t in share
    ]
    _save_weights(weights_folder, "maze", seeds, trained)
    by_seed = dict(zip(seeds, trained, strict=True))
    jobs = []
    for m in MAZES:
        for name in POLICIES:
            for share in shares:
                if name == "q":
                    weights: list[Any] | None = [by_seed[s].weights for s in share]
                elif name == "q_published":
                    weights = [published_weights("maze")] * len(share)
                else:
                    weights = None
                jobs.append((protocol, m, name, share, weights))
    flown = run_jobs(
        _maze_eval_job,
        jobs,
        workers=workers,
        desc="maze: the authors' protocol, evaluation",
        progress=progress,
    )
    results = {
        (job[1], job[2], s): row
        for job, rows in zip(jobs, flown, strict=True)
        for s, row in zip(job[3], rows, strict=True)
    }
    mazes = {
        m: {n: _summaries([results[(m, n, s)] for s in seeds], MAZE_METRICS) for n in POLICIES}
        for m in MAZES
    }
    verdicts = {
        m: _verdicts(mazes[m], {k: {"total_reward": v} for k, v in paper[m].items()}) for m in MAZES
    }
    return {
        "mazes": mazes,
        "reproduces": verdicts,
        "learning_curve": np.mean([t.episode_rewards for t in trained], axis=0).tolist(),
        "protocol": to_dict(protocol),
    }
