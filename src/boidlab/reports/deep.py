"""``boidlab reproduce deep``: deep Q-learning against linear Q (the paper's Section 6.2).

Three tasks, each trained with the same curriculum, rewards, 91 actions and
local features by both learners, then evaluated beside the rules:

- follow: one bird following the leader (``follow-v2``), 5000 steps;
- flock: the flock of 16 (trio, crowd stage, 15 copies; ``flock-v1``), 5000 steps;
- maze: the follower trained on the train maze, flown on the test maze.

Learning curves are drawn against environment steps (the learner's decisions)
and against wall-clock seconds, since a deep learner's cost is the other half
of the answer. Needs PyTorch (``boidlab[deep]``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from boidlab.core.config import to_dict
from boidlab.features import get_feature_set
from boidlab.io.weights import save_weights
from boidlab.mazes import builtin_maze
from boidlab.metrics import catalog
from boidlab.metrics import flock as flock_metrics
from boidlab.metrics import follow as follow_metrics
from boidlab.metrics import maze as maze_metrics
from boidlab.metrics.stats import MIN_SEEDS, Summary, format_summary, summarize, verdict
from boidlab.policies import LinearQPolicy, Policy
from boidlab.policies.deep import DQNConfig, DQNPolicy, require_torch, save_dqn
from boidlab.tasks.flock import FlockConfig, evaluate_flock, make_flock_policy, train_flock
from boidlab.tasks.follow import FollowConfig, evaluate_follow, make_policy, train_follow
from boidlab.tasks.maze import (
    MazeConfig,
    evaluate_maze,
    make_maze_policy,
    summarize_maze_run,
    train_maze,
)
from boidlab.training.parallel import run_jobs
from boidlab.viz.plots import plot_cost_curves

TASKS = ("follow", "flock", "maze")
LEARNERS = ("linear", "dqn")
POLICIES = ("linear", "dqn", "rules")
FLOCK_SIZE = 16
EVAL_STEPS = 5000
MAZE_RUNS = 4

METRICS: dict[str, tuple[str, ...]] = {
    "follow": tuple(follow_metrics.FOLLOW_METRICS),
    "flock": ("cohesion", "separation", "alignment", "nearest_neighbour", "groups"),
    "maze": tuple(maze_metrics.HIGHER_IS_BETTER),
}
HIGHER_IS_BETTER: dict[str, dict[str, bool]] = {
    "follow": follow_metrics.HIGHER_IS_BETTER,
    "flock": flock_metrics.HIGHER_IS_BETTER,
    "maze": maze_metrics.HIGHER_IS_BETTER,
}
TITLES = {
    "follow": "Following the leader ({steps} steps)",
    "flock": "Flock of {size} ({steps} steps)",
    "maze": "Test maze ({runs} runs per seed, each as long as a training trial)",
}


@dataclass(frozen=True)
class DeepScale:
    """How big a reproduction is: training episodes and steps of each task."""

    follow: tuple[int, int]
    flock: tuple[int, int]
    maze: tuple[int, int]


DEFAULT_SCALE = DeepScale(
    follow=(FollowConfig.episodes, FollowConfig.steps),
    flock=(FlockConfig.episodes, FlockConfig.steps),
    maze=(MazeConfig.episodes, MazeConfig.steps),
)
FULL_SCALE = DeepScale(follow=(100, 1200), flock=(100, 1200), maze=(100, 1200))


def task_config(task: str, scale: DeepScale) -> Any:
    """The configuration both learners train ``task`` with."""
    episodes, steps = getattr(scale, task)
    cls = {"follow": FollowConfig, "flock": FlockConfig, "maze": MazeConfig}[task]
    return cls(episodes=episodes, steps=steps)


def _train_job(
    task: str, learner_kind: str, config: Any, dqn: DQNConfig, seed: int
) -> dict[str, Any]:
    """Train one learner on one task; return its model and its curve against steps and time."""
    learner = None
    if learner_kind == "dqn":
        fs = get_feature_set(config.features)
        learner = DQNPolicy(fs, dqn, seed=seed, epsilon=dqn.epsilon, learning=True)
    stamps: list[float] = []
    started = time.perf_counter()

    def progress(_episode: int, _reward: float) -> None:
        stamps.append(time.perf_counter() - started)

    if task == "follow":
        result = train_follow(config, seed, progress, learner=learner)
    elif task == "flock":
        result = train_flock(config, seed, progress=progress, learner=learner)
    else:
        result = train_maze(config, seed, progress=progress, learner=learner)
    policy = result.policy
    model: Any
    if isinstance(policy, DQNPolicy):
        model = {k: v.numpy().copy() for k, v in policy.online.state_dict().items()}
        parameters = policy.n_parameters
    else:
        model = policy.weights_.copy()
        parameters = int(model.size)
    extra = {}
    if task == "flock":
        extra["follower"] = result.follower
    episodes = len(result.episode_rewards)
    return {
        "model": model,
        "rewards": np.asarray(result.episode_rewards),
        "seconds": np.asarray(stamps),
        "steps": config.steps * np.arange(1, episodes + 1),
        "parameters": parameters,
        "gradient_steps": int(policy.n_updates_),
        **extra,
    }


def _policy(task: str, kind: str, config: Any, dqn: DQNConfig, model: Any, seed: int) -> Policy:
    if kind == "rules":
        make = {"follow": make_policy, "flock": make_flock_policy, "maze": make_maze_policy}
        return make[task]("rules", config)
    fs = get_feature_set(config.features)
    if kind == "linear":
        return LinearQPolicy(fs, model)
    import torch

    state = {k: torch.from_numpy(np.asarray(v)) for k, v in model.items()}
    return DQNPolicy(fs, dqn, seed=seed, state=state)


def _eval_job(
    task: str, kind: str, config: Any, dqn: DQNConfig, model: Any, seed: int
) -> dict[str, float]:
    """One seed's metrics of one policy on one task."""
    policy = _policy(task, kind, config, dqn, model, seed)
    if task == "follow":
        episode = evaluate_follow(config, policy, seed, EVAL_STEPS)
        return follow_metrics.summarize_follow(episode.metrics)
    if task == "flock":
        episode = evaluate_flock(config, policy, FLOCK_SIZE, seed, EVAL_STEPS)
        return {m: float(episode.metrics[m].mean()) for m in METRICS["flock"]}
    maze = builtin_maze("test")
    runs = [
        summarize_maze_run(config, evaluate_maze(config, maze, policy, seed, run))
        for run in range(MAZE_RUNS)
    ]
    return {m: float(np.mean([r[m] for r in runs])) for m in METRICS["maze"]}


