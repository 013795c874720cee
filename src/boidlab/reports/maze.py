"""``boidlab reproduce maze``: the paper's Figure 8 (total reward through a maze) and Figure 10."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.authors.mazes import box_corners
from boidlab.authors.protocol import AuthorsProtocol
from boidlab.authors.reference import reference_data
from boidlab.authors.rewards import total_maze_reward
from boidlab.core.config import to_dict
from boidlab.io.weights import WeightsFile
from boidlab.mazes import builtin_maze
from boidlab.metrics import catalog
from boidlab.metrics.maze import HIGHER_IS_BETTER, MAZE_METRICS
from boidlab.metrics.stats import format_summary, summarize, verdict
from boidlab.reports import comparison
from boidlab.tasks.follow import TrainResult
from boidlab.tasks.maze import (
    FOLLOWER,
    LEADER,
    MazeConfig,
    evaluate_maze_runs,
    leader_path,
    make_maze_policy,
    summarize_maze_run,
    train_maze,
)
from boidlab.training.batch import train_maze_seeds
from boidlab.training.parallel import run_jobs, seed_shares, train_feature_sets
from boidlab.viz.plots import plot_mazes

LEARNED = MazeConfig.features
MAZES = ("train", "test")
POLICIES = ("q", "rules", "rules-walls", "random")

PAPER: dict[str, dict[str, float]] = {
    maze: {p: v["total_reward"] for p, v in by.items()}
    for maze, by in catalog.PAPER["maze"].items()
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
"""``--full``, the paper's schedule: 100 trials of 1200 steps on the train maze, 20 runs
on each maze."""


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
) -> list[tuple[dict[str, float], dict[str, float], np.ndarray | None]]:
    """Each seed's mean metrics over its ``runs`` runs of ``policy_name`` (``weights``:
    each seed's) on ``maze_name``, every run of every seed as one batch of worlds, and
    the same runs measured by the authors' definition (their reward summed, their box
    test against these walls); with ``record``, the first seed's first run's positions
    too."""
    maze = builtin_maze(maze_name)
    runs_of = [(s, run) for s in seeds for run in range(runs)]
    policies = [
        make_maze_policy(policy_name, config, weights=w) for w in weights for _ in range(runs)
    ]
    episodes = evaluate_maze_runs(config, maze, policies, runs_of, record=True)
    protocol, box = AuthorsProtocol(), float(reference_data()["mazes"]["box"])
    out = []
    for k in range(len(seeds)):
        totals: dict[str, list[float]] = {m: [] for m in MAZE_METRICS}
        theirs = []
        for episode in episodes[k * runs : (k + 1) * runs]:
            for name, value in summarize_maze_run(config, episode).items():
                totals[name].append(value)
            assert episode.positions is not None and episode.start is not None
            track = np.concatenate([episode.start.positions[None], episode.positions])
            clear = ~maze.is_wall(box_corners(track[1:, FOLLOWER], box)).any(axis=-1)
            theirs.append(total_maze_reward(track[:, FOLLOWER], track[:, LEADER], clear, protocol))
        out.append(
            (
                {m: float(np.mean(v)) for m, v in totals.items()},
                {"total_reward": float(np.mean(theirs))},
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
    protocols: tuple[str, ...] = ("boidlab", "authors"),
    authors: AuthorsProtocol | None = None,
) -> tuple[dict[str, Any], str]:
    """Mazes under each of ``protocols``: boidlab's (train on its train maze over
    ``seeds``, evaluate on both, write figures) and the authors' (their two mazes,
    :mod:`boidlab.authors`)."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"experiment": "maze", "seeds": list(seeds), "paper": PAPER}
    if "boidlab" in protocols:
        results.update(_boidlab_maze(out, seeds, full, workers, progress))
    if "authors" in protocols:
        from boidlab.authors.reproduce import authors_maze

        results["authors"] = authors_maze(
            authors or AuthorsProtocol(),
            seeds,
            PAPER,
            out / "weights",
            workers=workers,
            progress=progress,
        )
    return results, maze_report(results, out.name)


def _boidlab_maze(
    out: Path, seeds: list[int], full: bool, workers: int, progress: bool
) -> dict[str, Any]:
    """boidlab's protocol: the results' keys ``steps``, ``runs_per_seed``, ``mazes``,
    ``settings`` and ``learning_curve``, and the figure."""
    scale = FULL_SCALE if full else DEFAULT_SCALE
    base = MazeConfig(episodes=scale.episodes, steps=scale.steps)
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
    measured: dict[str, dict[str, list[dict[str, float]]]] = {
        m: {p: [] for p in POLICIES} for m in MAZES
    }
    tracks: dict[str, dict[str, np.ndarray]] = {m: {} for m in MAZES}
    for (m, p, s), (totals, theirs, positions) in zip(keys, evaluated, strict=True):
        per_seed[m][p].append(totals)
        measured[m][p].append(theirs)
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
    panels = []
    for m in MAZES:
        maze = builtin_maze(m)
        panels.append(
            (
                f"{m} maze: plan and runs (seed {seeds[0]}, {scale.steps} steps: "
                "runs may end before the leader reaches G)",
                maze,
                leader_path(base, maze).waypoints,
                tracks[m],
            )
        )
    plot_mazes(out / "mazes.png", panels)
    return {
        "steps": scale.steps,
        "runs_per_seed": scale.runs_per_seed,
        "mazes": mazes,
        "authors_definitions": {
            "mazes": {
                m: {
                    p: {"total_reward": summarize([r["total_reward"] for r in rs])}
                    for p, rs in by.items()
                }
                for m, by in measured.items()
            }
        },
        "settings": {"full": full, "learned_features": LEARNED, "config": to_dict(base)},
        "learning_curve": {LEARNED: curves[LEARNED].mean(axis=0).tolist()},
    }


