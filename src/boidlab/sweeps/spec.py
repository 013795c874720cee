"""Sweep files: an experiment, fixed settings, a grid of settings and a number of seeds.

```toml
experiment = "flock"        # a task: follow, flock, maze, split, leaderless
seeds = 4                   # seeds per setting, from SeedSequence(root_seed).spawn
root_seed = 0               # optional (0)
eval_steps = 1000           # optional: evaluation steps of each trial
metric = "separation"       # optional: the metric the summary plot shows

[settings]                  # optional: the same for every trial
episodes = 20

[grid]                      # every combination is one setting
size = [3, 16]              # trial keys: policy, epsilon, the task's options (size, maze)
"q.gamma" = [0.5, 0.75]     # or any configuration field, as --set names it
```

Everything is checked before any trial starts; a mistake is one sentence.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from boidlab.core.errors import BoidlabError
from boidlab.tasks.registry import TASKS, get_task


def trial_keys(experiment: str) -> dict[str, type | tuple[type, ...]]:
    """Keys a trial reads itself (not configuration fields), with their types: the
    policy, its exploration rate and the task's options (a flock's size, the maze)."""
    spec = get_task(experiment)
    keys: dict[str, type | tuple[type, ...]] = {"policy": str, "epsilon": (int, float)}
    keys.update({o.name: o.kind for o in spec.options if o.sweep})
    return keys


MAX_SEEDS = 1000
"""Most seeds a sweep may run for each setting."""
MAX_TRIALS = 100_000
"""Most trials (settings times seeds) one sweep may hold."""

TOP_LEVEL = ("experiment", "seeds", "root_seed", "eval_steps", "metric", "settings", "grid")


@dataclass(frozen=True)
class Trial:
    """One run: an experiment with its settings and one seed."""

    experiment: str
    settings: dict[str, Any]
    seed: int
    eval_steps: int

    @property
    def key(self) -> str:
        """A stable name: the same trial gets the same key in every run of the sweep."""
        text = json.dumps(
            [self.experiment, self.settings, self.seed, self.eval_steps], sort_keys=True
        )
        return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep file."""

    experiment: str
    seeds: list[int]
    eval_steps: int
    metric: str
    settings: dict[str, Any]
    grid: dict[str, list[Any]]
    source: str

    @property
    def swept(self) -> list[str]:
        """The names that vary, in the file's order."""
        return list(self.grid)

    def points(self) -> list[dict[str, Any]]:
        """Every combination of the grid, fixed settings included."""
        names = list(self.grid)
        return [
            {**self.settings, **dict(zip(names, values, strict=True))}
            for values in itertools.product(*(self.grid[n] for n in names))
        ]

    def trials(self) -> list[Trial]:
        """Every setting times every seed."""
        return [
            Trial(self.experiment, point, seed, self.eval_steps)
            for point in self.points()
            for seed in self.seeds
        ]


def config_class(experiment: str) -> Any:
    """The configuration class of ``experiment``."""
    return get_task(experiment).config


def _field_type(experiment: str, name: str, where: str) -> type | tuple[type, ...]:
    """The type of configuration field ``name`` (dotted), or one clear error."""
    keys = trial_keys(experiment)
    if name in keys:
        return keys[name]
    owner: Any = config_class(experiment)()
    parts = name.split(".")
    for depth, part in enumerate(parts):
        names = [f.name for f in fields(owner)] if is_dataclass(owner) else []
        if part not in names:
            prefix = ".".join(parts[:depth]) or f"the {experiment} configuration"
            raise BoidlabError(f"{where}: unknown field {name!r} ({prefix} has no {part!r})")
        owner = getattr(owner, part)
    if is_dataclass(owner):
        raise BoidlabError(f"{where}: {name!r} is a section; name one of its fields")
    if isinstance(owner, bool):
        return bool
    if isinstance(owner, float):
        return (int, float)
    return type(owner)


def _check_value(experiment: str, name: str, value: Any, where: str) -> None:
    expected = _field_type(experiment, name, where)
    kinds = expected if isinstance(expected, tuple) else (expected,)
    ok = isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds)
    if not ok:
        wanted = " or ".join(k.__name__ for k in kinds)
        raise BoidlabError(f"{where}: {name} must be {wanted}, got {value!r}")


