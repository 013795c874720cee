"""``boidlab reproduce noise``: the flock of 16 under sensor noise (the paper's Section 6.2).

For each noise model (:mod:`boidlab.policies.noisy`) the flocks fly at
increasing strengths: each learner (the paper's, flock-v4 to flock-v8)
trained without noise and trained under that noise (at its middle strength),
flock-v9 trained without noise, flock-v5 to flock-v9 tracking what they sense
(:func:`boidlab.policies.noisy.track`) with their clean weights, flock-v5 and
flock-v6 also trained under the noise tracking it, and the Reynolds flock. Each
flock metric is plotted against the strength, mean and 95% interval over seeds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from boidlab.core.config import to_dict
from boidlab.io.weights import WeightsFile, save_weights
from boidlab.metrics import catalog
from boidlab.metrics.stats import format_summary, summarize, verdict
from boidlab.policies import LinearQPolicy
from boidlab.policies.flock_rules import FlockRulesPolicy
from boidlab.policies.noisy import NOISE_KINDS, NoiseConfig, NoisyPolicy
from boidlab.tasks.flock import (
    FlockConfig,
    averaged_twins,
    evaluate_seeds,
    flock_v4_like,
    flock_v5_like,
    flock_v6_like,
    flock_v7_like,
    flock_v8_like,
    flock_v9_like,
    unaveraged,
)
from boidlab.training.batch import train_flock_seeds, train_noisy_runs
from boidlab.training.parallel import batch_shares, run_jobs
from boidlab.viz.plots import plot_against_strength

SIZE = 16
EVAL_STEPS = 1000
STRENGTHS: dict[str, tuple[float, ...]] = {
    "gaussian": (0.0, 0.1, 0.25, 0.5),
    "dropout": (0.0, 0.25, 0.5, 0.75),
    "delay": (0.0, 2.0, 5.0, 10.0),
    "fov": (0.0, 90.0, 180.0, 270.0),
}
"""Strengths evaluated, per model (gaussian: relative distance error and bearing error
in radians; dropout: probability; delay: steps; fov: blind angle in degrees)."""
TRAIN_STRENGTH = {"gaussian": 0.25, "dropout": 0.5, "delay": 5.0, "fov": 180.0}
UNITS = {
    "gaussian": "relative distance and bearing error, radians",
    "dropout": "probability of missing a bird",
    "delay": "steps",
    "fov": "blind angle, degrees",
}
"""What a strength of each model is measured in."""
METRICS = ("cohesion", "separation", "alignment", "polarization", "groups")
FLOCKS = (
    "q",
    "q_noisy",
    "q_flock-v4",
    "q_flock-v4_noisy",
    "q_flock-v5",
    "q_flock-v5_noisy",
    "q_flock-v5_tracking",
    "q_flock-v5_tracking_noisy",
    "q_flock-v6",
    "q_flock-v6_noisy",
    "q_flock-v6_tracking",
    "q_flock-v6_tracking_noisy",
    "q_flock-v7",
    "q_flock-v7_noisy",
    "q_flock-v7_tracking",
    "q_flock-v8",
    "q_flock-v8_noisy",
    "q_flock-v8_tracking",
    "q_flock-v9",
    "q_flock-v9_tracking",
    "rules",
    "rules_tracking",
)
LABELS = {
    "q": "learned",
    "q_noisy": "learned under noise",
    "q_flock-v4": "flock-v4",
    "q_flock-v4_noisy": "flock-v4 under noise",
    "q_flock-v5": "flock-v5",
    "q_flock-v5_noisy": "flock-v5 under noise",
    "q_flock-v5_tracking": "flock-v5 tracking",
    "q_flock-v5_tracking_noisy": "flock-v5 tracking under noise",
    "q_flock-v6": "flock-v6",
    "q_flock-v6_noisy": "flock-v6 under noise",
    "q_flock-v6_tracking": "flock-v6 tracking",
    "q_flock-v6_tracking_noisy": "flock-v6 tracking under noise",
    "q_flock-v7": "flock-v7",
    "q_flock-v7_noisy": "flock-v7 under noise",
    "q_flock-v7_tracking": "flock-v7 tracking",
    "q_flock-v8": "flock-v8",
    "q_flock-v8_noisy": "flock-v8 under noise",
    "q_flock-v8_tracking": "flock-v8 tracking",
    "q_flock-v9": "flock-v9",
    "q_flock-v9_tracking": "flock-v9 tracking",
    "rules": "rules",
    "rules_tracking": "rules tracking",
}
LEARNERS = {
    "q": "flock-v1",
    "q_flock-v4": "flock-v4",
    "q_flock-v5": "flock-v5",
    "q_flock-v5_tracking": "flock-v5",
    "q_flock-v6": "flock-v6",
    "q_flock-v6_tracking": "flock-v6",
    "q_flock-v7": "flock-v7",
    "q_flock-v7_tracking": "flock-v7",
    "q_flock-v8": "flock-v8",
    "q_flock-v8_tracking": "flock-v8",
    "q_flock-v9": "flock-v9",
    "q_flock-v9_tracking": "flock-v9",
}
"""Each learned flock trained clean, by feature set (``_tracking``: flying it tracking what
it senses); ``_noisy``, where :data:`FLOCKS` has it, is the same trained under the noise
(tracking it, for ``_tracking``)."""


def noisy_trainings(features: str) -> tuple[bool, ...]:
    """How the learner ``features`` is trained under each noise model, as :data:`FLOCKS`
    flies it: (False,) not tracking, (False, True) also tracking (flock-v5 and flock-v6),
    () not at all. flock-v7 and flock-v8 fly tracking with their clean weights only:
    flock-v7 trained under the noise while tracking cost as much as its other 20
    trainings, and met the target under no model. flock-v9 is trained clean only: its
    crowd stage flies 64 birds, and trained under two of the models it took 1,541 and
    1,751 s for 5 seeds (one thread each), so its four would take about twice as long as
    this experiment's other trainings together (25 minutes on 2 cores). docs/flock-v3.md
    gives what each does trained under every model."""
    noisy = [f for f in FLOCKS if f.endswith("_noisy") and flock_learner(f) == features]
    return tuple(t for t in (False, True) if any(("_tracking" in f) == t for f in noisy))


def noise_configs(config: FlockConfig) -> dict[str, FlockConfig]:
    """The learners' configurations: ``config`` (the paper's learner, flock-v1), and
    flock-v4's to flock-v8's recipes at ``config``'s lengths."""
    return {
        "flock-v1": config,
        "flock-v4": flock_v4_like(config),
        "flock-v5": flock_v5_like(config),
        "flock-v6": flock_v6_like(config),
        "flock-v7": flock_v7_like(config),
        "flock-v8": flock_v8_like(config),
        "flock-v9": flock_v9_like(config),
    }