def maze_report(results: dict[str, Any], folder: str) -> str:
    """The maze section of report.md: the paper beside both protocols, then boidlab's
    protocol in full (whichever protocols ran)."""
    lines = [
        "## Following a leader through a maze (paper Figures 8 and 10)",
        "",
        *_three_way(results),
        "",
    ]
    if "mazes" in results:
        lines += _boidlab_section(results, folder)
    return "\n".join(lines)


def _three_way(results: dict[str, Any]) -> list[str]:
    authors = results.get("authors")
    rows = [
        comparison.Row(
            f"total_reward, {m} maze",
            label,
            PAPER[m][policy],
            authors=comparison.pick(authors, "mazes", m, policy, "total_reward"),
            verdict=comparison.pick(authors, "reproduces", m, policy, "total_reward", "verdict")
            or "-",
            published=comparison.pick(authors, "mazes", m, "q_published", "total_reward")
            if policy == "q"
            else None,
            boidlab=comparison.pick(results, "mazes", m, policy, "total_reward"),
            boidlab_authors=comparison.pick(
                results, "authors_definitions", "mazes", m, policy, "total_reward"
            ),
            spec=".4g",
        )
        for m in MAZES
        for policy, label in (("q", "learned"), ("rules", "rules"))
    ]
    text = [
        f"Mean [95% interval] over {len(results['seeds'])} seeds of each seed's mean over "
        "its runs. " + comparison.LEGEND,
        "",
        *comparison.table(rows),
        "",
        "The authors' mazes are maps of whole pixels; a bird is a 20-pixel box, its walls "
        "do not stop it, and each step its box touches a wall or leaves the map costs "
        "-1000 in place of the rest of the reward. Their leader flies 3 pixels a step of "
        "a uniform cost search over pixels. Their rule-based maze bird never steers: it "
        "flies on with the random velocity it starts with, which is why it ends some "
        "hundreds of thousands below zero, not because any rules are clever or not. "
        "boidlab's mazes are its own (walls stop a bird, and `rules` there follows the "
        "leader). The authors' learned maze bird senses walls through one feature, "
        "`very_nearby`, which their code looks up with float positions in a map of whole "
        "pixels, so that it reads 1 almost everywhere (`authors.float_wall_lookup`).",
    ]
    if authors is not None:
        walls = {m: comparison.pick(authors, "mazes", m, "q", "wall_steps")["mean"] for m in MAZES}
        text += [
            "",
            "Trained by their schedule here, the learned bird's box touches a wall on "
            f"{walls['train']:.0f} and {walls['test']:.0f} of "
            f"{authors['protocol']['maze_steps']} steps a run (train and test maze, mean "
            "over seeds); the paper's -3792 leaves room for about four.",
        ]
    return text


def _boidlab_section(results: dict[str, Any], folder: str) -> list[str]:
    seeds = results["seeds"]
    runs = results["runs_per_seed"]
    lines = [
        "### boidlab's protocol",
        "",
        "The leader plans with uniform cost search and flies its smoothed plan; the "
        f"follower learns on the train maze ({results['settings']['config']['episodes']} "
        f"trials of {results['steps']} steps, features `{LEARNED}`) and is evaluated "
        f"unchanged on both mazes: {runs} runs per seed, {len(seeds)} seeds; mean [95% "
        "interval] over seeds of each seed's mean over its runs. `rules` follows the "
        "leader and knows nothing of walls; `rules-walls` also steers away from walls, "
        "sensing them as the learner does.",
        "",
    ]
    for m in MAZES:
        by = results["mazes"][m]
        lines += [
            f"#### {m.capitalize()} maze",
            "",
            "| metric | paper Q | paper rules | learned | rules | rules-walls | random "
            "| winner (learned vs rules) | winner (paper) | matches |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for k in MAZE_METRICS:
            hib = HIGHER_IS_BETTER[k]
            ours = {"a": "learned", "b": "rules", "tie": "tie", "few": "-"}[
                verdict(by["q"][k], by["rules"][k], hib)
            ]
            if k == "total_reward":
                pq, pr = results["paper"][m]["q"], results["paper"][m]["rules"]
                paper_w = "learned" if pq > pr else "rules"
                head = f"| {catalog.label(k, catalog.MAZE)} | {pq:g} | {pr:g} | "
                tail = f" | {ours} | {paper_w} | {'yes' if ours == paper_w else 'no'} |"
            else:
                head = f"| {catalog.label(k, catalog.MAZE)} | - | - | "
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
            "few": "but fewer than 3 seeds cannot show either better",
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
    return lines