def _whole(data: dict[str, Any], name: str, default: int | None, path: str) -> int:
    value = data.get(name, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise BoidlabError(f"{path}: {name} must be a whole number, got {value!r}")
    return value


def load_spec(path: str | Path, *, progress: bool = False) -> SweepSpec:
    """Read and check a sweep file; every mistake is a BoidlabError naming it."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise BoidlabError(f"sweep file {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BoidlabError(f"cannot read sweep file {p}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise BoidlabError(f"{p} is not valid TOML: {exc}") from None
    return parse_spec(data, str(p), progress=progress)


def parse_spec(
    data: dict[str, Any], source: str = "<sweep>", *, progress: bool = False
) -> SweepSpec:
    """Check a sweep file's contents (see the module docstring)."""
    unknown = sorted(set(data) - set(TOP_LEVEL))
    if unknown:
        raise BoidlabError(
            f"{source}: unknown key {unknown[0]!r}; a sweep file has {', '.join(TOP_LEVEL)}"
        )
    experiment = data.get("experiment")
    if experiment not in TASKS:
        raise BoidlabError(
            f"{source}: experiment must be one of {', '.join(TASKS)}, got {experiment!r}"
        )
    n_seeds = _whole(data, "seeds", None, source)
    if not 1 <= n_seeds <= MAX_SEEDS:
        raise BoidlabError(f"{source}: seeds must be from 1 to {MAX_SEEDS:,}, got {n_seeds}")
    root = _whole(data, "root_seed", 0, source)
    if root < 0:
        raise BoidlabError(f"{source}: root_seed must not be negative, got {root}")
    eval_steps = _whole(data, "eval_steps", get_task(experiment).sweep_steps, source)
    if eval_steps < 1:
        raise BoidlabError(f"{source}: eval_steps must be at least 1, got {eval_steps}")
    settings = data.get("settings", {})
    grid = data.get("grid")
    if not isinstance(settings, dict):
        raise BoidlabError(f"{source}: [settings] must be a table of NAME = value")
    if not isinstance(grid, dict) or not grid:
        raise BoidlabError(f"{source}: the grid is empty; give [grid] at least one NAME = [values]")
    for name, value in settings.items():
        _check_value(experiment, name, value, f"{source} [settings]")
    for name, values in grid.items():
        if not isinstance(values, list) or not values:
            raise BoidlabError(f"{source} [grid]: {name} must be a non-empty list of values")
        if name in settings:
            raise BoidlabError(f"{source}: {name} is both in [settings] and in [grid]")
        for value in values:
            _check_value(experiment, name, value, f"{source} [grid]")
    metric = data.get("metric", get_task(experiment).default_metric)
    metrics = metric_names(experiment)
    if metric not in metrics:
        raise BoidlabError(f"{source}: metric must be one of {', '.join(metrics)}, got {metric!r}")
    n_points = math.prod(len(v) for v in grid.values())
    if n_points * n_seeds > MAX_TRIALS:
        raise BoidlabError(
            f"{source}: the grid has {n_points:,} settings, {n_points * n_seeds:,} trials with "
            f"{n_seeds} seeds; a sweep may have at most {MAX_TRIALS:,} trials (split it)"
        )
    seeds = [
        int(s.generate_state(1, dtype=np.uint32)[0])
        for s in np.random.SeedSequence(root).spawn(n_seeds)
    ]
    spec = SweepSpec(experiment, seeds, eval_steps, metric, dict(settings), dict(grid), source)
    from boidlab.sweeps.trials import check_trial

    points = spec.points()
    bar = tqdm(
        total=len(points),
        desc="checking the grid",
        unit="setting",
        disable=not progress or len(points) < 1000,
        leave=False,
    )
    with bar:
        for point in points:  # builds each configuration: value errors surface now
            check_trial(experiment, point, source)
            bar.update()
    return spec


def metric_names(experiment: str) -> tuple[str, ...]:
    """The metrics a trial of ``experiment`` reports."""
    return tuple(get_task(experiment).metrics)