def flock_learner(flock: str) -> str | None:
    """The feature set of flock ``flock`` of :data:`FLOCKS` (trained clean or under the
    noise), None for the rules."""
    return LEARNERS.get(flock.removesuffix("_noisy"))


def flown_in(configs: dict[str, FlockConfig], base: FlockConfig, flock: str) -> FlockConfig:
    """The configuration flock ``flock`` of :data:`FLOCKS` flies in: its learner's as it
    was trained (its world, flock-v8's and flock-v9's too-close radii with it), the ``base``
    configuration for the rules."""
    learner = flock_learner(flock)
    return base if learner is None else configs[learner]


def _train_share(
    config: FlockConfig, kinds: tuple[str | None, ...], seeds: list[int], track: bool = False
) -> list[tuple[WeightsFile, WeightsFile | None]]:
    """The learners of ``seeds`` trained clean (``kinds`` (None,)) or under each noise
    model of ``kinds`` at its training strength (``track``: tracking what they sense),
    every model's seeds in one batch; in the order (kind, seed). Each comes with the
    learner of the same training unaveraged, where it averaged its weights
    (:meth:`FlockTrainResult.unaveraged`), else None."""
    if kinds == (None,):
        results = train_flock_seeds(config, seeds)
    else:
        runs = [(NoiseConfig(k, TRAIN_STRENGTH[k], track), s) for k in kinds for s in seeds]
        results = train_noisy_runs(config, runs)
    twin = unaveraged(config)
    return [
        (
            r.weights_file(config, s),
            None if r.last_weights is None else r.unaveraged().weights_file(twin, s),
        )
        for r, s in zip(results, seeds * len(kinds), strict=True)
    ]


