"""``boidlab reproduce follow``: the paper's Figures 4 and 5, with our numbers beside them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.core.config import to_dict
from boidlab.core.geometry import distances
from boidlab.experiments.batch_training import train_follow_seeds
from boidlab.experiments.follow import (
    FOLLOWER,
    LEADER,
    FollowConfig,
    TrainResult,
    evaluate_follow,
    make_policy,
    train_follow,
)
from boidlab.experiments.parallel import run_jobs, train_feature_sets
from boidlab.experiments.stats import format_summary, summarize, verdict
from boidlab.metrics.follow import (
    COUNT_METRICS,
    FOLLOW_METRICS,
    HIGHER_IS_BETTER,
    summarize_follow,
)
from boidlab.storage.weights import WeightsFile
from boidlab.viz.plots import plot_learning_curves, plot_time_series

FEATURE_SETS = ("follow-v1", "follow-v2")
LEARNED = "follow-v2"
EVAL_STEPS = 5000
EVAL_EPSILON = 0.2

PAPER: dict[str, dict[str, float]] = {
    "q": {
        "good_follows": 2539,
        "ideal_distance": 4773,
        "crashes": 134,
        "alignment": 24.1,
    },
    "rules": {
        "good_follows": 2695,
        "ideal_distance": 2956,
        "crashes": 68,
        "alignment": 25.9,
    },
}
"""Figure 5 of the paper (5000 steps, one run)."""


@dataclass(frozen=True)
class FollowScale:
    """How big a reproduction is."""

    episodes: int
    steps: int
    eval_steps: int = EVAL_STEPS


DEFAULT_SCALE = FollowScale(episodes=FollowConfig.episodes, steps=FollowConfig.steps)
FULL_SCALE = FollowScale(episodes=100, steps=1200)
"""The paper's training scale (100 trials of 1200 steps, Section 5.2.3)."""


def _train_job(config: FollowConfig, seed: int) -> TrainResult:
    return train_follow(config, seed)


def _eval_job(
    config: FollowConfig,
    policy_name: str,
    weights: WeightsFile | None,
    epsilon: float,
    seed: int,
    steps: int,
) -> tuple[dict[str, float], np.ndarray]:
    policy = make_policy(policy_name, config, weights=weights, epsilon=epsilon)
    episode = evaluate_follow(config, policy, seed, steps, record=True)
    assert episode.positions is not None
    gap = distances(episode.positions[:, FOLLOWER], episode.positions[:, LEADER])
    return summarize_follow(episode.metrics), gap


def reproduce_follow(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
) -> tuple[dict[str, Any], str]:
    """Train both feature sets over ``seeds``, evaluate, write figures and weights under ``out``.

    Returns the results object (the shape of ``results.json``) and the report
    section in Markdown, with figure paths relative to ``out``'s parent.
    """
    scale = FULL_SCALE if full else DEFAULT_SCALE
    base = FollowConfig(episodes=scale.episodes, steps=scale.steps)
    out.mkdir(parents=True, exist_ok=True)

    weights, curves = train_feature_sets(
        _train_job,
        base,
        FEATURE_SETS,
        seeds,
        out / "weights",
        workers=workers,
        progress=progress,
        desc="follow: training",
        train_seeds=train_follow_seeds,
    )

    variants: dict[str, tuple[str, str | None, float]] = {
        "q": ("q", LEARNED, 0.0),
        "q_eps0.2": ("q", LEARNED, EVAL_EPSILON),
        "q_follow-v1": ("q", "follow-v1", 0.0),
        "rules": ("rules", None, 0.0),
        "random": ("random", None, 0.0),
    }
    eval_jobs = [
        (base, name, weights[(fs, s)] if fs else None, eps, s, scale.eval_steps)
        for key, (name, fs, eps) in variants.items()
        for s in seeds
    ]
    evaluated = run_jobs(
        _eval_job, eval_jobs, workers=workers, desc="follow: evaluation", progress=progress
    )
    per_variant: dict[str, list[dict[str, float]]] = {k: [] for k in variants}
    gaps: dict[str, np.ndarray] = {}
    for job, (key, _), (totals, gap) in zip(
        eval_jobs, [(k, s) for k in variants for s in seeds], evaluated, strict=True
    ):
        per_variant[key].append(totals)
        if job[4] == seeds[0]:
            gaps[key] = gap
    policies = {
        key: {m: summarize([run[m] for run in runs]) for m in FOLLOW_METRICS}
        for key, runs in per_variant.items()
    }
    results: dict[str, Any] = {
        "experiment": "follow",
        "steps": scale.eval_steps,
        "seeds": list(seeds),
        "policies": policies,
        "paper": PAPER,
        "settings": {
            "full": full,
            "learned_features": LEARNED,
            "eval_epsilon": EVAL_EPSILON,
            "config": to_dict(base),
        },
    }
    plot_learning_curves(
        out / "learning_curves.png",
        curves,
        title="Follow the leader: learning curves by feature set (paper Figure 4)",
    )
    shown = min(1000, scale.eval_steps)
    plot_time_series(
        out / "distance.png",
        {k: gaps[k][:shown] for k in ("q", "q_eps0.2", "rules", "random")},
        ylabel="distance to the leader",
        title=f"Distance to the leader, first {shown} evaluation steps (seed {seeds[0]})",
        band=(base.metrics.ideal_min, base.metrics.ideal_max),
        ylim=(0.0, 4 * base.metrics.ideal_max),
    )
    return results, follow_report(results, out.name)


