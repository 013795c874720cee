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
    evaluate_follow_seeds,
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
    weights: list[WeightsFile | None],
    epsilon: float,
    seeds: list[int],
    steps: int,
) -> list[tuple[dict[str, float], np.ndarray | None]]:
    """Each seed's run totals (``weights``: each seed's), all seeds as one batch of
    worlds; the first seed's distance to the leader at every step too."""
    policies = [make_policy(policy_name, config, weights=w, epsilon=epsilon) for w in weights]
    episodes = evaluate_follow_seeds(config, policies, seeds, steps, record=True)
    out: list[tuple[dict[str, float], np.ndarray | None]] = []
    for k, episode in enumerate(episodes):
        gap = None
        if k == 0:
            assert episode.positions is not None
            gap = distances(episode.positions[:, FOLLOWER], episode.positions[:, LEADER])
        out.append((summarize_follow(episode.metrics), gap))
    return out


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
    evaluated = run_jobs(
        _eval_job,
        [
            (
                base,
                name,
                [weights[(fs, s)] if fs else None for s in seeds],
                eps,
                list(seeds),
                scale.eval_steps,
            )
            for name, fs, eps in variants.values()
        ],
        workers=workers,
        desc="follow: evaluation, seeds as one batch",
        progress=progress,
    )
    per_variant: dict[str, list[dict[str, float]]] = {k: [] for k in variants}
    gaps: dict[str, np.ndarray] = {}
    for key, per_seed in zip(variants, evaluated, strict=True):
        per_variant[key] = [totals for totals, _ in per_seed]
        gap = per_seed[0][1]
        assert gap is not None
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
