"""boidlab from Python: make a world, step it, train, evaluate, measure.

The small, stable face of the package (``import boidlab``), in the spirit of
``gymnasium.make``: every task (``follow``, ``flock``, ``maze``, ``split``) by name,
every policy (``q``, ``rules``, ``random``, a task's own) by name, every configuration
field by keyword (a dotted field with ``__``: ``q__gamma=0.5`` is ``q.gamma``).

>>> import boidlab
>>> world = boidlab.make("flock", size=8, policy="rules", seed=1)
>>> world.positions.shape
(8, 2)
>>> metrics = world.step(10)
>>> world.t, sorted(metrics)[:3]
(10, ['alignment', 'alignment_circular', 'cohesion'])
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.overrides import apply_overrides
from boidlab.core.world import FlockState
from boidlab.io.weights import WeightsFile, load_weights, save_weights
from boidlab.sim.episode import Episode
from boidlab.sim.loop import Simulation
from boidlab.sim.seeding import Purpose, episode_streams
from boidlab.tasks.registry import TASKS, get_task
from boidlab.tasks.spec import TaskSpec

__all__ = [
    "TASKS",
    "Trained",
    "World",
    "configure",
    "evaluate",
    "flock_metrics",
    "load_weights",
    "make",
    "save_weights",
    "summarize",
    "train",
]


def configure(task: str, config: Any = None, **fields: Any) -> Any:
    """The configuration of ``task`` with ``fields`` set: ``config``, or the task's
    defaults, or where ``features`` names a learner with a recipe of its own (its
    reward, its curriculum: flock-v3 to flock-v9) that recipe, as ``boidlab train
    --features`` picks it; the other fields apply on top. A dotted field is written
    with ``__``. A bad name or value is a ConfigError that names it. ``boidlab config
    TASK`` lists every field.

    >>> configure("follow", episodes=3, q__gamma=0.5).q.gamma
    0.5
    >>> configure("flock", features="flock-v7", crowd_size=64).crowd_size
    64
    """
    spec = get_task(task)
    base = spec.base_config(fields.get("features")) if config is None else config
    assignments = [f"{k.replace('__', '.')}={json.dumps(v)}" for k, v in fields.items()]
    return apply_overrides(base, assignments, where=f"{task}:")


def _weights(spec: TaskSpec, weights: WeightsFile | str | Path | None) -> WeightsFile | None:
    if weights is None or isinstance(weights, WeightsFile):
        return weights
    return load_weights(weights, task=spec.weights_kind)


class World:
    """A running world of one task: its birds, the leader, the policy flying them.

    Made by :func:`make`. ``step(n)`` advances it (returning the last step's metrics);
    ``state`` (positions, headings, speeds and roles as arrays), ``positions``,
    ``headings`` and ``t`` read it; ``reset(seed)`` starts again; ``run(steps)`` flies
    one whole evaluation run from the start and returns its :class:`Episode`.
    """

    def __init__(
        self,
        spec: TaskSpec,
        config: Any,
        policy: str,
        weights: WeightsFile | None,
        epsilon: float,
        options: Mapping[str, Any],
        seed: int,
    ) -> None:
        self.spec, self.config, self.policy_name = spec, config, policy
        self.weights, self.epsilon, self.options = weights, epsilon, dict(options)
        self.reset(seed)

    def _policy(self) -> Any:
        return self.spec.make_policy(
            self.policy_name, self.config, weights=self.weights, epsilon=self.epsilon
        )

    def reset(self, seed: int | None = None) -> World:
        """Start again from the start of ``seed`` (default: the same seed)."""
        if seed is not None:
            self.seed = int(seed)
        (streams,) = episode_streams(self.seed, Purpose.EVAL, 1)
        options = {**self.options, "weights": self.weights}
        policy = self.spec.sensed(self._policy(), self.seed, options)
        self.sim = Simulation(self.spec.setup(self.config, policy, streams, options))
        return self

    def step(self, n: int = 1) -> dict[str, float]:
        """Advance ``n`` steps; the task's metrics of the last one."""
        if n < 1:
            raise ValueError(f"step needs n >= 1, got {n}")
        for _ in range(n):
            _, values = self.sim.step()
        return values

    def run(self, steps: int | None = None) -> Episode:
        """One evaluation run of ``steps`` (default the task's) from this seed's start,
        recorded: its metrics per step and the birds' track (``episode.positions``)."""
        return self.spec.run(
            self.config,
            self._policy(),
            self.seed,
            steps,
            {**self.options, "weights": self.weights},
            record=True,
        )

    @property
    def state(self) -> FlockState:
        """The flock now."""
        return self.sim.state

    @property
    def positions(self) -> NDArray[np.float64]:
        """(N, 2) where the birds are."""
        return self.sim.state.positions

    @property
    def headings(self) -> NDArray[np.float64]:
        """(N,) where they fly, degrees (north 0, east 90)."""
        return self.sim.state.headings

    @property
    def t(self) -> int:
        """Steps flown since the start."""
        return self.sim.t

    def __repr__(self) -> str:
        return (
            f"World({self.spec.name!r}, policy={self.policy_name!r}, birds={self.state.n}, "
            f"seed={self.seed}, t={self.t})"
        )


def make(
    task: str = "flock",
    policy: str = "rules",
    *,
    weights: WeightsFile | str | Path | None = None,
    epsilon: float = 0.0,
    seed: int = 0,
    config: Any = None,
    **options: Any,
) -> World:
    """A world of ``task`` flown by ``policy``; ``options``: the task's run options
    (a flock's ``size`` and ``noise``, the ``maze``: a shipped one's name, a file or a
    Maze).

    ``q`` flies ``weights`` (a weights file or its path; default the weights that ship
    with boidlab, trained with the default settings); ``config``: the task's
    configuration (see :func:`configure`).

    >>> world = make("maze", policy="q", maze="test")
    >>> world.step(5)["wall_touches"]
    0.0
    """
    spec = get_task(task)
    config = spec.config() if config is None else config
    loaded = _weights(spec, weights)
    if policy == "q" and loaded is None:
        from boidlab.reference import reference_weights

        loaded = reference_weights(spec.weights_kind)
    if loaded is not None:
        config = spec.adapt(config, loaded, [])
    return World(spec, config, policy, loaded, epsilon, spec.options_for(options), seed)


@dataclass
class Trained:
    """What :func:`train` returns: the greedy policy, its weights file (``save`` it,
    or fly it with ``make(..., weights=trained.weights)``) and the learning curve."""

    policy: Any
    weights: WeightsFile
    episode_rewards: NDArray[np.float64]
    episode_td_errors: NDArray[np.float64]

    def save(self, path: str | Path) -> Path:
        """Write the weights file (atomically) and return its path."""
        save_weights(path, self.weights)
        return Path(path)


def train(task: str, *, seed: int = 0, config: Any = None, **fields: Any) -> Trained:
    """Q-learn ``task``'s policy as ``boidlab train`` does; ``fields`` set configuration
    fields (:func:`configure`: ``episodes=``, ``steps=``, ``q__gamma=``, ...).

    >>> trained = train("follow", episodes=2, steps=50, seed=3)
    >>> trained.weights.feature_set.name, trained.episode_rewards.shape
    ('follow-v2', (2,))
    """
    spec = get_task(task)
    config = configure(task, config, **fields)
    options = spec.options_for(train=True)
    result = spec.trained(config, seed, options)
    return Trained(
        result.policy,
        spec.weights(result, config, seed, options),
        result.episode_rewards,
        result.episode_td_errors,
    )


def evaluate(
    task: str,
    policy: str = "q",
    *,
    weights: WeightsFile | str | Path | None = None,
    seeds: Sequence[int] = (0,),
    steps: int | None = None,
    epsilon: float = 0.0,
    config: Any = None,
    **options: Any,
) -> dict[str, list[float]]:
    """Each of ``seeds``' evaluation run of ``policy`` summarized as ``boidlab eval``
    prints it: metric name -> one value a seed.

    >>> scores = evaluate("follow", "rules", seeds=[0, 1], steps=200)
    >>> len(scores["crashes"])
    2
    """
    out: dict[str, list[float]] = {}
    for seed in seeds:
        world = make(
            task, policy, weights=weights, epsilon=epsilon, seed=seed, config=config, **options
        )
        for name, value in summarize(world, world.run(steps)).items():
            out.setdefault(name, []).append(value)
    return out


def summarize(world: World, episode: Episode) -> dict[str, float]:
    """A run's metrics as its task reports them (``boidlab eval``'s table)."""
    return world.spec.summarize(world.config, episode, world.options)


def flock_metrics(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    *,
    leader: int = 0,
    crash_radius: float = 30.0,
    group_radius: float = 60.0,
) -> dict[str, NDArray[np.float64]]:
    """Every flock metric (cohesion, separation, alignment, polarization, ...) of each
    frame of a trajectory: positions (T, N, 2) and headings (T, N), from a run, a file
    or a real flock's tracks; metric name -> (T,). Bird ``leader`` is the leader.

    >>> episode = make("flock", size=8).run(50)
    >>> values = flock_metrics(episode.positions, episode.headings)
    >>> values["separation"].shape
    (50,)
    """
    from boidlab.metrics.flock import FLOCK_METRICS, batch_flock_metrics

    p = np.asarray(positions, dtype=np.float64)
    h = np.asarray(headings, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 2 or h.shape != p.shape[:2]:
        raise ValueError(
            f"a trajectory needs positions (T, N, 2) and headings (T, N), got {p.shape} "
            f"and {h.shape}"
        )
    values = batch_flock_metrics(p, h, leader, crash_radius, group_radius)
    return {name: np.ascontiguousarray(values[:, k]) for k, name in enumerate(FLOCK_METRICS)}