def _winner(a_value: float, b_value: float, higher_is_better: bool) -> str:
    if a_value == b_value:
        return "tie"
    return "learned" if (a_value > b_value) == higher_is_better else "rules"


def follow_report(results: dict[str, Any], folder: str) -> str:
    """The follow section of report.md."""
    pol = results["policies"]
    seeds = results["seeds"]
    lines = [
        "## Follow the leader (paper Figures 4 and 5)",
        "",
        f"One learner follows a leader on a smooth random path for {results['steps']} steps; "
        f"mean and 95% interval over {len(seeds)} seeds ({', '.join(map(str, seeds))}). "
        f"Learned = linear Q with `{LEARNED}` features, greedy (epsilon 0) unless marked.",
        "",
        "| metric | paper learned | paper rules | learned | learned eps 0.2 "
        "| learned follow-v1 | rules | random | winner (ours) | winner (paper) | matches |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for metric in FOLLOW_METRICS:
        count = metric in COUNT_METRICS
        hib = HIGHER_IS_BETTER[metric]
        ours = verdict(pol["q"][metric], pol["rules"][metric], hib)
        ours_name = {"a": "learned", "b": "rules", "tie": "tie (intervals overlap)"}[ours]
        paper_q = PAPER["q"].get(metric)
        paper_r = PAPER["rules"].get(metric)
        if paper_q is None or paper_r is None:
            paper_name, match = "-", "-"
            pq = pr = "-"
        else:
            paper_name = _winner(paper_q, paper_r, hib)
            match = "yes" if ours_name == paper_name else "no"
            pq, pr = f"{paper_q:g}", f"{paper_r:g}"
        cells = [
            format_summary(pol[k][metric], ".0f" if count else ".1f")
            for k in ("q", "q_eps0.2", "q_follow-v1", "rules", "random")
        ]
        lines.append(
            f"| {metric} | {pq} | {pr} | " + " | ".join(cells) + f" | {ours_name} | "
            f"{paper_name} | {match} |"
        )
    lines += [
        "",
        "`good_follows`: steps that ended closer to the leader; `ideal_distance`: steps "
        "ending 28 to 40 units from it; `crashes`: steps ending closer than 28; "
        "`alignment`: mean of equation (8), which folds west onto east (equation 3); "
        "`alignment_circular`: mean of the true smallest angle between the headings.",
        "",
        f"![learning curves]({folder}/learning_curves.png)",
        "",
        "Learning curves: total reward per training episode, mean over seeds with the "
        "range of the seeds shaded, for both feature sets (the paper's Figure 4).",
        "",
        f"![distance to the leader]({folder}/distance.png)",
        "",
        "Distance to the leader over the first evaluation steps of one seed; the ideal "
        "band is shaded (a random follower soon leaves the frame).",
        "",
    ]
    return "\n".join(lines)
