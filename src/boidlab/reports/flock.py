"""``boidlab reproduce flock``: the paper's Figures 6 and 7, and larger flocks beyond them."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.authors.protocol import AuthorsProtocol
from boidlab.authors.reference import measured_by_their_code
from boidlab.core.config import to_dict
from boidlab.io.weights import WeightsFile
from boidlab.metrics import catalog
from boidlab.metrics.flock import (
    AUTHORS_FLOCK_METRICS,
    FLOCK_METRICS,
    HIGHER_IS_BETTER,
    flock_metrics_over,
)
from boidlab.metrics.stats import format_summary, summarize, verdict
from boidlab.reports import comparison
from boidlab.sim.loop import fly_batch
from boidlab.sim.seeding import Purpose, episode_streams
from boidlab.tasks.flock import (
    FlockConfig,
    FlockTrainResult,
    averaged_twins,
    evaluate_seeds,
    flock_roles,
    flock_setup,
    flock_v3_like,
    flock_v4_like,
    flock_v5_like,
    flock_v6_like,
    flock_v7_like,
    flock_v8_like,
    flock_v9_like,
    follower_from_weights,
    make_flock_policy,
    train_flock,
)
from boidlab.tasks.follow import FollowConfig
from boidlab.training.batch import train_flock_seeds
from boidlab.training.parallel import run_jobs, train_variants
from boidlab.viz.plots import (
    animate_flock,
    plot_learning_curves,
    plot_metric_panels,
    plot_snapshots,
)

LEARNED = "flock-v1"
PAPER_LITERAL = "flock-v1-paper"
EVAL_EPSILON = 0.2
PAPER_SIZES = (3, 16)
SNAPSHOT_STEP = 500
GIF_SIZE = 16
GIF_STEPS = 600
GIF_EVERY = 5
SETTLE_STEP = 100
"""The step from which the report's second set of means starts: the start packs the
flock close, and the first steps are its opening out."""
SETTLED_METRICS = ("cohesion", "separation", "polarization", "alignment_circular")
START_STEPS = 200
START_VARIANTS = ("q", "q_flock-v6", "q_flock-v7", "q_flock-v8", "q_flock-v9", "rules")
"""Drawn in the figure of the first steps (``start.png``)."""

PAPER: dict[str, dict[str, dict[str, float]]] = catalog.PAPER["flock"]
"""Figures 6 (flock of 3) and 7 (flock of 16) of the paper."""

VARIANTS: dict[str, tuple[str, str | None, float]] = {
    "q": ("q", LEARNED, 0.0),
    "q_eps0.2": ("q", LEARNED, EVAL_EPSILON),
    "q_flock-v2": ("q", "flock-v2", 0.0),
    "q_flock-v3": ("q", "flock-v3", 0.0),
    "q_flock-v4": ("q", "flock-v4", 0.0),
    "q_flock-v5": ("q", "flock-v5", 0.0),
    "q_flock-v6": ("q", "flock-v6", 0.0),
    "q_flock-v7": ("q", "flock-v7", 0.0),
    "q_flock-v8": ("q", "flock-v8", 0.0),
    "q_flock-v9": ("q", "flock-v9", 0.0),
    "q_paper": ("q", PAPER_LITERAL, 0.0),
    "rules": ("rules", None, 0.0),
    "random": ("random", None, 0.0),
}
"""What is evaluated: name -> (policy, trained configuration of its weights, epsilon)."""

LABELS = {
    "q": "learned",
    "q_eps0.2": "learned eps 0.2",
    "q_flock-v2": "learned flock-v2",
    "q_flock-v3": "learned flock-v3",
    "q_flock-v4": "learned flock-v4",
    "q_flock-v5": "learned flock-v5",
    "q_flock-v6": "learned flock-v6",
    "q_flock-v7": "learned flock-v7",
    "q_flock-v8": "learned flock-v8",
    "q_flock-v9": "learned flock-v9",
    "q_paper": "learned, the text read literally",
    "rules": "rules",
    "random": "random",
}


def paper_literal(config: FlockConfig) -> FlockConfig:
    """``config`` as the text of Section 4.2 reads: the rewards summed, the too-close
    radius the crash radius, no crowd stage after the trio. (The authors' code did not
    sum them: a crash replaced the other terms, as boidlab's default does.)"""
    return replace(
        config,
        crowd_episodes=0,
        world=replace(config.world, too_close_factor=1.0),
        reward=replace(config.reward, combine="sum"),
    )


def trained_configs(base: FlockConfig) -> dict[str, FlockConfig]:
    """What the reproduction trains: flock-v1 and flock-v2 with boidlab's defaults,
    flock-v3 to flock-v9 with their own recipe (at the base's lengths), and flock-v1 exactly
    as the paper writes it."""
    return {
        LEARNED: replace(base, features=LEARNED),
        "flock-v2": replace(base, features="flock-v2"),
        "flock-v3": flock_v3_like(base),
        "flock-v4": flock_v4_like(base),
        "flock-v5": flock_v5_like(base),
        "flock-v6": flock_v6_like(base),
        "flock-v7": flock_v7_like(base),
        "flock-v8": flock_v8_like(base),
        "flock-v9": flock_v9_like(base),
        PAPER_LITERAL: paper_literal(replace(base, features=LEARNED)),
    }


@dataclass(frozen=True)
class FlockScale:
    """How big a reproduction is: training, and evaluation steps per flock size."""

    episodes: int
    steps: int
    eval_steps: tuple[tuple[int, int], ...]
    crowd_episodes: int = FlockConfig.crowd_episodes
    follow_episodes: int = FollowConfig.episodes

    @property
    def sizes(self) -> tuple[int, ...]:
        """Flock sizes evaluated."""
        return tuple(size for size, _ in self.eval_steps)


DEFAULT_SCALE = FlockScale(
    episodes=FlockConfig.episodes,
    steps=FlockConfig.steps,
    eval_steps=((3, 5000), (16, 5000), (64, 500), (256, 500)),
)
FULL_SCALE = FlockScale(
    episodes=100, steps=1200, eval_steps=((3, 5000), (16, 5000), (64, 5000), (256, 5000))
)


def _train_job(config: FlockConfig, seed: int) -> FlockTrainResult:
    return train_flock(config, seed)


def _batch_job(
    config: FlockConfig,
    variant: str,
    weights: list[WeightsFile] | None,
    trio_weights: list[WeightsFile],
    size: int,
    seeds: list[int],
    steps: int,
    keep_track: bool = False,
) -> list[
    tuple[
        dict[str, float],
        dict[str, float],
        dict[str, np.ndarray],
        list[np.ndarray],
        np.ndarray | None,
        dict[str, float],
    ]
]:
    """``variant`` at ``size`` for each seed (weights: each seed's; in the trio the
    follower inside each seed's ``trio_weights`` beside it), all seeds as one batch of
    worlds, each as :func:`evaluate_flock` flies it alone: per seed the mean of each
    metric, the same run measured by the authors' definitions, the series, for the
    first seed its snapshots (and with ``keep_track``, its animation), and the mean of
    each metric from :data:`SETTLE_STEP` on (empty for a run no longer than that)."""
    name, _, epsilon = VARIANTS[variant]
    if weights is None:
        policies = [make_flock_policy(name, config)] * len(seeds)
    else:
        policies = [make_flock_policy(name, config, weights=w, epsilon=epsilon) for w in weights]
    shot = min(SNAPSHOT_STEP, steps) - 1
    frames = range(0, min(GIF_STEPS, steps), GIF_EVERY) if keep_track else range(0)
    sampled = range(0, steps, AUTHORS_FLOCK_METRICS.stride)
    roles = flock_roles(name, size, follower=size == 3)
    if size == 3:  # the trio: the follower (bird 1) flies too
        setups = [
            flock_setup(
                config,
                policy,
                size,
                episode_streams(seed, Purpose.EVAL, 1)[0],
                follower=follower_from_weights(fw),
            )
            for policy, seed, fw in zip(policies, seeds, trio_weights, strict=True)
        ]
        flown = fly_batch(setups, steps, metrics=True, record=True, scored=False)
        assert flown.positions is not None and flown.headings is not None
        metrics = flown.metrics
        first = (
            [flown.positions[t, 0] for t in (0, shot)],
            [flown.headings[t, 0] for t in (0, shot)],
        )
        track_of = {t: (flown.positions[t, 0], flown.headings[t, 0]) for t in frames}
        picked = flown.positions[list(sampled)], flown.headings[list(sampled)]
    else:
        metrics, recorded = evaluate_seeds(
            config, policies, size, seeds, steps, record_at=(0, shot, *frames, *sampled)
        )
        first = (
            [recorded[t][0][0] for t in (0, shot)],
            [recorded[t][1][0] for t in (0, shot)],
        )
        track_of = {t: (recorded[t][0][0], recorded[t][1][0]) for t in frames}
        picked = (
            np.stack([recorded[t][0] for t in sampled]),
            np.stack([recorded[t][1] for t in sampled]),
        )
    every_sample = replace(AUTHORS_FLOCK_METRICS, stride=1)  # the steps are picked already
    out = []
    for k in range(len(seeds)):
        per_step = {m: metrics[m][k] for m in FLOCK_METRICS}
        totals = {m: float(v.mean()) for m, v in per_step.items()}
        settled = (
            {m: float(v[SETTLE_STEP:].mean()) for m, v in per_step.items()}
            if steps > SETTLE_STEP
            else {}
        )
        theirs = flock_metrics_over(picked[0][:, k], picked[1][:, k], roles, every_sample)
        snaps = [first[0][0], first[1][0], first[0][1], first[1][1]] if k == 0 else []
        track = None
        if keep_track and k == 0:
            track = np.stack(
                [np.concatenate([track_of[t][0], track_of[t][1][:, None]], axis=-1) for t in frames]
            )
        out.append(
            (
                totals,
                {m: float(v.mean()) for m, v in theirs.items()},
                per_step,
                snaps,
                track,
                settled,
            )
        )
    return out


def reproduce_flock(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
    protocols: tuple[str, ...] = ("boidlab", "authors"),
    authors: AuthorsProtocol | None = None,
) -> tuple[dict[str, Any], str]:
    """Flocks under each of ``protocols``: boidlab's (run the curriculum over ``seeds``,
    evaluate every size, write figures and weights) and the authors' (their flocks of 3
    and 16, :mod:`boidlab.authors`)."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"experiment": "flock", "seeds": list(seeds), "paper": PAPER}
    if "boidlab" in protocols:
        results.update(_boidlab_flock(out, seeds, full, workers, progress))
    if "authors" in protocols:
        from boidlab.authors.reproduce import authors_flock

        results["authors"] = authors_flock(
            authors or AuthorsProtocol(),
            seeds,
            PAPER,
            out / "weights",
            workers=workers,
            progress=progress,
        )
    return results, flock_report(results, out.name)


def _boidlab_flock(
    out: Path, seeds: list[int], full: bool, workers: int, progress: bool
) -> dict[str, Any]:
    """boidlab's protocol: the results' keys ``steps``, ``steps_by_size``, ``sizes``,
    ``authors_definitions`` and ``settings``, and the figures."""
    scale = FULL_SCALE if full else DEFAULT_SCALE
    base = FlockConfig(
        episodes=scale.episodes,
        steps=scale.steps,
        crowd_episodes=scale.crowd_episodes,
        follow=replace(FlockConfig.follow, episodes=scale.follow_episodes),
    )
    configs = trained_configs(base)
    weights, curves = train_variants(
        _train_job,
        configs,
        seeds,
        out / "weights",
        workers=workers,
        progress=progress,
        desc="flock: training",
        train_seeds=train_flock_seeds,
        derived={
            name: (source, FlockTrainResult.unaveraged)
            for name, source in averaged_twins(configs).items()
        },
    )

    steps_of = dict(scale.eval_steps)
    # Every variant at every size flies all seeds as one batch of worlds; the largest
    # flocks first, so that the workers finish together.
    batch_keys = [(size, v) for size in sorted(scale.sizes, reverse=True) for v in VARIANTS]
    batched = run_jobs(
        _batch_job,
        [
            (
                configs[VARIANTS[v][1] or LEARNED],
                v,
                [weights[(VARIANTS[v][1], s)] for s in seeds] if VARIANTS[v][1] else None,
                [weights[(LEARNED, s)] for s in seeds] if size == 3 else [],
                size,
                list(seeds),
                steps_of[size],
                size == GIF_SIZE and v == "q",
            )
            for size, v in batch_keys
        ],
        workers=workers,
        desc="flock: evaluation, seeds as one batch",
        progress=progress,
    )
    runs: dict[int, dict[str, list[dict[str, float]]]] = {
        size: {v: [] for v in VARIANTS} for size in scale.sizes
    }
    measured: dict[int, dict[str, list[dict[str, float]]]] = {
        size: {v: [] for v in VARIANTS} for size in scale.sizes
    }
    settled: dict[int, dict[str, list[dict[str, float]]]] = {}  # sizes flown past it
    series: dict[tuple[int, str], dict[str, np.ndarray]] = {}
    snapshots: dict[tuple[int, str], list[np.ndarray]] = {}
    track = None
    done = []
    for (size, variant), per_seed in zip(batch_keys, batched, strict=True):
        done += [((size, variant, s), job) for s, job in zip(seeds, per_seed, strict=True)]
    order = {
        key: k
        for k, key in enumerate(
            (size, v, s) for size in scale.sizes for v in VARIANTS for s in seeds
        )
    }
    done.sort(key=lambda item: order[item[0]])  # sizes, variants and seeds in their order
    for (size, variant, s), (totals, theirs, per_step, snaps, kept, later) in done:
        runs[size][variant].append(totals)
        measured[size][variant].append(theirs)
        if later:
            settled.setdefault(size, {v: [] for v in VARIANTS})[variant].append(later)
        if kept is not None:
            track = kept
        if s == seeds[0]:
            series[(size, variant)] = per_step
            snapshots[(size, variant)] = snaps

    def summaries(by_size: dict[int, dict[str, list[dict[str, float]]]]) -> dict[str, Any]:
        return {
            str(size): {
                v: {m: summarize([r[m] for r in rs]) for m in FLOCK_METRICS}
                for v, rs in by_variant.items()
            }
            for size, by_variant in by_size.items()
        }

    _figures(out, curves, series, snapshots, seeds[0], base.episodes)
    if track is not None:
        animate_flock(
            out / "flock16.gif",
            track[..., :2],
            track[..., 2],
            np.arange(track.shape[1]) == 0,
            title=f"learned flock of {GIF_SIZE} (seed {seeds[0]})",
        )
    return {
        "steps": steps_of[PAPER_SIZES[-1]],
        "steps_by_size": {str(k): v for k, v in scale.eval_steps},
        "sizes": summaries(runs),
        "authors_definitions": {"sizes": summaries(measured)},
        "settled": {"from_step": SETTLE_STEP, "sizes": summaries(settled)},
        "settings": {
            "full": full,
            "learned_features": LEARNED,
            "trained": {name: to_dict(c) for name, c in configs.items()},
            "eval_epsilon": EVAL_EPSILON,
            "config": to_dict(base),
        },
    }


CURVE_LABELS = {
    LEARNED: "learned",
    "flock-v2": "learned flock-v2",
    "flock-v3": "learned flock-v3",
    "flock-v4": "learned flock-v4",
    "flock-v5": "learned flock-v5",
    "flock-v6": "learned flock-v6",
    "flock-v7": "learned flock-v7",
    "flock-v8": "learned flock-v8",
    "flock-v9": "learned flock-v9",
    PAPER_LITERAL: "learned, the text read literally",
}
"""The learning curves' names: the trained configurations as the tables call them."""


def _figures(
    out: Path,
    curves: dict[str, np.ndarray],
    series: dict[tuple[int, str], dict[str, np.ndarray]],
    snapshots: dict[tuple[int, str], list[np.ndarray]],
    seed: int,
    trio_episodes: int = FlockConfig.episodes,
) -> None:
    plot_learning_curves(
        out / "learning_curves.png",
        {CURVE_LABELS.get(k, k): v for k, v in curves.items()},
        title="Flocking: the learner's curves, the trio then the crowd stage",
        ylabel="reward per episode of a learning bird",
        stages={"crowd stage (the text read literally has none)": trio_episodes},
    )
    for size in PAPER_SIZES:
        plot_metric_panels(
            out / f"metrics_{size}.png",
            {
                m: {
                    LABELS[v]: series[(size, v)][m]
                    for v in VARIANTS
                    if v not in ("q_eps0.2", "random")
                }
                for m in ("cohesion", "separation", "alignment", "groups")
            },
            title=f"Flock of {size}: metrics per step (seed {seed}); dashed: the paper's run",
            units={m: catalog.FLOCK[m].unit for m in catalog.FLOCK},
            references={
                m: {LABELS[p]: PAPER[str(size)][p][m] for p in ("q", "rules")}
                for m in ("cohesion", "separation", "alignment")
            },
        )
    opened = sorted({size for size, _ in series if size > 3})
    if opened:
        plot_metric_panels(
            out / "start.png",
            {
                f"polarization, {size} birds": {
                    LABELS[v]: series[(size, v)]["polarization"][:START_STEPS]
                    for v in START_VARIANTS
                }
                for size in opened
            },
            title=f"The first {START_STEPS} steps of each flock (seed {seed})",
        )
    is_leader = {}
    panels = []
    for size in PAPER_SIZES:
        n = snapshots[(size, "q")][0].shape[0]
        is_leader[size] = np.arange(n) == 0
        for v, label in (("q", "learned"), ("rules", "rules")):
            p0, h0, p1, h1 = snapshots[(size, v)]
            panels.append((f"{label}, flock of {size}: start", p0, h0, is_leader[size]))
            panels.append(
                (f"{label}, flock of {size}: step {SNAPSHOT_STEP}", p1, h1, is_leader[size])
            )
    plot_snapshots(out / "snapshots.png", panels, columns=4)


def flock_report(results: dict[str, Any], folder: str) -> str:
    """The flock section of report.md: the paper beside both protocols, then boidlab's
    protocol in full (whichever protocols ran)."""
    lines = ["## Flocking (paper Figures 6 and 7)", "", *_three_way(results), ""]
    if "sizes" in results:
        lines += _boidlab_section(results, folder)
    return "\n".join(lines)


def _three_way(results: dict[str, Any]) -> list[str]:
    authors = results.get("authors")
    measured = measured_by_their_code()["flock"]
    n = len(results["seeds"])
    lines = [
        f"Mean [95% interval] over {n} seeds. " + comparison.LEGEND,
        "",
        "The authors' flock of 3 is the leader, the follower and one flock bird, measured "
        "over the two that are not the leader; their flock of 16 is the leader, the "
        "follower and 15 flock birds (17 birds), measured over the 16 that are not the "
        "leader, every 10th of 5000 steps, separation counting pairs closer than 20. "
        "boidlab's flock of N is N birds, the leader among them, measured over all N at "
        "every step, separation counting pairs closer than 30; in its trio the follower "
        "rides near 30 from the leader, so that pair alone gives the trio's separation, "
        "whatever the third bird does.",
        "",
    ]
    for size in PAPER_SIZES:
        key = str(size)
        rows = []
        for metric in ("cohesion", "separation", "alignment"):
            for policy, label in (("q", "learned"), ("rules", "rules")):
                rows.append(
                    comparison.Row(
                        catalog.label(metric, catalog.FLOCK),
                        label,
                        PAPER[key][policy][metric],
                        authors=comparison.pick(authors, "sizes", key, policy, metric),
                        verdict=comparison.pick(
                            authors, "reproduces", key, policy, metric, "verdict"
                        )
                        or "-",
                        published=comparison.pick(authors, "sizes", key, "q_published", metric)
                        if policy == "q"
                        else None,
                        measured=comparison.pick(measured, key, policy, metric),
                        boidlab=comparison.pick(results, "sizes", key, policy, metric),
                        boidlab_authors=comparison.pick(
                            results,
                            "authors_definitions",
                            "sizes",
                            key,
                            "q_eps0.2" if policy == "q" else "rules",
                            metric,
                        ),
                    )
                )
        lines += [
            f"### Flock of {size} (paper Figure {6 if size == 3 else 7})",
            "",
            *comparison.table(rows),
            "",
        ]
    lines += [
        "The authors' metric adds 90 degrees to a learned bird's heading and measures a "
        "rule bird's velocity from east: two frames, so in a mixed flock (the rule "
        "birds and the learned follower) equation (2) compares headings a half-turn "
        "apart. Their log notes '62?' beside the rule flock of 3 before the 20.37 the "
        "paper prints; the shipped code gives the former. For the flock of 16 their log "
        "has two rows, 'explore = 0' (cohesion 67.8, separation 0.176) and 'explore = .2' "
        "(54.8, 0.164, the paper's); run as it ships, exploring at 0.2, their code gives "
        "the first. Greedy, their flock birds pair up inside the crash radius, where only "
        "the Crash-bird features are on, and fly off together (the paper's reason for "
        "exploring at 0.2).",
    ]
    return lines


def _boidlab_section(results: dict[str, Any], folder: str) -> list[str]:
    seeds = results["seeds"]
    lines = [
        "### boidlab's protocol",
        "",
        "The curriculum of Section 4.2.4: a leader on a smooth random path, a follower "
        "trained to follow it, and a third bird that learns to flock with the two "
        f"(`{LEARNED}` features). The flock of 3 is that trio; larger flocks are the "
        "leader and copies of the learned bird, each acting on its own. Metrics are "
        "averaged over the steps of a run (all birds, the leader included), then "
        f"over {len(seeds)} seeds: mean [95% interval]. Learned = greedy (epsilon 0) "
        "unless marked; `flock-v2` adds one heading feature (beyond the paper); "
        "`flock-v3` is boidlab's own learner (beyond the paper: flock-v2's features and "
        "its angle to the leader's heading, an alignment term in its reward, a crowd "
        "stage of 32), `flock-v4` the same with its neighbourhood the 7 nearest "
        "birds, `flock-v5` flock-v4 keeping its distance from the leader (a "
        "seventh feature), `flock-v6` flock-v5 with its weights averaged over the "
        "last half of the crowd stage, `flock-v7` flock-v6 measuring its crash "
        "features to the others moved by the local flow, and `flock-v8` flock-v7 with "
        "its closeness features soft at their radius and a too-close radius of 1.1 "
        "crash radii, and `flock-v9` flock-v8 with its pull to the leader grown with the "
        "square root of its distance, more reward for alignment and for closing on the "
        "leader, a too-close radius of 1.05 and a crowd stage of 64 (docs/flock-v3.md). The "
        "winner columns compare directions only (the paper's single runs have no "
        "interval); where the paper's two figures are equal there is no direction to "
        "compare.",
        "",
        "boidlab makes three choices, and `learned, the text read literally` is the "
        "same bird trained without them. The crash term of the reward replaces the "
        "centroid and leader terms (`reward.combine=exclusive`), as the authors' code "
        "did, where the text of Section 4.2.3 sums them; the learner's too-close radius "
        "(its Crash-bird features and crash penalty) is `world.too_close_factor` (1.25) "
        "times the crash radius of 30, a margin for the error of predicting the others "
        "a step ahead (the Reynolds flock keeps its own separation distance of 45 for "
        "the same reason); and a stage follows the trio (`crowd_episodes`), in which the "
        "learner goes on learning in a flock of 6 among greedy copies of itself. Read "
        "literally, the text (terms summed, radius 30, no crowd) trains a flock that "
        "crowds; that is boidlab's reading of the text, not what the authors ran. See "
        "docs/flocking.md.",
        "",
    ]
    for size, by_variant in results["sizes"].items():
        paper = results["paper"].get(size)
        steps = results["steps_by_size"][size]
        title = f"#### Flock of {size}, {steps} steps"
        if paper:
            title += f" (paper Figure {6 if size == '3' else 7})"
        lines += [title, ""]
        head = "| metric | "
        if paper:
            head += "paper Q | paper rules | "
        shown = [v for v in VARIANTS if v in by_variant]  # older runs lack flock-v3
        head += " | ".join(LABELS[v] for v in shown) + " | winner (ours) |"
        if paper:
            head += " winner (paper) | same winner |"
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for metric in FLOCK_METRICS:
            hib = HIGHER_IS_BETTER[metric]
            ours = verdict(by_variant["q"][metric], by_variant["rules"][metric], hib)
            if catalog.FLOCK[metric].better == "none":
                ours = "few"  # a description: no winner
            ours_name = {"a": "learned", "b": "rules", "tie": "tie", "few": "-"}[ours]
            row = f"| {catalog.label(metric, catalog.FLOCK)} | "
            if paper:
                pq, pr = paper["q"].get(metric), paper["rules"].get(metric)
                row += f"{'-' if pq is None else f'{pq:g}'} | {'-' if pr is None else f'{pr:g}'} | "
            row += " | ".join(format_summary(by_variant[v][metric], ".3g") for v in shown)
            row += f" | {ours_name} |"
            if paper:
                if pq is None or pr is None or pq == pr or ours == "few":
                    pw = "-" if pq is None or pr is None else ("tie" if pq == pr else "")
                    pw = pw or ("learned" if (pq > pr) == hib else "rules")
                    row += f" {pw} | - |"
                else:
                    pw = "learned" if (pq > pr) == hib else "rules"
                    row += f" {pw} | {'yes' if pw == ours_name else 'no'} |"
            lines.append(row)
        lines.append("")
    lines += _settled_section(results, folder)
    lines += [
        "`separation` counts pairs closer than 30 units per step (the paper's crashes per "
        "step); `alignment` is equation (2) with the fold of equation (3), which treats "
        "east and west alike; `alignment_circular` and `polarization` are the honest "
        "circular measures; `groups` counts groups of birds linked within 60 units.",
        "",
        f"![learning curves]({folder}/learning_curves.png)",
        "",
        f"![flock snapshots]({folder}/snapshots.png)",
        "",
        "Snapshots of the flocks of 3 and 16, learned and rule-based, at the start and "
        f"after {SNAPSHOT_STEP} steps (like the paper's Figures 3 and 9); the leader is red.",
        "",
    ]
    for size in PAPER_SIZES:
        lines += [f"![metrics, flock of {size}]({folder}/metrics_{size}.png)", ""]
    lines += [
        f"![the learned flock of {GIF_SIZE}]({folder}/flock16.gif)",
        "",
        f"The learned flock of {GIF_SIZE}, first {GIF_STEPS} steps of seed {seeds[0]} "
        f"(every {GIF_EVERY}th step); `boidlab view flock --compare` shows it live beside "
        "the rules.",
        "",
    ]
    return lines


def _settled_section(results: dict[str, Any], folder: str) -> list[str]:
    """The same runs from :data:`SETTLE_STEP` on (older results lack them: nothing)."""
    settled = results.get("settled")
    if not settled or not settled["sizes"]:
        return []
    start = settled["from_step"]
    by_size = settled["sizes"]
    first = next(iter(by_size.values()))
    shown = [v for v in VARIANTS if v in first and v not in ("q_eps0.2", "random")]
    head = "| flock: metric | " + " | ".join(LABELS[v] for v in shown) + " |"
    lines = [
        f"#### After the start: steps {start} on",
        "",
        "Each flock starts packed close (many pairs closer than the crash radius at the "
        "first step), and its first steps are its opening out; the means above take "
        f"them in. Here are the same runs from step {start} on, mean [95% interval] over "
        f"{len(results['seeds'])} seeds. The figure shows polarization over the first "
        f"{START_STEPS} steps. boidlab's targets for its own learners (docs/flock-v3.md) "
        "are judged on the whole runs above.",
        "",
        head,
        "|" + "---|" * (head.count("|") - 1),
    ]
    for size, by_variant in by_size.items():
        for metric in SETTLED_METRICS:
            digits = ".4g" if metric == "polarization" else ".3g"  # judged against 0.99
            cells = " | ".join(format_summary(by_variant[v][metric], digits) for v in shown)
            lines.append(f"| {size}: {catalog.label(metric, catalog.FLOCK)} | {cells} |")
    return [*lines, "", f"![the first steps]({folder}/start.png)", ""]