def reproduce_deep(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
    dqn: DQNConfig | None = None,
    tasks: tuple[str, ...] = TASKS,
) -> tuple[dict[str, Any], str]:
    """Train linear Q and DQN on every task over ``seeds``, evaluate both beside the rules."""
    require_torch()
    dqn = dqn or DQNConfig()
    scale = FULL_SCALE if full else DEFAULT_SCALE
    configs = {t: task_config(t, scale) for t in tasks}
    out.mkdir(parents=True, exist_ok=True)
    (out / "weights").mkdir(exist_ok=True)
    train_keys = [(t, k, s) for t in tasks for k in LEARNERS for s in seeds]
    trained = run_jobs(
        _train_job,
        [(t, k, configs[t], dqn, s) for t, k, s in train_keys],
        workers=workers,
        desc="deep: training",
        progress=progress,
    )
    runs = dict(zip(train_keys, trained, strict=True))
    for (t, k, s), run in runs.items():
        _save_model(out / "weights" / f"{t}_{k}_seed{s}.json", t, k, configs[t], dqn, run, s)

    eval_keys = [(t, p, s) for t in tasks for p in POLICIES for s in seeds]
    evaluated = run_jobs(
        _eval_job,
        [
            (t, p, configs[t], dqn, runs[(t, p, s)]["model"] if p != "rules" else None, s)
            for t, p, s in eval_keys
        ],
        workers=workers,
        desc="deep: evaluation",
        progress=progress,
    )
    per_seed: dict[str, dict[str, list[dict[str, float]]]] = {
        t: {p: [] for p in POLICIES} for t in tasks
    }
    for (t, p, _s), values in zip(eval_keys, evaluated, strict=True):
        per_seed[t][p].append(values)
    results: dict[str, Any] = {
        "experiment": "deep",
        "seeds": list(seeds),
        "tasks": {},
        "training": {},
        "settings": {
            "full": full,
            "dqn": to_dict(dqn),
            "eval_steps": EVAL_STEPS,
            "flock_size": FLOCK_SIZE,
            "maze_runs": MAZE_RUNS,
        },
    }
    for t in tasks:
        results["tasks"][t] = {
            p: {m: summarize([r[m] for r in per_seed[t][p]]) for m in METRICS[t]} for p in POLICIES
        }
        results["training"][t] = {
            k: {
                "episodes": len(runs[(t, k, seeds[0])]["rewards"]),
                "env_steps": int(runs[(t, k, seeds[0])]["steps"][-1]),
                "wall_s": summarize([runs[(t, k, s)]["seconds"][-1] for s in seeds]),
                "parameters": runs[(t, k, seeds[0])]["parameters"],
                "gradient_steps": runs[(t, k, seeds[0])]["gradient_steps"],
                "learning_curve": np.mean(
                    [runs[(t, k, s)]["rewards"] for s in seeds], axis=0
                ).tolist(),
            }
            for k in LEARNERS
        }
        plot_cost_curves(
            out / f"learning_{t}.png",
            {
                {"linear": "linear Q", "dqn": "DQN"}[k]: (
                    runs[(t, k, seeds[0])]["steps"],
                    np.stack([runs[(t, k, s)]["seconds"] for s in seeds]),
                    np.stack([runs[(t, k, s)]["rewards"] for s in seeds]),
                )
                for k in LEARNERS
            },
            title=f"{t}: linear Q against DQN",
        )
    return results, deep_report(results, out.name)