def _training_jobs(
    config: FlockConfig, seeds: list[int], workers: int
) -> list[tuple[FlockConfig, tuple[str | None, ...], list[int], bool]]:
    """The clean learners (shared with the flock experiment's, so often already
    trained) as one job, and the noise models spread over the workers: a batch of
    several models' seeds costs less a world than one model's alone (2 cores, 10
    seeds: 27 against 34 to 42 microseconds a world-step), once for each way
    :func:`noisy_trainings` gives (none: the clean learners alone)."""
    groups = max(1, min(workers, len(NOISE_KINDS)))
    kinds: list[tuple[str | None, ...]] = [tuple(NOISE_KINDS[g::groups]) for g in range(groups)]
    tracks = noisy_trainings(config.features)
    shares = batch_shares(seeds, workers, len(kinds) * len(tracks) + 1)
    return [(config, (None,), share, False) for share in shares] + [
        (config, k, list(seeds), t) for t in tracks for k in kinds
    ]


def _eval_share(
    config: FlockConfig,
    flock: str,
    weights: list[WeightsFile | None],
    kind: str,
    strength: float,
    seeds: list[int],
) -> list[dict[str, float]]:
    """Each seed's flock (``weights``: each seed's learner, None for the rules), flown in
    ``config`` (:func:`flown_in`), under the noise (tracking it, for a ``_tracking``
    flock), all seeds as one batch of worlds; the mean of every metric per seed."""
    noise = NoiseConfig(kind, strength, "_tracking" in flock)
    policies = [
        NoisyPolicy(
            FlockRulesPolicy(config.rules)
            if w is None
            else LinearQPolicy(w.feature_set, w.weights),
            noise,
            s,
        )
        for w, s in zip(weights, seeds, strict=True)
    ]
    metrics, _ = evaluate_seeds(config, policies, SIZE, seeds, EVAL_STEPS)
    return [{m: float(metrics[m][k].mean()) for m in METRICS} for k in range(len(seeds))]


