"""One sweep trial: a pure function of its experiment, settings and seed."""

from __future__ import annotations

import json
import time
import traceback
from typing import Any

import numpy as np

from boidlab.core.errors import BoidlabError
from boidlab.core.overrides import apply_overrides
from boidlab.sweeps.spec import TRIAL_KEYS, Trial, config_class

DEFAULTS: dict[str, Any] = {"policy": "q", "epsilon": 0.0, "size": 16, "maze": "test"}


def _split(experiment: str, settings: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Trial keys with their defaults, and the configuration fields as --set strings."""
    own = {k: settings.get(k, DEFAULTS[k]) for k in TRIAL_KEYS[experiment]}
    assignments = [
        f"{k}={json.dumps(v)}" for k, v in settings.items() if k not in TRIAL_KEYS[experiment]
    ]
    return own, assignments


def build(experiment: str, settings: dict[str, Any], where: str = "sweep") -> tuple[Any, dict]:
    """The configuration and the trial keys of one setting."""
    own, assignments = _split(experiment, settings)
    config = apply_overrides(config_class(experiment)(), assignments, where)
    if not 0.0 <= float(own["epsilon"]) <= 1.0:
        raise BoidlabError(f"{where}: epsilon must be between 0 and 1, got {own['epsilon']!r}")
    policies = (
        ("q", "rules", "rules-walls", "random")
        if experiment == "maze"
        else ("q", "rules", "random")
    )
    if own["policy"] not in policies:
        raise BoidlabError(
            f"{where}: policy must be one of {', '.join(policies)}, got {own['policy']!r}"
        )
    if experiment == "flock":
        from boidlab.tasks.flock import check_size

        check_size(own["size"])
    if experiment == "maze":
        from boidlab.mazes import resolve_maze

        resolve_maze(own["maze"])
    return config, own


def check_trial(experiment: str, settings: dict[str, Any], where: str) -> None:
    """Raise BoidlabError if this setting cannot make a trial."""
    try:
        build(experiment, settings, where)
    except BoidlabError as exc:
        raise BoidlabError(str(exc).replace("--set ", "")) from None


def _weights(train: Any, policy_name: str, config: Any, seed: int) -> Any:
    """The weights a q trial trains first (``train(config, seed)``); None for the others."""
    return train(config, seed).weights_file(config, seed) if policy_name == "q" else None


def _metrics(experiment: str, config: Any, own: dict[str, Any], seed: int, steps: int) -> dict:
    policy_name, epsilon = own["policy"], float(own["epsilon"])
    if experiment == "follow":
        from boidlab.metrics.follow import COUNT_METRICS, FOLLOW_METRICS
        from boidlab.tasks.follow import evaluate_follow, make_policy, train_follow

        weights = _weights(train_follow, policy_name, config, seed)
        policy = make_policy(policy_name, config, weights=weights, epsilon=epsilon)
        ep = evaluate_follow(config, policy, seed, steps)
        return {
            m: float(ep.metrics[m].sum() if m in COUNT_METRICS else ep.metrics[m].mean())
            for m in FOLLOW_METRICS
        }
    if experiment == "flock":
        from boidlab.metrics.flock import FLOCK_METRICS
        from boidlab.tasks.flock import (
            default_follower,
            evaluate_flock,
            follower_from_weights,
            make_flock_policy,
            train_flock,
        )

        weights = _weights(train_flock, policy_name, config, seed)
        policy = make_flock_policy(policy_name, config, weights=weights, epsilon=epsilon)
        follower = None
        if own["size"] == 3:
            follower = (follower_from_weights(weights) if weights else None) or default_follower(
                config
            )
        ep = evaluate_flock(config, policy, own["size"], seed, steps, follower=follower)
        return {m: float(ep.metrics[m].mean()) for m in FLOCK_METRICS}
    from boidlab.mazes import resolve_maze
    from boidlab.tasks.maze import (
        evaluate_maze,
        make_maze_policy,
        summarize_maze_run,
        train_maze,
    )

    weights = _weights(train_maze, policy_name, config, seed)
    policy = make_maze_policy(policy_name, config, weights=weights, epsilon=epsilon)
    ep = evaluate_maze(config, resolve_maze(own["maze"]), policy, seed, steps=steps)
    return summarize_maze_run(config, ep)


def run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial; never raises. Returns its record: key, seed, settings, status,
    error (empty when it finished), wall time and metrics."""
    start = time.perf_counter()
    record: dict[str, Any] = {
        "trial": trial.key,
        "seed": trial.seed,
        "settings": trial.settings,
        "status": "ok",
        "error": "",
        "metrics": {},
    }
    try:
        config, own = build(trial.experiment, trial.settings)
        values = _metrics(trial.experiment, config, own, trial.seed, trial.eval_steps)
        record["metrics"] = {k: (v if np.isfinite(v) else None) for k, v in values.items()}
    except Exception as exc:  # a failed trial is a result, and the sweep goes on
        record["status"] = "failed"
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["wall_s"] = time.perf_counter() - start
    return record
