"""``boidlab reproduce maze``: the paper's Figure 8 (total reward through a maze) and Figure 10."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.core.config import to_dict
from boidlab.experiments.batch_training import train_maze_seeds
from boidlab.experiments.follow import TrainResult
from boidlab.experiments.maze import (
    FOLLOWER,
    LEADER,
    MazeConfig,
    evaluate_maze_runs,
    leader_path,
    make_maze_policy,
    summarize_maze_run,
    train_maze,
)
from boidlab.experiments.parallel import run_jobs, seed_shares, train_feature_sets
from boidlab.experiments.stats import format_summary, summarize, verdict
from boidlab.mazes import builtin_maze
from boidlab.metrics.maze import HIGHER_IS_BETTER, MAZE_METRICS
from boidlab.storage.weights import WeightsFile
from boidlab.viz.plots import plot_mazes

LEARNED = MazeConfig.features
MAZES = ("train", "test")
POLICIES = ("q", "rules", "rules-walls", "random")

PAPER: dict[str, dict[str, float]] = {
    "train": {"q": -3792.56, "rules": -592591.31},
    "test": {"q": -3870.33, "rules": -655115.11},
}
"""Figure 8: total reward averaged over 20 runs."""


@dataclass(frozen=True)
class MazeScale:
    """How big a reproduction is."""

    episodes: int
    steps: int
    runs_per_seed: int


DEFAULT_SCALE = MazeScale(episodes=MazeConfig.episodes, steps=MazeConfig.steps, runs_per_seed=4)
FULL_SCALE = MazeScale(episodes=100, steps=1200, runs_per_seed=20)
"""The paper: 100 trials of 1200 steps on the train maze, 20 runs on each maze."""


def _train_job(config: MazeConfig, seed: int) -> TrainResult:
    return train_maze(config, seed)


def _eval_job(
    config: MazeConfig,
    maze_name: str,
    policy_name: str,
    weights: list[WeightsFile | None],
    seeds: list[int],
    runs: int,
    record: bool,
) -> list[tuple[dict[str, float], np.ndarray | None]]:
    """Each seed's mean metrics over its ``runs`` runs of ``policy_name`` (``weights``:
    each seed's) on ``maze_name``, every run of every seed as one batch of worlds; with
    ``record``, the first seed's first run's positions too."""
    maze = builtin_maze(maze_name)
    runs_of = [(s, run) for s in seeds for run in range(runs)]
    policies = [
        make_maze_policy(policy_name, config, weights=w) for w in weights for _ in range(runs)
    ]
    episodes = evaluate_maze_runs(config, maze, policies, runs_of, record=record)
    out = []
    for k in range(len(seeds)):
        totals: dict[str, list[float]] = {m: [] for m in MAZE_METRICS}
        for episode in episodes[k * runs : (k + 1) * runs]:
            for name, value in summarize_maze_run(config, episode).items():
                totals[name].append(value)
        out.append(
            (
                {m: float(np.mean(v)) for m, v in totals.items()},
                episodes[0].positions if record and k == 0 else None,
            )
        )
    return out


def reproduce_maze(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
) -> tuple[dict[str, Any], str]:
    """Train on the train maze over ``seeds``, evaluate on both mazes, write figures."""
    scale = FULL_SCALE if full else DEFAULT_SCALE
    base = MazeConfig(episodes=scale.episodes, steps=scale.steps)
    out.mkdir(parents=True, exist_ok=True)
    weights, curves = train_feature_sets(
        _train_job,
        base,
        (LEARNED,),
        seeds,
        out / "weights",
        workers=workers,
        progress=progress,
        desc="maze: training",
        train_seeds=train_maze_seeds,
    )
    # Every run of a share of the seeds as one batch of worlds, a job per maze, policy
    # and share.
    shares = seed_shares(seeds, workers)
    keys = [(m, p, share) for m in MAZES for p in POLICIES for share in shares]
    jobs = [
        (
            base,
            m,
            p,
            [weights[(LEARNED, s)] if p == "q" else None for s in share],
            share,
            scale.runs_per_seed,
            share[0] == seeds[0],
        )
        for m, p, share in keys
    ]
    batches = run_jobs(
        _eval_job,
        jobs,
        workers=workers,
        desc="maze: evaluation, runs as batches",
        progress=progress,
    )
    evaluated = [job for batch in batches for job in batch]
    keys = [(m, p, s) for m, p, share in keys for s in share]
    per_seed: dict[str, dict[str, list[dict[str, float]]]] = {
        m: {p: [] for p in POLICIES} for m in MAZES
    }
    tracks: dict[str, dict[str, np.ndarray]] = {m: {} for m in MAZES}
    for (m, p, s), (totals, positions) in zip(keys, evaluated, strict=True):
        per_seed[m][p].append(totals)
        if s == seeds[0]:
            assert positions is not None
            if p == "q":
                tracks[m]["leader"] = positions[:, LEADER]
            if p != "random":
                tracks[m][p if p != "q" else "learned"] = positions[:, FOLLOWER]
    mazes = {
        m: {p: {k: summarize([r[k] for r in rs]) for k in MAZE_METRICS} for p, rs in by.items()}
        for m, by in per_seed.items()
    }
    results: dict[str, Any] = {
        "experiment": "maze",
        "steps": scale.steps,
        "seeds": list(seeds),
        "runs_per_seed": scale.runs_per_seed,
        "mazes": mazes,
        "paper": PAPER,
        "settings": {"full": full, "learned_features": LEARNED, "config": to_dict(base)},
        "learning_curve": {LEARNED: curves[LEARNED].mean(axis=0).tolist()},
    }
    panels = []
    for m in MAZES:
        maze = builtin_maze(m)
        panels.append(
            (
                f"{m} maze: plan and runs (seed {seeds[0]})",
                maze,
                leader_path(base, maze).waypoints,
                tracks[m],
            )
        )
    plot_mazes(out / "mazes.png", panels)
    return results, maze_report(results, out.name)


def maze_report(results: dict[str, Any], folder: str) -> str:
    """The maze section of report.md."""
    seeds = results["seeds"]
    runs = results["runs_per_seed"]
    lines = [
        "## Following a leader through a maze (paper Figures 8 and 10)",
        "",
        "The leader plans with uniform cost search and flies its smoothed plan; the "
        f"follower learns on the train maze ({results['settings']['config']['episodes']} "
        f"trials of {results['steps']} steps, features `{LEARNED}`) and is evaluated "
        f"unchanged on both mazes: {runs} runs per seed, {len(seeds)} seeds; mean [95% "
        "interval] over seeds of each seed's mean over its runs. `rules` follows the "
        "leader and knows nothing of walls (the paper's baseline); `rules-walls` also "
        "steers away from walls, sensing them as the learner does.",
        "",
    ]
    for m in MAZES:
        by = results["mazes"][m]
        lines += [
            f"### {m.capitalize()} maze",
            "",
            "| metric | paper Q | paper rules | learned | rules | rules-walls | random "
            "| winner (learned vs rules) | winner (paper) | matches |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for k in MAZE_METRICS:
            hib = HIGHER_IS_BETTER[k]
            ours = {"a": "learned", "b": "rules", "tie": "tie"}[
                verdict(by["q"][k], by["rules"][k], hib)
            ]
            if k == "total_reward":
                pq, pr = results["paper"][m]["q"], results["paper"][m]["rules"]
                paper_w = "learned" if pq > pr else "rules"
                head = f"| {k} | {pq:g} | {pr:g} | "
                tail = f" | {ours} | {paper_w} | {'yes' if ours == paper_w else 'no'} |"
            else:
                head = f"| {k} | - | - | "
                tail = f" | {ours} | - | - |"
            lines.append(
                head + " | ".join(format_summary(by[p][k], ".4g") for p in POLICIES) + tail
            )
        q, rw = by["q"]["total_reward"], by["rules-walls"]["total_reward"]
        side = "higher" if q["mean"] > rw["mean"] else "lower"
        sure = {
            "a": "and the intervals are apart",
            "b": "and the intervals are apart",
            "tie": "but the 95% intervals overlap, so neither is shown better",
        }[verdict(q, rw, True)]
        lines += [
            "",
            f"Against `rules-walls` on the {m} maze: the learned follower's mean total "
            f"reward is {side} ({q['mean']:.4g} against {rw['mean']:.4g}) {sure}; it "
            f"touches walls {by['q']['wall_touches']['mean']:.2g} times a run against "
            f"{by['rules-walls']['wall_touches']['mean']:.2g}, and holds the ideal "
            f"distance on {by['q']['ideal_distance']['mean']:.0f} steps against "
            f"{by['rules-walls']['ideal_distance']['mean']:.0f}.",
            "",
        ]
    lines += [
        "The maze reward (Section 4.2.3) pays dist / 8 for a step closer or at the same "
        "distance, charges dist / 2 for a step away and only 2 / dist inside the crash "
        "radius, so a follower that rides inside the radius (low `ideal_distance`) scores "
        "better than one that holds the ideal band.",
        "",
        f"![mazes]({folder}/mazes.png)",
        "",
    ]
    return "\n".join(lines)