def reproduce_noise(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
) -> tuple[dict[str, Any], str]:
    """Train the clean and the noisy learners over ``seeds``; fly each at every strength."""
    config = FlockConfig(episodes=100, steps=1200) if full else FlockConfig()
    configs = noise_configs(config)
    twins = averaged_twins(configs)  # flock-v5: flock-v6's training, unaveraged
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        job
        for name, c in configs.items()
        if name not in twins
        for job in _training_jobs(c, list(seeds), workers)
    ]
    trained = run_jobs(
        _train_share, jobs, workers=workers, desc="noise: training", progress=progress
    )
    weights: dict[tuple[str, str | None, bool, int], WeightsFile] = {}
    for (c, kinds, share, t), files in zip(jobs, trained, strict=True):
        keys = [(k, s) for k in kinds for s in share]
        for (k, s), (wf, twin) in zip(keys, files, strict=True):
            weights[(c.features, k, t, s)] = wf
            if twin is not None and twin.feature_set.name in twins:  # named as it trains
                weights[(twin.feature_set.name, k, t, s)] = twin
    (out / "weights").mkdir(exist_ok=True)
    for (f, k, t, s), wf in weights.items():
        prefix = "" if f == "flock-v1" else f"{f}_"
        tracking = "_track" if t else ""
        save_weights(out / "weights" / f"{prefix}{k or 'clean'}{tracking}_seed{s}.json", wf)
    keys = [
        (kind, strength, flock)
        for kind in NOISE_KINDS
        for strength in STRENGTHS[kind]
        for flock in FLOCKS
    ]

    def trained_for(kind: str, flock: str, s: int) -> WeightsFile | None:
        """The weights flock ``flock`` flies in seed ``s`` under ``kind`` (None: rules)."""
        learner = flock_learner(flock)
        if learner is None:
            return None
        if not flock.endswith("_noisy"):
            return weights[(learner, None, False, s)]
        return weights[(learner, kind, "_tracking" in flock, s)]

    evaluated = run_jobs(
        _eval_share,
        [
            (
                flown_in(configs, config, f),
                f,
                [trained_for(k, f, s) for s in seeds],
                k,
                st,
                list(seeds),
            )
            for k, st, f in keys
        ],
        workers=workers,
        desc="noise: evaluation, seeds as one batch",
        progress=progress,
    )
    runs = dict(zip(keys, evaluated, strict=True))
    models: dict[str, Any] = {}
    for kind in NOISE_KINDS:
        models[kind] = {
            "strengths": list(STRENGTHS[kind]),
            "trained_at": TRAIN_STRENGTH[kind],
            "flocks": {
                flock: {
                    m: [
                        summarize([r[m] for r in runs[(kind, st, flock)]]) for st in STRENGTHS[kind]
                    ]
                    for m in METRICS
                }
                for flock in FLOCKS
            },
        }
    results: dict[str, Any] = {
        "experiment": "noise",
        "seeds": list(seeds),
        "size": SIZE,
        "steps": EVAL_STEPS,
        "models": models,
        "settings": {"full": full, "trained": {f: to_dict(c) for f, c in configs.items()}},
    }
    plot_against_strength(
        out / "noise.png",
        units=UNITS,
        trained_at=TRAIN_STRENGTH,
        panels={
            (m, kind): {
                LABELS[f]: (
                    np.array(STRENGTHS[kind]),
                    np.array([s["mean"] for s in models[kind]["flocks"][f][m]]),
                    np.array([s["ci95"] for s in models[kind]["flocks"][f][m]]),
                    np.array([s["per_seed"] for s in models[kind]["flocks"][f][m]]),
                )
                for f in FLOCKS
            }
            for m in METRICS
            for kind in NOISE_KINDS
        },
    )
    return results, noise_report(results, out.name)


def _trained_under_noise(model: dict[str, Any]) -> str:
    """Whether each learner trained under the noise beats the one trained clean at the
    training strength, on separation and on cohesion (intervals apart); nothing where
    that strength was not flown."""
    if model["trained_at"] not in model["strengths"]:
        return ""
    at = model["strengths"].index(model["trained_at"])
    words = {"a": "beats", "b": "loses to", "tie": "ties with", "few": "(too few seeds)"}
    flocks = model["flocks"]

    def against(a: str, b: str) -> str:
        return " and ".join(
            f"{words[verdict(flocks[a][m][at], flocks[b][m][at], False)]} it on {m}"
            for m in ("separation", "cohesion")
        )

    said = []
    for flock in LEARNERS:
        if f"{flock}_noisy" not in flocks:  # older runs: not every learner
            continue
        label = "the paper's learner" if flock == "q" else LABELS[flock]
        said.append(f"{label} trained under it {against(f'{flock}_noisy', flock)}")
    lines = [
        f"At the training strength ({model['trained_at']:g}), against the same learner "
        "trained clean: " + "; ".join(said) + "."
    ]
    for flock in LEARNERS:
        plain = flock.removesuffix("_tracking")
        if flock == plain or flock not in flocks:
            continue
        label = LABELS[plain]
        noisy = f"{flock}_noisy"
        said = f"tracking what it senses {against(flock, plain)}"
        if noisy in flocks:
            said += f"; trained under the noise and tracking it, {against(noisy, plain)}"
        lines.append(
            f"Against {label} trained clean and not tracking: {label} trained clean and {said}."
        )
    return " ".join(lines)


