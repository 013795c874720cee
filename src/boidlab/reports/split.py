"""``boidlab reproduce split``: a flock splitting around an obstacle and merging again."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.core.config import to_dict
from boidlab.io.weights import WeightsFile, save_weights
from boidlab.metrics import catalog
from boidlab.metrics.stats import format_summary, summarize, verdict
from boidlab.tasks.flock import FlockTrainResult
from boidlab.tasks.split import (
    HIGHER_IS_BETTER,
    SPLIT_METRICS,
    SplitConfig,
    evaluate_split,
    make_split_policy,
    split_course,
    split_training_course,
    summarize_split,
    with_learner,
)
from boidlab.training.batch import train_flock_seeds
from boidlab.training.parallel import run_jobs, seed_shares
from boidlab.viz.plots import animate_flock, plot_groups_over_time

SIZES = (16, 64)
LEARNED = (
    "q",
    "q_flock-v4",
    "q_flock-sight-v4",
    "q_flock-sight-v7",
    "q_flock-sight-v8",
    "q_flock-sight-v9",
    "q_flock-sight-v10",
    "q_flock-sight-v11",
    "q_flock-sight-v12",
)
"""The learned flocks: the paper's (flock-walls-v1) and boidlab's (flock-walls-v4, and
flock-sight-v4 and flock-sight-v7 to flock-sight-v12 trained behind a leader that goes
round the obstacles)."""
POLICIES = (*LEARNED, "rules")
LABELS = {
    "q": "learned",
    "q_flock-v4": "learned flock-v4",
    "q_flock-sight-v4": "learned flock-sight-v4",
    "q_flock-sight-v7": "learned flock-sight-v7",
    "q_flock-sight-v8": "learned flock-sight-v8",
    "q_flock-sight-v9": "learned flock-sight-v9",
    "q_flock-sight-v10": "learned flock-sight-v10",
    "q_flock-sight-v11": "learned flock-sight-v11",
    "q_flock-sight-v12": "learned flock-sight-v12",
    "rules": "rules",
}
GIF_EVERY = 5


def split_configs(config: SplitConfig) -> dict[str, SplitConfig]:
    """Each learned flock's configuration: ``config`` (flock-walls-v1), and boidlab's
    learners at its lengths (:func:`boidlab.tasks.split.with_learner`)."""
    return {
        "q": config,
        "q_flock-v4": with_learner(config, "flock-walls-v4"),
        "q_flock-sight-v4": with_learner(config, "flock-sight-v4"),
        "q_flock-sight-v7": with_learner(config, "flock-sight-v7"),
        "q_flock-sight-v8": with_learner(config, "flock-sight-v8"),
        "q_flock-sight-v9": with_learner(config, "flock-sight-v9"),
        "q_flock-sight-v10": with_learner(config, "flock-sight-v10"),
        "q_flock-sight-v11": with_learner(config, "flock-sight-v11"),
        "q_flock-sight-v12": with_learner(config, "flock-sight-v12"),
    }


def _train_share(config: SplitConfig, seeds: list[int]) -> list[FlockTrainResult]:
    """:func:`train_split` for each of ``seeds``, trained as one batch of worlds where
    it can be (:func:`boidlab.training.batch.train_flock_seeds`)."""
    return train_flock_seeds(config.flock, seeds, course=split_training_course(config))


def _eval_job(
    config: SplitConfig, name: str, weights: WeightsFile | None, size: int, seed: int, track: bool
) -> tuple[dict[str, float], np.ndarray, np.ndarray | None]:
    course = split_course(config)
    policy = make_split_policy(name, config, weights)
    episode = evaluate_split(config, policy, size, seed, course=course)
    assert episode.positions is not None and episode.headings is not None
    leader = episode.final.roles == 0
    values = summarize_split(config, episode, leader, course.maze)
    frames = None
    if track:
        pick = slice(0, None, GIF_EVERY)
        frames = np.concatenate(
            [episode.positions[pick], episode.headings[pick][..., None]], axis=-1
        )
    return values, episode.metrics["groups"], frames


def _summary(values: list[float]) -> dict[str, Any]:
    """summarize() over the finite values; never-merged runs count in ``missing``."""
    finite = [v for v in values if math.isfinite(v)]
    out: dict[str, Any] = dict(summarize(finite)) if finite else {"mean": None, "ci95": None}
    out["per_seed"] = [v if math.isfinite(v) else None for v in values]
    out["missing"] = len(values) - len(finite)
    return out


def reproduce_split(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
) -> tuple[dict[str, Any], str]:
    """Train the flocking curriculum in the course over ``seeds``; fly 16 and 64 birds."""
    config = SplitConfig()
    if full:
        config = replace(config, flock=replace(config.flock, episodes=100))
    configs = split_configs(config)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(v, share) for v in LEARNED for share in seed_shares(seeds, workers)]
    shares = run_jobs(
        _train_share,
        [(configs[v], share) for v, share in jobs],
        workers=workers,
        desc="split: training, seeds as batches",
        progress=progress,
    )
    weights: dict[tuple[str, int], WeightsFile] = {}
    (out / "weights").mkdir(exist_ok=True)
    for (v, share), results in zip(jobs, shares, strict=True):
        for s, result in zip(share, results, strict=True):
            weights[(v, s)] = result.weights_file(configs[v].flock, s)
            name = "split" if v == "q" else "split_" + v.removeprefix("q_")
            save_weights(out / "weights" / f"{name}_seed{s}.json", weights[(v, s)])
    keys = [(size, p, s) for size in SIZES for p in POLICIES for s in seeds]
    evaluated = run_jobs(
        _eval_job,
        [
            (
                configs.get(p, config),
                "q" if p in LEARNED else p,
                weights.get((p, s)),
                size,
                s,
                size == 16 and s == seeds[0],
            )
            for size, p, s in keys
        ],
        workers=workers,
        desc="split: evaluation",
        progress=progress,
    )
    per_seed: dict[int, dict[str, list[dict[str, float]]]] = {
        size: {p: [] for p in POLICIES} for size in SIZES
    }
    groups: dict[int, dict[str, list[np.ndarray]]] = {
        size: {p: [] for p in POLICIES} for size in SIZES
    }
    tracks: dict[str, np.ndarray] = {}
    for (size, p, _s), (values, g, frames) in zip(keys, evaluated, strict=True):
        per_seed[size][p].append(values)
        groups[size][p].append(g)
        if frames is not None:
            tracks[p] = frames
    sizes: dict[str, Any] = {}
    for size in SIZES:
        sizes[str(size)] = {}
        for p in POLICIES:
            rows = per_seed[size][p]
            entry = {m: _summary([r[m] for r in rows]) for m in SPLIT_METRICS}
            entry["merged"] = _summary([float(math.isfinite(r["merge_time"])) for r in rows])
            sizes[str(size)][p] = entry
    course = config.course
    ox, _, _ = course.obstacles[0]
    over = (ox - course.start[0]) / config.flock.leader.speed
    results: dict[str, Any] = {
        "experiment": "split",
        "seeds": list(seeds),
        "steps": config.steps,
        "sizes": sizes,
        "settings": {
            "full": full,
            "config": to_dict(config),
            "flock-v4": to_dict(configs["q_flock-v4"].flock),
            "flock-sight-v4": to_dict(configs["q_flock-sight-v4"].flock),
            "flock-sight-v4 training_leader": configs["q_flock-sight-v4"].training_leader,
            "flock-sight-v7": to_dict(configs["q_flock-sight-v7"].flock),
            "flock-sight-v8": to_dict(configs["q_flock-sight-v8"].flock),
            "flock-sight-v9": to_dict(configs["q_flock-sight-v9"].flock),
            "flock-sight-v10": to_dict(configs["q_flock-sight-v10"].flock),
            "flock-sight-v11": to_dict(configs["q_flock-sight-v11"].flock),
            "flock-sight-v12": to_dict(configs["q_flock-sight-v12"].flock),
        },
        "groups_over_time": {
            str(size): {p: np.mean(groups[size][p], axis=0).tolist() for p in POLICIES}
            for size in SIZES
        },
    }
    plot_groups_over_time(
        out / "groups.png",
        {
            f"flock of {size}": {LABELS[p]: np.stack(groups[size][p]) for p in POLICIES}
            for size in SIZES
        },
        marks={"leader over the obstacle": over},
    )
    run_jobs(  # the animations side by side
        animate_flock,
        [
            (
                out / f"split16_{p}.gif",
                frames[..., :2],
                frames[..., 2],
                np.arange(frames.shape[1]) == 0,
                f"{LABELS[p]} flock of 16 (seed {seeds[0]})",
                12,
                course.obstacles,
                None,  # the view follows the flock at one zoom
                1 + GIF_EVERY * np.arange(frames.shape[0]),
            )
            for p, frames in tracks.items()
        ],
        workers=workers,
        desc="split: animations",
        progress=progress,
    )
    return results, split_report(results, out.name)


def _cell(entry: dict[str, Any]) -> str:
    if entry["mean"] is None:
        return "never"
    text = format_summary(entry, ".3g")  # type: ignore[arg-type]
    return text + (f" ({entry['missing']} never)" if entry["missing"] else "")


DESCRIBED = {
    "q": "the learner through `flock-walls-v1` (flock-v1 plus the maze's wall feature), "
    "trained with the flocking curriculum (trio, then crowd) in this course with a wall "
    "penalty; ",
    "q_flock-v4": "boidlab's flock-v4 learner through `flock-walls-v4` (its recipe, the "
    "same wall feature and penalty); ",
    "q_flock-sight-v4": "flock-sight-v4, the same seeing its leader by line of sight (where "
    "the obstacle hides the leader, its two leader features follow the nearest clear "
    "bearing round it), trained behind a leader that plans its way round the obstacle and "
    "flown behind the one that flies over it; ",
    "q_flock-sight-v7": "flock-sight-v7, flock-v7's features and recipe (crash features to "
    "the others moved by the local flow, weights averaged) with the same wall feature and "
    "sight, trained and flown as flock-sight-v4; ",
    "q_flock-sight-v8": "flock-sight-v8, flock-sight-v7 looking all the way round (not only "
    "90 degrees either side of the leader's bearing), seeing less room beside a wall, its "
    "crash penalty at 1.1 crash radii (its crash features still at 1.25); ",
    "q_flock-sight-v9": "flock-sight-v9, flock-sight-v8 turning first away from the walls "
    "it sees (birds either side of the obstacle's axis part to their own sides rather than "
    "cross in front of it), looking also 1 to 4 units ahead (a corner of the obstacle's "
    "rasterised face blocks the line) and taking a way off the face where it is stopped on "
    "it; ",
    "q_flock-sight-v10": "flock-sight-v10, flock-sight-v9 keeping to its own side unless "
    "the other side's way turns more than 10 degrees less, and, within the wall radius, "
    "refusing a way that closes on the wall at more than 10 degrees in its first 4 units; ",
    "q_flock-sight-v11": "flock-sight-v11, flock-sight-v10 with its closeness features "
    "soft at their radius, for flock-v8's recipe (one radius of 1.1 crash radii for its "
    "crash features and penalty); ",
    "q_flock-sight-v12": "flock-sight-v12, flock-sight-v11 with its pull to the leader grown "
    "with the square root of the leader's distance, for flock-v9's recipe (more reward for "
    "alignment and for closing on the leader, a too-close radius of 1.05, a crowd stage of "
    "64); ",
}
"""How the report describes each learned flock (only those the results have: older runs
lack some)."""


def split_report(results: dict[str, Any], folder: str) -> str:
    """The obstacle section of report.md."""
    seeds = results["seeds"]
    cfg = results["settings"]["config"]
    ox, oy, r = cfg["course"]["obstacles"][0]
    lines = [
        "## Splitting around an obstacle and merging again (the paper's Section 6.2)",
        "",
        f"An open field of {cfg['course']['width']:g} x {cfg['course']['height']:g} with a "
        f"round obstacle of radius {r:g} at ({ox:g}, {oy:g}) on the leader's line. The "
        "leader flies straight over it to the goal (a leader higher up), so the flock "
        "meets the obstacle head on and must part to pass it. Birds sense the obstacle as "
        "they sense walls: "
        + "".join(DESCRIBED[p] for p in LEARNED if any(p in by for by in results["sizes"].values()))
        + "the Reynolds flock through the `rules-walls` urge. "
        f"{results['steps']} steps per run, {len(seeds)} seeds, mean [95% interval]. "
        "`merge_time` counts the steps from the moment the last bird is past the obstacle "
        "until the flock is one group for 10 steps, over the runs that merged; "
        "`passage_steps` the steps from the first bird near the obstacle to the last one "
        "past it, over the runs in which every bird got past; `stranded` the birds still "
        "short of it when the run ends.",
        "",
    ]
    for size, by in results["sizes"].items():
        shown = [p for p in POLICIES if p in by]  # older results have no flock-v4
        lines += [
            f"### Flock of {size}",
            "",
            "| metric | " + " | ".join(LABELS[p] for p in shown) + " | winner (learned, rules) |",
            "|---|" + "---|" * (len(shown) + 1),
        ]
        for m in [*SPLIT_METRICS, "merged"]:
            a, b = by["q"][m], by["rules"][m]
            win = "-"
            judged = m in catalog.SPLIT and catalog.SPLIT[m].better != "none"
            if a["mean"] is not None and b["mean"] is not None and judged:
                win = {"a": "learned", "b": "rules", "tie": "tie", "few": "-"}[
                    verdict(a, b, HIGHER_IS_BETTER[m])
                ]
            cells = " | ".join(_cell(by[p][m]) for p in shown)
            lines.append(f"| {catalog.label(m, catalog.SPLIT)} | {cells} | {win} |")
        said = [
            f"{LABELS[p]}, split in {_frac(by[p]['split'])} runs and merged again within "
            f"the run in {_frac(by[p]['merged'])}"
            for p in shown
        ]
        lines += [
            "",
            f"Flock of {size}: " + "; ".join(said) + ". `inside_obstacle` counts bird-steps "
            "inside the obstacle.",
            "",
        ]
    lines += [
        f"![groups over time]({folder}/groups.png)",
        "",
        " ".join(
            f"![{LABELS[p]} flock of 16]({folder}/split16_{p}.gif)"
            for p in POLICIES
            if p in results["sizes"]["16"]
        ),
        "",
    ]
    return "\n".join(lines)


def _frac(entry: dict[str, Any]) -> str:
    values = [v for v in entry["per_seed"] if v is not None]
    return f"{int(sum(values))} of {len(entry['per_seed'])}"
