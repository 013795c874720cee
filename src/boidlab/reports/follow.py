"""``boidlab reproduce follow``: the paper's Figures 4 and 5, with our numbers beside them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.authors.protocol import AuthorsProtocol
from boidlab.authors.reference import measured_by_their_code
from boidlab.core.config import to_dict
from boidlab.core.geometry import distances
from boidlab.io.weights import WeightsFile
from boidlab.metrics import catalog
from boidlab.metrics.follow import (
    AUTHORS_FOLLOW_METRICS,
    COUNT_METRICS,
    FOLLOW_METRICS,
    HIGHER_IS_BETTER,
    summarize_follow,
)
from boidlab.metrics.stats import format_summary, summarize, verdict
from boidlab.reports import comparison
from boidlab.tasks.follow import (
    FOLLOWER,
    LEADER,
    FollowConfig,
    TrainResult,
    evaluate_follow_seeds,
    make_policy,
    score_follow,
    train_follow,
)
from boidlab.training.batch import train_follow_seeds
from boidlab.training.parallel import run_jobs, train_feature_sets
from boidlab.viz.plots import plot_learning_curves, plot_time_series

FEATURE_SETS = ("follow-v1", "follow-v2")
LEARNED = "follow-v2"
EVAL_STEPS = 5000
EVAL_EPSILON = 0.2

PAPER: dict[str, dict[str, float]] = catalog.PAPER["follow"]["5000 steps"]
"""Figure 5 of the paper (5000 steps, one run), as printed."""

LOGGED = {"q": PAPER["q"], "rules": {**PAPER["rules"], "ideal_distance": 3956}}
"""Figure 5 as the authors' logs record it: the rule follower's ideal distance was
printed 2956, a typo for the logged 3956. Verdicts are about the logged value."""


@dataclass(frozen=True)
class FollowScale:
    """How big a reproduction is."""

    episodes: int
    steps: int
    eval_steps: int = EVAL_STEPS


DEFAULT_SCALE = FollowScale(episodes=FollowConfig.episodes, steps=FollowConfig.steps)
FULL_SCALE = FollowScale(episodes=100, steps=1200)
"""``--full``: longer training, 100 episodes of 1200 steps (the paper gives that schedule
for the maze only, Section 5.2.3; its follow training is 22 of 1000)."""


def _train_job(config: FollowConfig, seed: int) -> TrainResult:
    return train_follow(config, seed)


def _eval_job(
    config: FollowConfig,
    policy_name: str,
    weights: list[WeightsFile | None],
    epsilon: float,
    seeds: list[int],
    steps: int,
) -> list[tuple[dict[str, float], dict[str, float], np.ndarray | None]]:
    """Each seed's run totals (``weights``: each seed's), all seeds as one batch of
    worlds, and the same runs measured by the authors' definitions; the first seed's
    distance to the leader at every step too."""
    policies = [make_policy(policy_name, config, weights=w, epsilon=epsilon) for w in weights]
    episodes = evaluate_follow_seeds(config, policies, seeds, steps, record=True)
    out: list[tuple[dict[str, float], dict[str, float], np.ndarray | None]] = []
    for k, episode in enumerate(episodes):
        gap = None
        if k == 0:
            assert episode.positions is not None
            gap = distances(episode.positions[:, FOLLOWER], episode.positions[:, LEADER])
        out.append(
            (
                summarize_follow(episode.metrics),
                score_follow(episode, AUTHORS_FOLLOW_METRICS),
                gap,
            )
        )
    return out


def reproduce_follow(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
    protocols: tuple[str, ...] = ("boidlab", "authors"),
    authors: AuthorsProtocol | None = None,
) -> tuple[dict[str, Any], str]:
    """Follow the leader under each of ``protocols``: boidlab's (train both feature sets
    over ``seeds``, evaluate, write figures and weights under ``out``) and the authors'
    (``authors``, their protocol's settings: :mod:`boidlab.authors`).

    Returns the results object (the shape of ``results.json``) and the report
    section in Markdown, with figure paths relative to ``out``'s parent.
    """
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"experiment": "follow", "seeds": list(seeds), "paper": PAPER}
    if "boidlab" in protocols:
        results.update(_boidlab_follow(out, seeds, full, workers, progress))
    if "authors" in protocols:
        from boidlab.authors.reproduce import authors_follow

        results["authors"] = authors_follow(
            authors or AuthorsProtocol(),
            seeds,
            LOGGED,
            out / "weights",
            workers=workers,
            progress=progress,
        )
    return results, follow_report(results, out.name)


def _boidlab_follow(
    out: Path, seeds: list[int], full: bool, workers: int, progress: bool
) -> dict[str, Any]:
    """boidlab's protocol: the results' keys ``steps``, ``policies``,
    ``authors_definitions`` and ``settings``, and the figures."""
    scale = FULL_SCALE if full else DEFAULT_SCALE
    base = FollowConfig(episodes=scale.episodes, steps=scale.steps)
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
    gaps: dict[str, np.ndarray] = {}
    policies, theirs = {}, {}
    for key, per_seed in zip(variants, evaluated, strict=True):
        gap = per_seed[0][2]
        assert gap is not None
        gaps[key] = gap
        policies[key] = {m: summarize([run[0][m] for run in per_seed]) for m in FOLLOW_METRICS}
        theirs[key] = {m: summarize([run[1][m] for run in per_seed]) for m in FOLLOW_METRICS}
    plot_learning_curves(
        out / "learning_curves.png",
        {f"learned {name}" if name != LEARNED else "learned": v for name, v in curves.items()},
        title="Follow the leader: learning curves by feature set (paper Figure 4)",
    )
    shown = min(1000, scale.eval_steps)
    names = {"q": "learned", "q_eps0.2": "learned eps 0.2", "rules": "rules", "random": "random"}
    plot_time_series(
        out / "distance.png",
        {names[k]: gaps[k][:shown] for k in ("q", "q_eps0.2", "rules", "random")},
        ylabel="distance to the leader (world units)",
        title=f"Distance to the leader, first {shown} evaluation steps (seed {seeds[0]})",
        band=(base.metrics.ideal_min, base.metrics.ideal_max),
        ylim=(0.0, 4 * base.metrics.ideal_max),
    )
    return {
        "steps": scale.eval_steps,
        "policies": policies,
        "authors_definitions": {"policies": theirs},
        "settings": {
            "full": full,
            "learned_features": LEARNED,
            "eval_epsilon": EVAL_EPSILON,
            "config": to_dict(base),
        },
    }


def _winner(a_value: float, b_value: float, higher_is_better: bool) -> str:
    if a_value == b_value:
        return "tie"
    return "learned" if (a_value > b_value) == higher_is_better else "rules"


def follow_report(results: dict[str, Any], folder: str) -> str:
    """The follow section of report.md: the paper beside both protocols, then boidlab's
    protocol in full (whichever protocols ran)."""
    lines = ["## Follow the leader (paper Figures 4 and 5)", "", *_three_way(results), ""]
    if "policies" in results:
        lines += _boidlab_section(results, folder)
    return "\n".join(lines)


def _three_way(results: dict[str, Any]) -> list[str]:
    authors, ours = results.get("authors"), results.get("policies")
    theirs = comparison.pick(results, "authors_definitions", "policies")
    measured = measured_by_their_code()["follow"]
    rows = []
    for metric in ("good_follows", "ideal_distance", "crashes", "alignment"):
        for policy, label, boidlab_bird in (("q", "learned", "q"), ("rules", "rules", "rules")):
            typo = policy == "rules" and metric == "ideal_distance"
            rows.append(
                comparison.Row(
                    catalog.label(metric, catalog.FOLLOW),
                    label,
                    PAPER[policy][metric],
                    mark="¹" if typo else "",
                    authors=comparison.pick(authors, "policies", policy, metric),
                    verdict=comparison.pick(authors, "reproduces", policy, metric, "verdict")
                    or "-",
                    published=comparison.pick(authors, "policies", "q_published", metric)
                    if policy == "q"
                    else None,
                    measured=measured[policy][metric],
                    boidlab=comparison.pick(ours, boidlab_bird, metric),
                    boidlab_authors=comparison.pick(
                        theirs, "q_eps0.2" if policy == "q" else "rules", metric
                    ),
                    spec=".1f" if metric == "alignment" else ".0f",
                )
            )
    n = len(results["seeds"])
    text = [
        f"Mean [95% interval] over {n} seeds, each a run of 5000 steps. " + comparison.LEGEND,
        "",
        *comparison.table(rows),
        "",
        "¹ Printed 2956 in the paper; the authors' logs record 3956, and the verdict is "
        "about 3956.",
        "",
        "The authors measured a good follow as a step that did not end farther from the "
        "leader, the band as (28, 40], and the follower in their runs explored at 0.2. "
        "Their shipped metric adds 90 degrees to the learned follower's heading, which "
        "gives an alignment near 61; the paper's 24.1 is what it gives without that, so "
        "the protocol leaves it off (`--set authors.follow_alignment_plus_90=true` "
        "turns it on). Their leader turns 90 degrees a step within 10 units of an edge, "
        "and now and then it stays caught there, turning on the spot for thousands of "
        "steps; a seed where that happens has several times the crashes of the others.",
    ]
    if authors is not None:
        curve = authors["learning_curve"]
        text += [
            "",
            f"Under the authors' protocol the follower trains {len(curve)} episodes of "
            f"{authors['protocol']['follow_steps']} steps on a leader circling at speed "
            f"{authors['protocol']['circle_speed']:g} (total reward per episode, mean "
            f"over seeds: first {curve[0]:.0f}, last {curve[-1]:.0f}).",
        ]
    return text


def _boidlab_section(results: dict[str, Any], folder: str) -> list[str]:
    pol = results["policies"]
    seeds = results["seeds"]
    lines = [
        "### boidlab's protocol",
        "",
        f"One learner follows a leader on a smooth random path for {results['steps']} steps; "
        f"mean and 95% interval over {len(seeds)} seeds ({', '.join(map(str, seeds))}). "
        f"Learned = linear Q with `{LEARNED}` features, greedy (epsilon 0) unless marked. "
        "The paper's runs explored at 0.2: `learned eps 0.2` is the like-for-like column. "
        "The winner columns compare directions only: the paper's single runs have no "
        "interval.",
        "",
        "| metric | paper learned | paper rules | learned | learned eps 0.2 "
        "| learned follow-v1 | rules | random | winner (ours) | winner (paper) "
        "| same winner |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for metric in FOLLOW_METRICS:
        name = catalog.label(metric, catalog.FOLLOW)
        count = metric in COUNT_METRICS
        hib = HIGHER_IS_BETTER[metric]
        ours = verdict(pol["q"][metric], pol["rules"][metric], hib)
        ours_name = {
            "a": "learned",
            "b": "rules",
            "tie": "tie (intervals overlap)",
            "few": "-",
        }[ours]
        paper_q = LOGGED["q"].get(metric)
        paper_r = LOGGED["rules"].get(metric)
        if paper_q is None or paper_r is None or ours == "few":
            paper_name, match = "-", "-"
        else:
            paper_name = _winner(paper_q, paper_r, hib)
            match = "yes" if ours_name == paper_name else "no"
        pq = "-" if paper_q is None else f"{PAPER['q'][metric]:g}"
        pr = "-" if paper_r is None else f"{PAPER['rules'][metric]:g}"
        if metric == "ideal_distance":
            pr += " (logged 3956)"
        cells = [
            format_summary(pol[k][metric], ".0f" if count else ".1f")
            for k in ("q", "q_eps0.2", "q_follow-v1", "rules", "random")
        ]
        lines.append(
            f"| {name} | {pq} | {pr} | " + " | ".join(cells) + f" | {ours_name} | "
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
    return lines