def noise_report(results: dict[str, Any], folder: str) -> str:
    """The sensor-noise section of report.md."""
    seeds = results["seeds"]
    lines = [
        "## Robustness to sensor noise (the paper's Section 6.2)",
        "",
        f"The flock of {results['size']} at increasing noise strengths, "
        f"{results['steps']} steps a run, {len(seeds)} seeds, mean [95% interval]. "
        "`learned` is the flock-v1 learner trained without noise; `learned under noise` "
        "was trained (trio and crowd stage) under the same model at the strength marked "
        "*; `flock-v4` and `flock-v4 under noise` are boidlab's own learner "
        "(docs/flock-v3.md), the same two ways, its neighbourhood and heading features "
        "also taken from what it senses, and `flock-v5` flock-v4 keeping its distance "
        "from where it senses the leader will be; `flock-v5 tracking` flies flock-v5's "
        "clean weights tracking what it senses over time (an estimate of each bird carried "
        "forward by its sensed velocity, smoothed under gaussian, remembered for a while "
        "when missed, carried over a delay), and `flock-v5 tracking under noise` was "
        "trained under the noise, tracking it; `flock-v6` is flock-v5 with its weights "
        "averaged over the last half of the crowd stage, flown and trained the same four "
        "ways; `flock-v7` is flock-v6 placing the others, in its crash features, where the "
        "local flow it senses (the step of the centroid of the 15 birds it sees nearest) "
        "takes them, flown three ways (trained clean, trained under the noise, and its "
        "clean weights tracking), and `flock-v8` is flock-v7 with its closeness features "
        "soft at their radius, flown the same three ways; `flock-v9` is flock-v8 with its "
        "pull to the leader grown with the square root of its distance, more reward for "
        "alignment, and a crowd stage of 64, flown trained clean and with its clean "
        "weights tracking (trained under each model it would cost about twice what the "
        "others' trainings cost together; docs/flock-v3.md); `rules` is the Reynolds flock sensing "
        "through the same model, and `rules tracking` the same tracking what it senses. "
        "Models: "
        "`gaussian` (relative distance error and bearing error in radians, standard "
        "deviations), `dropout` (probability of missing each other bird each step), "
        "`delay` (steps), `fov` (blind angle behind, degrees). The leader is never missed.",
        "",
    ]
    for kind, model in results["models"].items():
        shown = [f for f in FLOCKS if f in model["flocks"]]  # older runs: fewer learners
        head = " | ".join(
            f"{catalog.label(m, catalog.FLOCK)}: {LABELS[f]}" if i == 0 else LABELS[f]
            for m in ("cohesion", "separation")
            for i, f in enumerate(shown)
        )
        lines += [
            f"### {kind}",
            "",
            f"| strength | {head} |",
            "|---|" + "---|" * (2 * len(shown)),
        ]
        for i, st in enumerate(model["strengths"]):
            mark = " *" if st == model["trained_at"] else ""
            cells = [
                format_summary(model["flocks"][f][m][i], ".3g")
                for m in ("cohesion", "separation")
                for f in shown
            ]
            lines.append(f"| {st:g}{mark} | " + " | ".join(cells) + " |")
        last = -1
        clean, noisy = model["flocks"]["q"], model["flocks"]["q_noisy"]
        better = verdict(noisy["separation"][last], clean["separation"][last], False)
        lines += [
            "",
            f"At the strongest {kind} ({model['strengths'][last]:g}) the learned flock's "
            f"cohesion goes from {clean['cohesion'][0]['mean']:.3g} to "
            f"{clean['cohesion'][last]['mean']:.3g} and its separation from "
            f"{clean['separation'][0]['mean']:.3g} to {clean['separation'][last]['mean']:.3g}; "
            f"the Reynolds flock's from {model['flocks']['rules']['cohesion'][0]['mean']:.3g} "
            f"to {model['flocks']['rules']['cohesion'][last]['mean']:.3g} and "
            f"{model['flocks']['rules']['separation'][0]['mean']:.3g} to "
            f"{model['flocks']['rules']['separation'][last]['mean']:.3g}. Trained under the "
            "noise, the learner crashes "
            + {
                "a": "less",
                "b": "more",
                "tie": "neither more nor less (intervals overlap)",
                "few": "neither more nor less as far as fewer than 3 seeds tell",
            }[better]
            + " than the one trained without it there.",
            "",
        ]
        said = _trained_under_noise(model) if "q_flock-v4" in model["flocks"] else ""
        if said:
            lines += [said, ""]
    lines += [f"![flock metrics against noise strength]({folder}/noise.png)", ""]
    return "\n".join(lines)