def _save_model(
    path: Path, task: str, kind: str, config: Any, dqn: DQNConfig, run: dict[str, Any], seed: int
) -> None:
    settings = {"experiment": task, **to_dict(config)}
    if kind == "linear":
        from boidlab.io.weights import WeightsFile

        fs = get_feature_set(config.features)
        save_weights(path, WeightsFile(fs, run["model"], run["gradient_steps"], seed, settings))
    else:
        policy = _policy(task, "dqn", config, dqn, run["model"], seed)
        assert isinstance(policy, DQNPolicy)
        policy.n_updates_ = run["gradient_steps"]
        save_dqn(path, policy, seed=seed, config=settings)


def _verdicts(results: dict[str, Any], task: str) -> dict[str, list[str]]:
    """Metrics where DQN beats linear Q, loses to it, or neither is shown better."""
    by = results["tasks"][task]
    out: dict[str, list[str]] = {"wins": [], "loses": [], "ties": [], "few": []}
    for m in METRICS[task]:
        v = verdict(by["dqn"][m], by["linear"][m], HIGHER_IS_BETTER[task][m])
        out[{"a": "wins", "b": "loses", "tie": "ties", "few": "few"}[v]].append(m)
    return out


def deep_report(results: dict[str, Any], folder: str) -> str:
    """The deep-versus-linear section of report.md."""
    seeds = results["seeds"]
    d = results["settings"]["dqn"]
    lines = [
        "## Deep Q-learning against linear Q (the paper's Section 6.2)",
        "",
        "Both learners see the same local features of each of the 91 actions, get the "
        "same rewards and train through the same curriculum and episodes. The DQN maps "
        f"the features of one action to its Q-value with a {len(d['hidden'])}-layer "
        f"perceptron ({' x '.join(map(str, d['hidden']))}, ReLU), learns from a replay "
        f"buffer of {d['buffer_size']} transitions (batches of {d['batch_size']}, a "
        f"gradient step every {d['train_every']} steps, Adam at {d['learning_rate']:g}, "
        f"Huber loss) against a target network copied every {d['target_every']} "
        f"gradient steps. Mean [95% interval] over {len(seeds)} seeds; a winner is named "
        "only where the intervals are apart.",
        "",
    ]
    for t in results["tasks"]:
        by = results["tasks"][t]
        lines += [
            "### "
            + TITLES[t].format(
                steps=results["settings"]["eval_steps"],
                size=results["settings"]["flock_size"],
                runs=results["settings"]["maze_runs"],
            ),
            "",
            "| metric | linear Q | DQN | rules | DQN against linear |",
            "|---|---|---|---|---|",
        ]
        for m in METRICS[t]:
            v = verdict(by["dqn"][m], by["linear"][m], HIGHER_IS_BETTER[t][m])
            word = {"a": "DQN", "b": "linear", "tie": "tie", "few": "-"}[v]
            if catalog.TASKS[t][m].better == "none":
                word = "-"  # a description: no winner
            cells = " | ".join(format_summary(by[p][m], ".4g") for p in POLICIES)
            lines.append(f"| {catalog.label(m, catalog.TASKS[t])} | {cells} | {word} |")
        tr = results["training"][t]
        lin, deep = tr["linear"], tr["dqn"]
        ratio = deep["wall_s"]["mean"] / max(lin["wall_s"]["mean"], 1e-9)
        v = _verdicts(results, t)
        lines += [
            "",
            f"Training: {lin['env_steps']} environment steps each; linear Q "
            f"{_secs(lin['wall_s'])} with {lin['parameters']} weights, DQN "
            f"{_secs(deep['wall_s'])} with {deep['parameters']} parameters and "
            f"{deep['gradient_steps']} gradient steps ({ratio:.0f} times the wall time). "
            f"DQN is better on {_list(v['wins'])}, worse on {_list(v['loses'])}, and "
            f"neither is shown better on {_list(v['ties'])}.",
            "",
            f"![learning curves, {t}]({folder}/learning_{t}.png)",
            "",
        ]
    return "\n".join(lines)


def _secs(s: Summary) -> str:
    if len(s["per_seed"]) < MIN_SEEDS:
        return f"{s['mean']:.3g} s"
    return f"{s['mean']:.3g} s [{s['ci95'][0]:.3g}, {s['ci95'][1]:.3g}]"


def _list(items: list[str]) -> str:
    return ", ".join(f"`{m}`" for m in items) if items else "nothing"
