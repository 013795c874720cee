"""One sweep trial: a pure function of its experiment, settings and seed."""

from __future__ import annotations

import json
import time
import traceback
from typing import Any

import numpy as np

from boidlab.core.errors import BoidlabError
from boidlab.core.overrides import apply_overrides
from boidlab.sweeps.spec import Trial, trial_keys
from boidlab.tasks.registry import get_task


def _split(experiment: str, settings: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Trial keys with their defaults, and the configuration fields as --set strings."""
    keys = trial_keys(experiment)
    spec = get_task(experiment)
    defaults = {"policy": "q", "epsilon": 0.0, **{o.name: o.default for o in spec.options}}
    own = {k: settings.get(k, defaults[k]) for k in keys}
    assignments = [f"{k}={json.dumps(v)}" for k, v in settings.items() if k not in keys]
    return own, assignments


def build(experiment: str, settings: dict[str, Any], where: str = "sweep") -> tuple[Any, dict]:
    """The configuration and the trial keys of one setting: a ``features`` setting
    starts from that learner's recipe, as ``boidlab train --features`` does, and the
    other settings apply on top."""
    spec = get_task(experiment)
    own, assignments = _split(experiment, settings)
    config = apply_overrides(spec.base_config(settings.get("features")), assignments, where)
    if not 0.0 <= float(own["epsilon"]) <= 1.0:
        raise BoidlabError(f"{where}: epsilon must be between 0 and 1, got {own['epsilon']!r}")
    if own["policy"] not in spec.policies:
        raise BoidlabError(
            f"{where}: policy must be one of {', '.join(spec.policies)}, got {own['policy']!r}"
        )
    spec.options_for({k: v for k, v in own.items() if k not in ("policy", "epsilon")})
    return config, own


def check_trial(experiment: str, settings: dict[str, Any], where: str) -> None:
    """Raise BoidlabError if this setting cannot make a trial."""
    try:
        build(experiment, settings, where)
    except BoidlabError as exc:
        raise BoidlabError(str(exc).replace("--set ", "")) from None


def _metrics(experiment: str, config: Any, own: dict[str, Any], seed: int, steps: int) -> dict:
    """Train (a q trial), then evaluate and summarize one run: the task's spec does each."""
    spec = get_task(experiment)
    policy_name, epsilon = own["policy"], float(own["epsilon"])
    options = spec.options_for({k: v for k, v in own.items() if k not in ("policy", "epsilon")})
    weights = None
    if policy_name == "q":
        trained = spec.trained(config, seed)
        weights = spec.weights(trained, config, seed, spec.options_for(train=True))
    policy = spec.make_policy(policy_name, config, weights=weights, epsilon=epsilon)
    episode = spec.run(config, policy, seed, steps, {**options, "weights": weights})
    return spec.summarize(config, episode, options)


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
